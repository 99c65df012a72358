"""msbook.theory.limits: the population limits of SS, I and MS from stationary Gram matrices."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from msbook.experiments.montecarlo import loss_curves, residual_loss_from_simulation
from msbook.models.grams import RegressionGrams, regression_grams
from msbook.models.kalman import innovations_form
from msbook.models.koopman import misspecified_koopman
from msbook.models.loss import empirical_loss, innovations_loss, population_loss
from msbook.models.moments import population_grams, stationary_state_covariance
from msbook.models.predictors import ESTIMATORS
from msbook.models.rollout import (
    rollout_derivatives,
    rollout_predictor,
    rollout_predictor_numpy,
)
from msbook.models.seeds import random_generator, random_key, shifted_seed
from msbook.models.simulation import simulate
from msbook.models.systems import (
    LinearSystem,
    example_system,
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.theory import koopman, limits
from msbook.theory.limits import (
    least_squares_limit,
    population_limits,
    rolled_out_minimum,
    starting_points,
    system_limits,
)


def test_least_squares_limit_is_the_normal_equations():
    grams = population_grams(misspecified_controlled_system(0.6), 3)
    G = least_squares_limit(grams)
    # the normal equations G S_zz = S_Yz, and no other G does better
    assert np.allclose(G @ grams.zz, grams.Yz, atol=1e-12)
    rng = random_generator(0)
    other = G + 1e-3 * rng.standard_normal(G.shape)
    assert population_loss(G, misspecified_controlled_system(0.6), 3) < population_loss(
        other, misspecified_controlled_system(0.6), 3
    )


def test_least_squares_limit_ignores_the_count():
    grams = population_grams(misspecified_system(0.5), 4)
    scaled = RegressionGrams(*(7.0 * np.asarray(g) for g in grams[:3]), np.asarray(7.0))
    assert np.allclose(least_squares_limit(scaled), least_squares_limit(grams), atol=1e-13)


def test_well_specified_limits_are_the_truth():
    """With C = I and D_v = 0 all three limits are G*: every estimator is consistent."""
    system = well_specified_system(0.75)
    limits = system_limits(system, 4)
    truth = rollout_predictor_numpy(system.A, system.B, 4)
    for name, G in limits.predictors.items():
        assert np.allclose(G, truth, atol=1e-8), name
    assert all(limits.converged.values())


@pytest.mark.parametrize("horizon", [1, 3, 8])
def test_misspecified_losses_are_the_population_losses_of_the_limits(horizon):
    system = misspecified_controlled_system(0.6)
    limits = system_limits(system, horizon)
    for name, G in limits.predictors.items():
        assert limits.losses[name] == pytest.approx(
            float(population_loss(G, system, horizon)), rel=1e-12
        )
    assert limits.intermediate.bias == pytest.approx(limits.losses["I"], rel=1e-10)
    if horizon == 1:  # one step: the three classes coincide
        assert limits.losses["SS"] == pytest.approx(limits.losses["MS"], rel=1e-10)


def test_rolled_out_minimum_is_no_worse_than_any_of_its_starts():
    system = misspecified_system(0.9)
    grams = population_grams(system, 6)
    single = least_squares_limit(population_grams(system, 1))
    starts = starting_points((single[:, :1], single[:, 1:]), least_squares_limit(grams), 0, 0)
    best = rolled_out_minimum(grams, 6, *starts)
    for G_y, G_u in zip(*starts, strict=True):
        start_loss = float(population_loss(rollout_predictor_numpy(G_y, G_u, 6), system, 6))
        assert best.bias <= start_loss + 1e-12 * abs(start_loss)
    assert best.converged and best.n_starts == starts[0].shape[0]


def _rosenbrock(thetas):
    """Rosenbrock's valley as residuals, r = (10 (x_2 - x_1^2), 1 - x_1), for every start."""
    x1, x2 = thetas[:, 0], thetas[:, 1]
    r = np.stack([10 * (x2 - x1**2), 1 - x1], axis=1)
    J = np.zeros((thetas.shape[0], 2, 2))
    J[:, 0, 0], J[:, 0, 1], J[:, 1, 0] = -20 * x1, 10.0, -1.0
    return r, J


def test_multi_start_levenberg_marquardt_finds_the_valley_floor_from_every_start():
    starts = np.array([[-1.2, 1.0], [2.0, -1.0], [0.0, 0.0], [1.0, 1.0], [np.inf, 0.0]])
    thetas, costs = limits.multi_start_levenberg_marquardt(_rosenbrock, starts)
    np.testing.assert_allclose(thetas[:4], 1.0, atol=1e-9)
    assert np.all(costs[:4] <= 1e-20)
    assert np.isinf(costs[4])  # a start with a non-finite residual stays put, flagged by inf
    for start, theta in zip(starts[:4], thetas[:4], strict=True):
        oracle = scipy.optimize.least_squares(lambda t: _rosenbrock(t[None])[0][0], start)
        np.testing.assert_allclose(theta, oracle.x, atol=1e-7)


def test_multi_start_descent_ends_where_scipy_does_on_the_rollout_problem():
    """Every start of rolled_out_minimum, descended alone by scipy's Levenberg-Marquardt (the
    oracle, finite-difference Jacobian) and by the batched one: the same end costs."""
    system = misspecified_controlled_system(0.7)
    horizon = 8
    grams = population_grams(system, horizon)
    single = least_squares_limit(population_grams(system, 1))
    starts_y, starts_u = starting_points(
        (single[:, :1], single[:, 1:]), least_squares_limit(grams), 0, 0
    )
    target = least_squares_limit(grams)
    factor = np.linalg.cholesky(np.asarray(grams.zz))

    def residuals(thetas):
        G, dG = rollout_derivatives(thetas.reshape(-1, 1, 2), horizon, order=1)
        r = ((G - target) @ factor).reshape(thetas.shape[0], -1)
        return r, np.swapaxes((dG @ factor).reshape(*thetas.shape, -1), 1, 2)

    thetas = np.concatenate([starts_y, starts_u], axis=2).reshape(-1, 2)
    _, costs = limits.multi_start_levenberg_marquardt(residuals, thetas)
    for theta, cost in zip(thetas, costs, strict=True):
        oracle = scipy.optimize.least_squares(
            lambda t: residuals(t[None])[0][0], theta, method="lm", xtol=1e-14
        )
        assert cost == pytest.approx(oracle.cost, rel=1e-9, abs=1e-14)


def test_multi_start_levenberg_marquardt_is_deprecated_for_the_damped_newton_solver():
    with pytest.warns(DeprecationWarning, match="damped_newton.minimise_sum_of_squares"):
        limits.multi_start_levenberg_marquardt(_rosenbrock, np.array([[0.0, 0.0]]))


def test_a_population_minimum_that_runs_out_of_steps_says_so(monkeypatch):
    """With one exact-Hessian step allowed, the minimum of I is not polished: unconverged."""
    system = misspecified_system(0.9)
    grams = population_grams(system, 6)
    single = least_squares_limit(population_grams(system, 1))
    starts = starting_points((single[:, :1], single[:, 1:]), least_squares_limit(grams), 0, 0)
    assert rolled_out_minimum(grams, 6, *starts).converged
    monkeypatch.setattr(limits, "POPULATION_MAX_STEPS", 1)
    assert not rolled_out_minimum(grams, 6, *starts).converged


def test_rolled_out_minimum_needs_a_start_with_a_finite_loss():
    grams = population_grams(misspecified_system(0.5), 3)
    starts = (np.full((2, 1, 1), np.inf), np.zeros((2, 1, 0)))
    with pytest.raises(ValueError, match="finite"):
        rolled_out_minimum(grams, 3, *starts)


def test_koopman_limits_come_from_the_same_code():
    """koopman.limit_losses is population_limits on the lifted process's Grams."""
    system = misspecified_koopman(0.9)
    limits = population_limits(population_grams(system, 1), population_grams(system, 5), 5)
    losses = koopman.limit_losses(system, 5)
    for name in ("SS", "I", "MS"):
        assert losses[name] == pytest.approx(limits.losses[name], rel=1e-12)
    assert np.isnan(losses["Bayes"])


# --- Section IV: the biases, by the direct route and as the paper prints them ---------------------


def multi_step_bias(system, horizon):
    """Oracle: B(MS) = L(G_MS) by population_loss (a route apart from loss_from_grams)."""
    G = least_squares_limit(population_grams(system, horizon))
    return float(population_loss(G, system, horizon))


def single_step_bias(system, horizon):
    """Oracle: B(SS) = L(G(G_y, G_u)) by population_loss."""
    G_y, G_u = limits.single_step_limit(system)
    return float(population_loss(rollout_predictor_numpy(G_y, G_u, horizon), system, horizon))


def random_partially_observed(seed, state_dim=3, output_dim=1, input_dim=0, radius=0.9):
    rng = random_generator(seed)
    A = rng.standard_normal((state_dim, state_dim))
    A *= radius / np.max(np.abs(np.linalg.eigvals(A)))
    return LinearSystem(
        A=A,
        B=rng.standard_normal((state_dim, input_dim)),
        Bw=rng.standard_normal((state_dim, state_dim)),
        C=rng.standard_normal((output_dim, state_dim)),
        Dv=np.eye(output_dim) * rng.uniform(0.3, 1.5),
    )


@pytest.mark.parametrize("seed", range(5))
def test_two_loss_routes_agree(seed):
    system = random_partially_observed(seed, output_dim=1 + seed % 2)
    rng = random_generator(100 + seed)
    horizon = 4
    G = rng.standard_normal((horizon * system.output_dim, system.output_dim))
    assert population_loss(G, system, horizon) == pytest.approx(
        innovations_loss(G, system, horizon), rel=1e-9
    )


def test_riccati_identities():
    system = misspecified_system(0.75)
    form = innovations_form(system)
    # Sigma_x = Sigma_x̂ + S: the state splits into the Kalman prediction and its error
    assert np.allclose(
        stationary_state_covariance(system),
        form.predictor_covariance + form.error_covariance,
        rtol=1e-10,
    )


def test_population_loss_matches_long_simulation():
    system = random_partially_observed(7, output_dim=1, input_dim=1, radius=0.8)
    horizon = 3
    rng = random_generator(8)
    G = 0.3 * rng.standard_normal((horizon, 1 + horizon))
    data = simulate(system, random_key(9), 32, 30_000, stationary_start=True)
    grams = regression_grams(data.outputs, data.inputs, horizon, np.array([30_000]))
    per_rollout = np.asarray(empirical_loss(G, grams))[:, 0]
    standard_error = per_rollout.std(ddof=1) / np.sqrt(per_rollout.size)
    assert abs(per_rollout.mean() - population_loss(G, system, horizon)) < 4 * standard_error


@pytest.mark.checks("Prop. IV.1")
@pytest.mark.parametrize("a", [0.5, 0.75, 0.9])
def test_paper_multi_step_formula_is_right(a):
    system = misspecified_system(a)
    assert limits.multi_step_bias_paper(system, 5) == pytest.approx(
        multi_step_bias(system, 5), rel=1e-10
    )


@pytest.mark.checks("Prop. IV.2")
@pytest.mark.parametrize("a", [0.5, 0.75, 0.9])
def test_paper_single_step_formula_contradicts_horizon_one(a):
    """At H = 1 SS and MS fit the same class: both biases must equal the residual of the
    one-step regression, estimated here from simulated autocovariances (an independent
    route); the formula as printed (Sigma_x̂ where Sigma_x belongs) lies far from it."""
    system = misspecified_system(a)
    length = 20_000
    simulated, standard_error = residual_loss_from_simulation(
        system, 1, n_datasets=32, length=length, seed=shifted_seed(4)
    )
    # tolerance: 4 SE, plus the in-sample residual's downward bias d_z / n (d_z = 1) relative
    tolerance = 4 * standard_error + simulated / length
    assert abs(single_step_bias(system, 1) - simulated) < tolerance
    assert abs(multi_step_bias(system, 1) - simulated) < tolerance
    # refuted, not borderline: outside twice the band that accepts the two above
    assert limits.single_step_bias_paper(system, 1) - simulated > 2 * tolerance
    # The direct single-step limit is E[y_{t+1} y_t^T] Sigma_y^{-1} = C A Sigma_x C^T Sigma_y^{-1}
    sigma_x = stationary_state_covariance(system)
    expected = (
        system.C @ system.A @ sigma_x @ system.C.T @ np.linalg.inv(limits.output_covariance(system))
    )
    # entries are O(1): rtol 1e-10 with an explicit atol (numpy's default 1e-8 would dominate)
    assert np.allclose(limits.single_step_limit(system)[0], expected, rtol=1e-10, atol=1e-12)


@pytest.mark.checks("Prop. IV.1")
@pytest.mark.parametrize("horizon", [2, 5])
def test_multi_step_bias_matches_simulated_autocovariances(horizon):
    """Prop. IV.1: B(MS) = min_G L(G) against the residual of least squares on long rollouts."""
    system = misspecified_system(0.75)
    length = 20_000
    simulated, standard_error = residual_loss_from_simulation(
        system, horizon, n_datasets=32, length=length, seed=shifted_seed(5)
    )
    tolerance = 4 * standard_error + simulated * horizon / length  # d_z = 1, d_Y = H
    assert abs(multi_step_bias(system, horizon) - simulated) < tolerance


@pytest.mark.checks("Example")
def test_example_spectral_radius():
    system = example_system()
    assert system.spectral_radius == pytest.approx(0.9)
    assert round(limits.single_step_spectral_radius(system), 2) == 0.99
    paper = np.max(np.abs(np.linalg.eigvals(limits.paper_single_step_coefficient(system))))
    assert round(paper, 2) == 0.97


@pytest.mark.checks("Prop. IV.3")
def test_intermediate_is_the_global_minimum_for_scalar_output():
    system = misspecified_system(0.9)
    horizon = 8
    limit = limits.system_limits(system, horizon).intermediate
    grid = np.linspace(-1.5, 1.5, 3001)
    # the rolled-out class at d_y = 1 without inputs: G(g) = [g; g^2; ...; g^H]
    rolled_out = grid[:, None, None] ** np.arange(1, horizon + 1)[None, :, None]
    losses = population_loss(rolled_out, system, horizon)
    assert limit.converged
    assert limit.bias <= min(losses) + 1e-9
    assert limit.bias >= min(losses) - 1e-3  # the grid is fine enough to come close


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    state_dim=st.integers(2, 3),
    output_dim=st.integers(1, 2),
    input_dim=st.integers(0, 1),
)
@pytest.mark.checks("Lemma B.1")
def test_single_step_spectral_radius_at_most_one(seed, state_dim, output_dim, input_dim):
    """Lemma B.1 on random partially observed systems (with inputs and d_y = 2)."""
    try:
        system = random_partially_observed(seed, state_dim, output_dim, input_dim)
    except ValueError:
        assume(False)
    assert limits.single_step_spectral_radius(system) <= 1 + 1e-12


def _independent_global_minimum(system, horizon, n_starts, seed):
    """min over the rolled-out class of L by BFGS from random starts (jax.grad gradients),
    sharing nothing with limits.system_limits but the Gram blocks."""
    grams = population_grams(system, horizon)
    d_y, d_u = system.output_dim, system.input_dim
    zz, Yz, YY = (jnp.asarray(g) for g in grams[:3])

    def loss(theta):
        G = rollout_predictor(
            theta[: d_y * d_y].reshape(d_y, d_y), theta[d_y * d_y :].reshape(d_y, d_u), horizon
        )
        return jnp.trace(YY) - 2 * jnp.sum(G * Yz) + jnp.sum((G @ zz) * G)

    value_and_grad = jax.jit(jax.value_and_grad(loss))
    rng = random_generator(seed)
    best = np.inf
    for _ in range(n_starts):
        start = rng.uniform(-1, 1, d_y * d_y + d_y * d_u)
        start[: d_y * d_y] /= d_y  # keep the random G_y roughly stable
        result = scipy.optimize.minimize(
            lambda t: tuple(np.asarray(v, dtype=float) for v in value_and_grad(jnp.asarray(t))),
            start,
            jac=True,
            method="BFGS",
            options={"gtol": 1e-10, "maxiter": 2000},
        )
        if np.isfinite(result.fun):
            best = min(best, float(result.fun))
    return best


@pytest.mark.parametrize(
    "name",
    ["control system a = 0.6, H = 20", "two outputs, seed 3", "two outputs, seed 8, input"],
)
@pytest.mark.checks("Prop. IV.3", "Prop. IV.4")
def test_intermediate_limit_against_an_independent_global_search(name):
    """Prop. IV.3 / IV.4: B(I) is the minimum over the class (so MS <= I <= SS holds for the
    computed numbers), checked against 40 random-start BFGS runs: none finds a lower loss
    beyond rounding. Also: the polished minimum reports convergence."""
    if name.startswith("control"):
        system, horizon = misspecified_controlled_system(0.6), 20
    else:
        seed = int(name.split("seed ")[1].split(",")[0])
        system = random_partially_observed(seed, 3, 2, int("input" in name))
        horizon = 5
    limit = limits.system_limits(system, horizon).intermediate
    assert limit.converged
    found = _independent_global_minimum(system, horizon, n_starts=40, seed=1)
    assert limit.bias <= found + 1e-9 * abs(found)


@pytest.mark.checks("Prop. IV.1", "Prop. IV.2", "Prop. IV.3", "Prop. IV.4")
def test_biases_match_a_long_simulation():
    """B(SS), B(I), B(MS) against fits on long datasets, extrapolated to N -> infinity.

    The mean loss at one N is >= B for MS and I by construction, so a bound below cannot
    fail for them. Instead E L(Ĝ_N) = B + v / N is fitted per dataset through N = 15,000 and
    60,000 (the same datasets, so the O(1/N) term is measured, not assumed), and its
    intercept must lie within 4 standard errors of B on either side.
    """
    system = misspecified_system(0.5)
    horizon = 5
    curves = loss_curves(
        system, horizon, [15_000, 60_000], n_datasets=40, seed=shifted_seed(21), chunk_size=20
    )
    errors = limits.system_limits(system, horizon).losses
    assert curves.quantity == "loss"
    for name in ESTIMATORS:
        estimate, standard_error = curves.extrapolated_limit(name)
        assert abs(estimate - errors[name]) <= 4 * standard_error
    # the paper's SS formula is refuted by the same data
    estimate, standard_error = curves.extrapolated_limit("SS")
    assert abs(estimate - limits.single_step_bias_paper(system, horizon)) > 10 * standard_error


@pytest.mark.checks("Fig. 3")
def test_fig3_printed_formula_column_is_the_loss_of_the_printed_rollout():
    """Fig. 3's dotted line: Prop. IV.2 as printed equals the direct-route loss L(G̃) of
    G̃ = [M; ...; M^H], M = C A Sigma_x̂ C^T Sigma_y^{-1}, with Sigma_x̂ = Sigma_x - S built here
    from scipy's filter Riccati solution (not from msbook.models.kalman)."""
    system = example_system()
    table = limits.biases_by_horizon(system, 30, include_paper=True)
    A, C = system.A, system.C
    noise, sensor = system.Bw @ system.Bw.T, system.Dv @ system.Dv.T
    error_covariance = scipy.linalg.solve_discrete_are(A.T, C.T, noise, sensor)
    sigma_x = scipy.linalg.solve_discrete_lyapunov(A, noise)
    sigma_y = C @ sigma_x @ C.T + sensor
    M = C @ A @ (sigma_x - error_covariance) @ C.T @ np.linalg.inv(sigma_y)
    for horizon in (1, 5, 30):
        rollout = np.vstack([np.linalg.matrix_power(M, k) for k in range(1, horizon + 1)])
        expected = population_loss(rollout, system, horizon)
        assert table["SS (paper)"][horizon - 1] == pytest.approx(expected, rel=1e-9)
        row = limits.system_limits(system, horizon).losses
        for name in ESTIMATORS:
            assert table[name][horizon - 1] == pytest.approx(row[name], rel=1e-12)
