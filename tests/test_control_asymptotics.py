"""Prop. V.1 corrected: the second-order constants c_X of the closed-loop cost."""

import numpy as np
import pytest

from msbook import control_asymptotics as theory
from msbook.asymptotics import reducible_errors
from msbook.control import control_curves, lqr
from msbook.moments import regressor_covariance
from msbook.systems import LinearSystem, misspecified_system, well_specified_system


def random_controlled_system(seed: int) -> LinearSystem:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((2, 2))
    A *= rng.uniform(0.3, 0.9) / np.max(np.abs(np.linalg.eigvals(A)))
    return LinearSystem(
        A=A, B=rng.standard_normal((2, 1)), Bw=np.eye(2), C=np.eye(2), Dv=np.zeros((2, 2))
    )


@pytest.mark.parametrize("a", [0.5, 0.9])
def test_predictor_covariances_give_the_reducible_errors(a):
    """tr(Σ_X (Σ_z kron I)) is Section III's reducible error of X: the same covariances in
    the prediction metric."""
    system, horizon = well_specified_system(a), 6
    covariances = theory.predictor_covariances(system, horizon)
    weight = np.kron(regressor_covariance(system, horizon), np.eye(horizon * 2))
    closed = reducible_errors(system, horizon)
    for name, covariance in covariances.items():
        assert np.trace(covariance @ weight) == pytest.approx(closed[name], rel=1e-9)


@pytest.mark.checks("Prop. V.1")
@pytest.mark.parametrize("seed", range(6))
def test_single_step_constant_at_most_intermediate(seed):
    """The corrected Prop. V.1: V_SS <= V_I (Cramér-Rao, Gaussian noise, B_w B_w^T > 0) and a
    positive semi-definite pulled-back Hessian give c_SS <= c_I, at a long horizon."""
    system, horizon = random_controlled_system(seed), 15
    derivatives = theory.cost_derivatives(system, horizon)
    jacobian = derivatives["gain_jacobian"]
    pulled_back = jacobian.T @ derivatives["cost_hessian"] @ jacobian
    scale = np.max(np.abs(pulled_back))
    assert np.min(np.linalg.eigvalsh((pulled_back + pulled_back.T) / 2)) >= -1e-10 * scale
    constants = theory.second_order_constants(system, horizon)
    assert constants["SS"] <= constants["I"] * (1 + 1e-9)
    assert all(value > 0 for value in constants.values())


@pytest.mark.checks("Lemma C.1")
@pytest.mark.parametrize("a", [0.5, 0.9])
def test_first_order_term_decays_like_the_riccati_recursion(a):
    """||∇J(K(G*))|| falls geometrically in H, at about rho(A + B K_LQR)^2 per step (the
    convergence rate of the Riccati recursion behind K(G*) -> K_LQR): the fitted rate over
    H = 2, 4, ..., 10 (above rounding) within 20 % of it."""
    system = well_specified_system(a)
    K, _ = lqr(system)
    rate = np.max(np.abs(np.linalg.eigvals(system.A + system.B @ K))) ** 2
    horizons = np.arange(2, 12, 2)
    norms = np.array([theory.cost_gradient_norm(system, int(h)) for h in horizons])
    fitted = np.exp(np.polyfit(horizons, np.log(norms), 1)[0])
    assert abs(fitted / rate - 1) < 0.2


@pytest.mark.checks("Prop. V.1", "Lemma C.1")
def test_constants_match_a_monte_carlo():
    """N E[J(K(Ĝ_N)) - J(K(G*))] extrapolated over N = 1000..3000 (100 datasets, a = 0.5,
    H = 10) within 4 standard errors of c_X, for SS, I and MS."""
    system, horizon = well_specified_system(0.5), 10
    curves = control_curves(system, horizon, np.array([1000, 1500, 2200, 3000]), 100, seed=31)
    measured = theory.monte_carlo_constants(curves, system, 1000)
    constants = theory.second_order_constants(system, horizon)
    for name, (estimate, error) in measured.items():
        assert abs(estimate - constants[name]) < 4 * error, (name, estimate, constants[name])


def test_bad_input():
    with pytest.raises(ValueError, match="C = I"):
        theory.second_order_constants(misspecified_system(0.5), 5)
    with pytest.raises(ValueError, match="H must be"):
        theory.second_order_constants(well_specified_system(0.5), 0)
