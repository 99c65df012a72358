import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from msbook.book.explorers import efficiency_ratio_by_a
from msbook.experiments.montecarlo import fit_predictors
from msbook.fit.estimators import single_step_model
from msbook.models.grams import regression_grams
from msbook.models.rollout import (
    noise_transfer,
    predicted_state_map,
    rollout_predictor,
    true_predictor,
)
from msbook.models.seeds import random_generator, random_key
from msbook.models.simulation import dataset_keys, simulate_from_keys
from msbook.models.systems import LinearSystem, scalar_system, well_specified_system
from msbook.theory import asymptotics


@pytest.mark.checks("Prop. III.2")
def test_paper_values_for_a_half():
    errors = asymptotics.reducible_errors(well_specified_system(0.5), 5)
    assert errors["SS"] == pytest.approx(116.55, abs=0.005)
    assert errors["MS"] == pytest.approx(244.35, abs=0.005)
    assert errors["SS"] < errors["I"] < errors["MS"]


@pytest.mark.checks("Prop. III.1", "Lemma A.1", "Prop. III.2")
@pytest.mark.parametrize("a", [0.5, 0.75, 0.9])
@pytest.mark.parametrize("horizon", [1, 2, 5, 8])
def test_two_routes_agree(a, horizon):
    system = well_specified_system(a)
    assert asymptotics.single_step_reducible_error(system, horizon) == pytest.approx(
        asymptotics.single_step_reducible_error_paper(system, horizon), rel=1e-10
    )
    assert asymptotics.multi_step_reducible_error(system, horizon) == pytest.approx(
        asymptotics.multi_step_reducible_error_sandwich(system, horizon), rel=1e-10
    )
    assert np.allclose(
        asymptotics.loss_curvature(system, horizon),
        asymptotics.loss_curvature_paper(system, horizon),
        rtol=1e-12,
        atol=1e-10,
    )


@pytest.mark.checks("Prop. III.3", "Lemma A.3")
@pytest.mark.parametrize("a", [0.5, 0.75, 0.9])
@pytest.mark.parametrize("horizon", [1, 2, 5, 8])
def test_intermediate_two_routes_agree(a, horizon):
    """Prop. III.3 and Lemma A.3: the kron-sum route against the G-space (autodiff) route."""
    system = well_specified_system(a)
    assert asymptotics.intermediate_reducible_error(system, horizon) == pytest.approx(
        asymptotics.intermediate_reducible_error_jacobian(system, horizon), rel=1e-10
    )
    kron_route = asymptotics.intermediate_parameter_covariance(system, horizon)
    jacobian_route = asymptotics.intermediate_parameter_covariance_jacobian(system, horizon)
    scale = np.max(np.abs(kron_route))
    assert np.allclose(kron_route, jacobian_route, rtol=0, atol=1e-10 * scale)


def test_intermediate_two_routes_agree_on_a_rich_system(rich_system):
    for horizon in (1, 3, 6):
        assert asymptotics.intermediate_reducible_error(rich_system, horizon) == pytest.approx(
            asymptotics.intermediate_reducible_error_jacobian(rich_system, horizon), rel=1e-10
        )
        kron_route = asymptotics.intermediate_parameter_covariance(rich_system, horizon)
        jacobian_route = asymptotics.intermediate_parameter_covariance_jacobian(
            rich_system, horizon
        )
        scale = np.max(np.abs(kron_route))
        assert np.allclose(kron_route, jacobian_route, rtol=0, atol=1e-10 * scale)


def test_rollout_jacobian_is_the_derivative_of_the_rollout(rich_system):
    """D against central differences of vec G (error O(step^2), about 1e-8 here)."""
    horizon, step = 3, 1e-5
    D = asymptotics.rollout_jacobian(rich_system, horizon)
    d_x = rich_system.state_dim
    model = np.concatenate([rich_system.A, rich_system.B], axis=1)
    rng = random_generator(2)
    direction = rng.standard_normal(model.shape)

    def vec_G(m):
        return np.asarray(rollout_predictor(m[:, :d_x], m[:, d_x:], horizon)).T.ravel()

    difference = (vec_G(model + step * direction) - vec_G(model - step * direction)) / (2 * step)
    assert np.allclose(D @ direction.T.ravel(), difference, rtol=0, atol=1e-6)


def test_two_routes_agree_on_a_rich_system(rich_system):
    for horizon in (1, 3, 6):
        assert asymptotics.single_step_reducible_error(rich_system, horizon) == pytest.approx(
            asymptotics.single_step_reducible_error_paper(rich_system, horizon), rel=1e-10
        )
        assert asymptotics.multi_step_reducible_error(rich_system, horizon) == pytest.approx(
            asymptotics.multi_step_reducible_error_sandwich(rich_system, horizon), rel=1e-10
        )


def test_horizon_one_makes_the_three_classes_equal(rich_system):
    errors = asymptotics.reducible_errors(rich_system, 1)
    assert errors["SS"] == pytest.approx(errors["I"], rel=1e-10)
    assert errors["SS"] == pytest.approx(errors["MS"], rel=1e-10)
    # H = 1: tr((Sigma_xu^{-1} kron S)(Sigma_xu kron I)) = (d_x + d_u) tr(B_w B_w^T).
    assert errors["SS"] == pytest.approx((3 + 2) * np.sum(rich_system.Bw**2), rel=1e-10)


def test_curvature_is_the_second_order_loss():
    system = well_specified_system(0.75)
    horizon = 4
    curvature = asymptotics.loss_curvature(system, horizon)
    from msbook.models.moments import regressor_covariance

    sigma_z = regressor_covariance(system, horizon)
    rng = random_generator(0)
    delta = 1e-5 * rng.standard_normal((2, 3))
    G = np.asarray(rollout_predictor(system.A + delta[:, :2], system.B + delta[:, 2:], horizon))
    difference = G - true_predictor(system.A, system.B, horizon)
    exact = np.trace(difference @ sigma_z @ difference.T)
    quadratic = delta.ravel(order="F") @ curvature @ delta.ravel(order="F")
    assert exact == pytest.approx(quadratic, rel=1e-4)
    linear = (
        noise_transfer(system.A, horizon)
        @ np.kron(np.eye(horizon), delta)
        @ predicted_state_map(system.A, system.B, horizon)
    )
    # the rollout's remainder beyond the linear term is second order, O(H^2 ||delta||^2),
    # against a first-order term of order ||delta||: a wrong linear map fails by far
    assert np.allclose(difference, linear, rtol=0, atol=10 * horizon**2 * np.sum(delta**2))


def test_scalar_matrices():
    a = 0.7
    scalar = LinearSystem(A=[[a]], B=np.zeros((1, 0)), Bw=[[1.0]], C=[[1.0]], Dv=[[0.0]])
    index = np.arange(5)
    assert np.allclose(asymptotics.single_step_matrix(scalar, 5), a ** np.add.outer(index, index))
    assert np.allclose(
        asymptotics.multi_step_matrix(scalar, 5), a ** np.abs(np.subtract.outer(index, index))
    )


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    state_dim=st.integers(1, 3),
    input_dim=st.integers(0, 2),
    noise_dim=st.integers(1, 3),
    horizon=st.integers(1, 6),
    radius=st.floats(0.05, 0.97),
)
@pytest.mark.checks("Prop. III.4", "Lemma A.4")
def test_ordering_ss_le_i_le_ms(seed, state_dim, input_dim, noise_dim, horizon, radius):
    rng = random_generator(seed)
    A = rng.standard_normal((state_dim, state_dim))
    A *= radius / max(np.max(np.abs(np.linalg.eigvals(A))), 1e-12)
    try:
        system = LinearSystem(
            A=A,
            B=rng.standard_normal((state_dim, input_dim)),
            Bw=rng.standard_normal((state_dim, noise_dim)),
            C=np.eye(state_dim),
            Dv=np.zeros((state_dim, state_dim)),
        )
    except ValueError:
        assume(False)
    errors = asymptotics.reducible_errors(system, horizon)
    scale = errors["MS"]
    assert errors["SS"] <= errors["I"] + 1e-9 * scale
    assert errors["I"] <= errors["MS"] + 1e-9 * scale
    assert errors["SS"] == pytest.approx(
        asymptotics.single_step_reducible_error_paper(system, horizon), rel=1e-8
    )
    assert errors["MS"] == pytest.approx(
        asymptotics.multi_step_reducible_error_sandwich(system, horizon), rel=1e-8
    )


def test_bad_horizon():
    with pytest.raises(ValueError, match="H must be"):
        asymptotics.reducible_errors(well_specified_system(0.5), 0)


@pytest.mark.parametrize("a", [0.3, 0.7, 0.95])
def test_scalar_closed_forms_and_the_efficiency_ratio(a):
    """x_{t+1} = a x_t + w_t: N Var(â) = 1 - a^2 and d(a^k)/da = k a^(k-1), so
    R_SS = sum_k k^2 a^(2(k-1)); row k of MS regresses y_{t+k} on y_t with residual
    e = sum_j a^j w, so R_MS = sum_k sum_{|tau|<k} R_y(tau) R_e(tau) / sigma_x^2 with
    R_y(tau) = a^|tau| sigma_x^2 and R_e(tau) = sum_{i=0}^{k-1-|tau|} a^(2i+|tau|) (Isserlis:
    only the pairing (y y)(e e) survives, as in the module). These give the scalar curve of the
    efficiency-ratio plot, and reducible_errors_by_horizon row by row."""
    system = scalar_system(a)
    max_horizon = 6
    table = asymptotics.reducible_errors_by_horizon(system, max_horizon)
    for horizon in range(1, max_horizon + 1):
        ks = np.arange(1, horizon + 1)
        ss = np.sum(ks**2 * a ** (2 * (ks - 1)))
        ms = 0.0
        for k in ks:
            for tau in range(-(k - 1), k):
                lag = abs(tau)
                ms += a**lag * sum(a ** (2 * i + lag) for i in range(k - lag))
        assert table["SS"][horizon - 1] == pytest.approx(ss, rel=1e-10)
        assert table["MS"][horizon - 1] == pytest.approx(ms, rel=1e-10)
        ratio = efficiency_ratio_by_a([a], horizon)["scalar"][0]
        assert ratio == pytest.approx(ss / ms, rel=1e-10)


@pytest.mark.checks("Lemma A.2", "Lemma A.3")
def test_parameter_covariances_match_a_monte_carlo():
    """Lemma A.2 (SS) and Lemma A.3 (I): N Cov(vec[Ĝ_y, Ĝ_u]) over 400 stationary datasets of
    length N = 2000 against V_SS and V_I, entry by entry within 4 SE of a sample covariance
    (Var S_ij = (V_ii V_jj + V_ij^2) / n for Gaussian estimates)."""
    system, horizon, length, n = well_specified_system(0.75), 3, 2000, 400
    keys = dataset_keys(random_key(41), n)
    _, fit = fit_predictors(system, keys, np.array([length]), horizon, stationary_start=True)
    data = simulate_from_keys(system, keys, length, stationary_start=True)
    single = regression_grams(data.outputs, data.inputs, 1, np.array([length]))
    G_y, G_u = single_step_model(single)
    truth = np.concatenate([system.A, system.B], axis=1).T.ravel()
    estimates = {
        "SS": (np.asarray(G_y)[:, 0], np.asarray(G_u)[:, 0]),
        "I": (np.asarray(fit.G_y)[:, 0], np.asarray(fit.G_u)[:, 0]),
    }
    closed = {
        "SS": asymptotics.single_step_parameter_covariance(system),
        "I": asymptotics.intermediate_parameter_covariance(system, horizon),
    }
    for name, (gy, gu) in estimates.items():
        theta = np.concatenate([gy, gu], axis=2).transpose(0, 2, 1).reshape(n, -1) - truth
        measured = length * np.cov(theta.T)
        V = closed[name]
        standard_error = np.sqrt((np.outer(np.diag(V), np.diag(V)) + V**2) / n)
        assert np.all(np.abs(measured - V) < 4 * standard_error), name


@pytest.mark.parametrize("horizon", [1, 3, 6])
@pytest.mark.parametrize(
    "system",
    [well_specified_system(0.75), scalar_system(0.6), "random"],
    ids=["2-D", "scalar", "random"],
)
def test_efficiency_gap_is_the_difference_of_props_iii1_and_iii2(system, horizon):
    """The paper's printed M_MS - M_SS and gap formula, against the two closed forms."""
    if system == "random":
        rng = random_generator(4)
        A = rng.standard_normal((3, 3))
        system = LinearSystem(
            A=0.8 * A / np.max(np.abs(np.linalg.eigvals(A))),
            B=rng.standard_normal((3, 2)),
            Bw=rng.standard_normal((3, 3)),
            C=np.eye(3),
            Dv=np.zeros((3, 3)),
        )
    gap_matrix = asymptotics.efficiency_gap_matrix(system, horizon)
    difference = asymptotics.multi_step_matrix(system, horizon) - asymptotics.single_step_matrix(
        system, horizon
    )
    assert np.allclose(gap_matrix, difference, atol=1e-10)
    gap = asymptotics.multi_step_efficiency_gap(system, horizon)
    errors = asymptotics.multi_step_reducible_error(
        system, horizon
    ) - asymptotics.single_step_reducible_error(system, horizon)
    assert gap == pytest.approx(errors, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("a", [0.3, 0.6, 0.9])
def test_scalar_gap_grows_linearly_in_the_horizon_while_ss_stays_bounded(a):
    system = scalar_system(a)
    horizons = np.arange(1, 81)
    gaps = np.array([asymptotics.multi_step_efficiency_gap(system, h) for h in horizons])
    assert np.all(np.diff(gaps) > 0)
    assert gaps[-1] - gaps[-2] == pytest.approx(asymptotics.scalar_gap_slope(a), rel=1e-4)
    # scalar SS: tr(Gamma_w M_SS Gamma_w^T) = sum_k k^2 a^(2(k-1)), bounded by (1+a^2)/(1-a^2)^3
    ss = asymptotics.single_step_reducible_error(system, 80)
    k = np.arange(1, 81)
    assert ss == pytest.approx(np.sum(k**2 * a ** (2 * (k - 1))), rel=1e-9)
    limit = (1 + a**2) / (1 - a**2) ** 3
    assert 0.99 * limit < ss <= limit * (1 + 1e-12)


def test_scalar_gap_slope_rejects_an_unstable_system():
    with pytest.raises(ValueError, match="stable"):
        asymptotics.scalar_gap_slope(1.0)
