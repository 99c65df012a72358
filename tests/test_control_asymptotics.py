"""Prop. V.1 corrected: the second-order constants c_X of the closed-loop cost."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import committed_summary

from msbook.models.moments import regressor_covariance
from msbook.models.rollout import true_predictor
from msbook.models.seeds import random_generator
from msbook.models.systems import LinearSystem, misspecified_system, well_specified_system
from msbook.run.reproduce import make_run
from msbook.theory import control_asymptotics as theory
from msbook.theory.asymptotics import reducible_errors
from msbook.theory.control import closed_loop_cost, feedback_gain, lqr


def random_controlled_system(seed: int) -> LinearSystem:
    rng = random_generator(seed)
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


@pytest.mark.parametrize("a, horizon", [(0.5, 3), (0.9, 6), (0.75, 10)])
def test_closed_form_cost_gradient_is_the_autodiff_gradient(a, horizon):
    """∇_K J = 2((I + B^T P B) K + B^T P A) Σ (policy gradient) against jax.grad of J, at
    K(G*) and at a perturbed stabilising gain (where the gradient is far from zero)."""
    system = well_specified_system(a)
    autodiff = theory.cost_derivatives(system, horizon)["cost_gradient"]
    K = np.asarray(feedback_gain(true_predictor(system.A, system.B, horizon), 2, system.input_dim))
    closed_form = theory.cost_gradient(system, K)
    # at K(G*) the gradient is small (it decays with H): compare on the scale of J's terms
    np.testing.assert_allclose(closed_form.T.ravel(), autodiff, rtol=0, atol=1e-9)
    perturbed = K + 0.05
    matrices = tuple(jnp.asarray(getattr(system, n)) for n in ("A", "B", "Bw", "C", "Dv"))
    reference = jax.grad(lambda k: closed_loop_cost(matrices, k))(jnp.asarray(perturbed))
    np.testing.assert_allclose(theory.cost_gradient(system, perturbed), reference, rtol=1e-9)


def _committed_constants() -> dict:
    return committed_summary("paper", "control_constants")


def test_the_committed_constants_run_is_of_this_code():
    """For a summary left behind by a change of the configuration: its hash is the code's."""
    summary = _committed_constants()
    assert summary["config_hash"] == make_run("control_constants", "paper").config_hash
    assert summary["chunks"]["computed_this_call"] == summary["chunks"]["total"]


@pytest.mark.checks("Prop. V.1", "Lemma C.1")
@pytest.mark.parametrize("a", [0.5, 0.9])
def test_constants_match_the_committed_paper_scale_monte_carlo(a):
    """For c_X off by a factor (¼ for ½, the bug the 100-dataset Monte Carlo of
    tests/test_control_checks.py cannot see): the committed run (``msbook reproduce
    control_constants --scale paper``, N = 1000..3000) resolves every c_X to a standard error
    of at most c_X / 10, so half of c_X lies more than 5 standard errors away; each of this
    code's c_X lies within 4 of its Monte Carlo value."""
    summary = _committed_constants()
    measured = summary["constants"][str(a)]
    constants = theory.second_order_constants(well_specified_system(a), summary["config"]["H"])
    for name, entry in measured.items():
        assert entry["standard_error"] <= constants[name] / 10, (a, name, entry)
        assert abs(entry["monte_carlo"] - constants[name]) < 4 * entry["standard_error"], (a, name)


def test_bad_input():
    with pytest.raises(ValueError, match="C = I"):
        theory.second_order_constants(misspecified_system(0.5), 5)
    with pytest.raises(ValueError, match="H must be"):
        theory.second_order_constants(well_specified_system(0.5), 0)


@pytest.mark.checks("Prop. V.1", "Lemma C.1")
def test_constants_are_half_the_curvature_of_the_cost_along_the_covariance():
    """For a wrong factor in c_X (¼ for ½, say), which the Monte Carlo's 12-15 % standard
    errors cannot tell: c_X = ½ sum_k λ_k ∂²_t J(K(G* + t u_k)) at t = 0 over the eigenpairs
    (λ_k, u_k) of Σ_X, by central second differences of the closed-loop cost (no autodiff).
    At H = 20 and a = 0.5 the gradient term g_H^T ∇²K[u, u] is at rounding level, so the
    two agree to the differences' accuracy. SS and I (rank-6 covariances, few directions)."""
    system, horizon = well_specified_system(0.5), 20
    assert theory.cost_gradient_norm(system, horizon) < 1e-9
    G_star = np.asarray(true_predictor(system.A, system.B, horizon))
    matrices = tuple(jnp.asarray(getattr(system, n)) for n in ("A", "B", "Bw", "C", "Dv"))
    gain = jax.jit(lambda G: feedback_gain(G, 2, 1))

    def cost(vec_G):
        G = vec_G.reshape(G_star.shape[1], G_star.shape[0]).T  # column-major vec
        return float(closed_loop_cost(matrices, gain(jnp.asarray(G))))

    constants = theory.second_order_constants(system, horizon)
    covariances = theory.predictor_covariances(system, horizon)
    centre, step = G_star.T.ravel(), 1e-3
    for name in ("SS", "I"):
        weights, directions = np.linalg.eigh(covariances[name])
        kept = weights > 1e-10 * weights.max()
        assert kept.sum() <= 6
        curvature = sum(
            weight
            * (cost(centre + step * u) - 2 * cost(centre) + cost(centre - step * u))
            / step**2
            for weight, u in zip(weights[kept], directions[:, kept].T, strict=True)
        )
        assert constants[name] == pytest.approx(0.5 * curvature, rel=1e-4), name
