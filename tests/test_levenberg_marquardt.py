"""msbook.fit.levenberg_marquardt: the batched damped-Newton solver behind the I fit."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

from msbook.experiments.montecarlo import fit_predictors
from msbook.fit import levenberg_marquardt
from msbook.fit.estimators import least_squares, single_step_model
from msbook.fit.levenberg_marquardt import (
    FIT_SLOTS,
    minimise_rollout_distance,
    pool_slots,
    queue_size,
)
from msbook.models.grams import regression_grams
from msbook.models.rollout import rollout_predictor, rollout_predictor_numpy
from msbook.models.seeds import random_key
from msbook.models.simulation import dataset_keys, simulate
from msbook.models.systems import LinearSystem, misspecified_system


@pytest.mark.parametrize("derivatives", ["structured", "autodiff"])
@pytest.mark.parametrize("horizon, d_u", [(3, 0), (5, 2), (22, 1)])
def test_minimiser_is_stationary_and_matches_scipy(rollout_problem, horizon, d_u, derivatives):
    """Every fit of a batch stops at ||grad f|| <= tolerance, at scipy's LM minimiser, with
    either way of differentiating f."""
    d_y, n = 2, 4
    target, second_moment, G_y, G_u = rollout_problem(2, horizon, d_y, d_u, n)
    start_y, start_u = jnp.asarray(G_y * 0.9), jnp.asarray(G_u * 0.9)
    fit = jax.jit(minimise_rollout_distance, static_argnums=(4, 5, 8))(
        target, second_moment, start_y, start_u, horizon, 60, 1e-10, None, derivatives
    )
    assert np.all(np.asarray(fit.gradient_norm) <= 1e-10)
    for i in range(n):
        factor = np.linalg.cholesky(np.asarray(second_moment[i]))

        def residual(theta, i=i, factor=factor):
            gy, gu = theta[: d_y * d_y].reshape(d_y, d_y), theta[d_y * d_y :].reshape(d_y, d_u)
            difference = rollout_predictor_numpy(gy, gu, horizon) - np.asarray(target[i])
            return (difference @ factor).ravel()

        theta0 = np.concatenate([np.asarray(start_y[i]).ravel(), np.asarray(start_u[i]).ravel()])
        reference = scipy.optimize.least_squares(
            residual, theta0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15
        ).x
        ours = np.concatenate([np.asarray(fit.G_y[i]).ravel(), np.asarray(fit.G_u[i]).ravel()])
        assert np.allclose(ours, reference, atol=1e-7), i
    assert np.all(np.asarray(fit.steps) >= 1)


def _explicit_gradient_norm(target, second_moment, G_y, G_u, horizon):
    """||grad f|| at (G_y, G_u) by jax.grad of the explicit f = tr((G - T) S (G - T)^T)."""

    def objective(gy, gu, t, m):
        difference = rollout_predictor(gy, gu, horizon) - t
        return jnp.trace(difference @ m @ difference.T)

    gradient = jax.vmap(jax.grad(objective, argnums=(0, 1)))(G_y, G_u, target, second_moment)
    return np.sqrt(sum(np.sum(np.asarray(g) ** 2, axis=(1, 2)) for g in gradient))


@pytest.mark.parametrize("max_steps", [1, 60])
def test_the_reported_gradient_norm_is_that_of_the_returned_fit(
    rollout_problem, monkeypatch, max_steps
):
    """For a solver that never stores ||grad f|| (every fit 0 and "converged"): the norm each
    fit reports equals jax.grad of the explicit objective at the returned (G_y, G_u), in a
    pool of 2 slots refilled from a queue of 6 fits. One step is too few to converge, so
    with max_steps = 1 every fit must be reported unconverged."""
    horizon, d_y, d_u, n = 4, 2, 1, 6
    target, second_moment, G_y, G_u = rollout_problem(3, horizon, d_y, d_u, n)
    monkeypatch.setattr(levenberg_marquardt, "FIT_SLOTS", 2)
    fit = jax.jit(minimise_rollout_distance, static_argnums=(4, 5))(
        target,
        second_moment,
        jnp.asarray(0.8 * G_y),
        jnp.asarray(0.8 * G_u),
        horizon,
        max_steps,
        1e-9,
    )
    explicit = _explicit_gradient_norm(target, second_moment, fit.G_y, fit.G_u, horizon)
    np.testing.assert_allclose(np.asarray(fit.gradient_norm), explicit, rtol=1e-6, atol=1e-12)
    if max_steps == 1:
        assert np.all(explicit > 1e-3) and not np.any(np.asarray(fit.gradient_norm) <= 1e-9)
    else:
        assert np.all(explicit <= 1e-9)


def _partially_observed_system() -> LinearSystem:
    """Three states, two noisy outputs, one input: a misspecified (non-Markov) output model."""
    return LinearSystem(
        A=np.array([[0.7, 0.3, 0.0], [-0.2, 0.6, 0.2], [0.0, 0.2, 0.5]]),
        B=np.array([[1.0], [0.0], [0.5]]),
        Bw=0.5 * np.eye(3),
        C=np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]]),
        Dv=0.3 * np.eye(2),
    )


# The unrolled power recursion (H = 5 <= UNROLL_UP_TO) and its loop (H = 12), one system each:
# tests/test_intermediate_objective.py compares the derivatives themselves over more shapes.
@pytest.mark.parametrize(("system_name", "horizon"), [("partially observed", 5), ("rich", 12)])
def test_structured_fit_equals_the_autodiff_fit(rich_system, system_name, horizon):
    """The closed-form derivatives change nothing but speed: on I fits of simulated data from a
    fully observed system (three outputs, two inputs) and a partially observed one (two noisy
    outputs, one input), both routes reach the same minimiser, the same convergence verdict
    and (but for rounding ties) the same number of accepted steps."""
    system = rich_system if system_name == "rich" else _partially_observed_system()
    lengths = np.array([40, 80, 200, 600])
    data = simulate(system, random_key(7), 6, int(lengths.max()))
    single = regression_grams(data.outputs, data.inputs, 1, lengths)
    multi = regression_grams(data.outputs, data.inputs, horizon, lengths)
    flat = lambda a: a.reshape(-1, *a.shape[2:])  # noqa: E731
    G_y, G_u = (flat(g) for g in single_step_model(single))
    target = flat(least_squares(multi))
    second_moment = flat(multi.zz / multi.count[..., None, None])
    fits = {
        derivatives: jax.jit(minimise_rollout_distance, static_argnums=(4, 5, 8))(
            target, second_moment, G_y, G_u, horizon, 60, 1e-8, None, derivatives
        )
        for derivatives in ("structured", "autodiff")
    }
    ours, baseline = fits["structured"], fits["autodiff"]
    assert np.all(np.asarray(baseline.gradient_norm) <= 1e-8)
    assert np.all(np.asarray(ours.gradient_norm) <= 1e-8)
    for name in ("G_y", "G_u"):
        np.testing.assert_allclose(getattr(ours, name), getattr(baseline, name), rtol=0, atol=1e-9)
    assert np.mean(np.asarray(ours.steps) == np.asarray(baseline.steps)) >= 0.95


def test_pools_are_bounded_at_every_horizon():
    """No batch steps more than FIT_SLOTS fits together, at H = 5 as at H = 20."""
    for horizon in (1, 5, 20):
        assert pool_slots(10**6, horizon, 2, 1) <= FIT_SLOTS
    assert pool_slots(100, 5, 2, 1) == 100


def test_queues_hold_a_bounded_amount_of_data():
    """Fig. 1's chunk (50,250 fits at H = 5) is one queue; at H = 20 queues are shorter but
    never shorter than a pool."""
    assert queue_size(50_250, 5, 2, 1) == 50_250
    assert pool_slots(10**6, 20, 2, 1) <= queue_size(10**6, 20, 2, 1) < 50_000
    assert queue_size(10, 20, 2, 1) == 10
    for n_fits in (25_000, 50_000, 10**6):  # equal queues: less than one fit of padding each
        size = queue_size(n_fits, 20, 2, 1)
        n_queues = -(-n_fits // size)
        assert n_queues * size - n_fits < n_queues


def test_pool_results_do_not_depend_on_the_order_of_the_batch(rollout_problem, monkeypatch):
    """Each fit's steps are its own: fitting the batch reversed, through a pool of 3 slots
    that refill as fits stop at different steps, gives each problem the same result."""
    horizon, d_y, d_u, n = 5, 2, 1, 12
    target, second_moment, G_y, G_u = rollout_problem(4, horizon, d_y, d_u, n)
    start_y, start_u = jnp.asarray(G_y * 0.7), jnp.asarray(G_u * 0.7)
    monkeypatch.setattr(levenberg_marquardt, "FIT_SLOTS", 3)
    fit = jax.jit(minimise_rollout_distance, static_argnums=(4, 5))
    forward = fit(target, second_moment, start_y, start_u, horizon, 60, 1e-10)
    assert len(set(np.asarray(forward.steps).tolist())) > 1  # the slots do refill unevenly
    backward = fit(
        target[::-1], second_moment[::-1], start_y[::-1], start_u[::-1], horizon, 60, 1e-10
    )
    np.testing.assert_allclose(backward.G_y[::-1], forward.G_y, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(backward.steps[::-1], forward.steps)


def test_a_fit_starting_at_near_zero_curvature_converges():
    """Fig. 2's dataset 1263 at N = 20: at SS the curvature is 7e-4 against a gradient of 2.7,
    so damping relative to the Hessian's diagonal must grow about 4^20-fold before a step is
    short enough to be accepted: with MAX_REJECTIONS_IN_A_ROW = 20 the fit converges."""
    system = misspecified_system(0.5)
    keys = dataset_keys(jax.random.key(0), 2500)[1263:1264]
    _, fit = fit_predictors(system, keys, np.array([20]), 5)
    assert bool(fit.converged.all()) and int(fit.steps.ravel()[0]) >= 1
