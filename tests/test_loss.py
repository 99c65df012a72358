"""Population and empirical losses, against explicit residuals, a Monte Carlo and each other."""

import jax.numpy as jnp
import numpy as np
import pytest

from msbook.models.grams import RegressionGrams, regression_grams
from msbook.models.kalman import innovations_matrices
from msbook.models.loss import (
    empirical_loss,
    excess_loss,
    innovations_loss,
    loss_from_grams,
    population_loss,
)
from msbook.models.moments import population_grams, regressor_covariance
from msbook.models.rollout import noise_response, true_predictor
from msbook.models.seeds import random_generator, random_key
from msbook.models.simulation import simulate
from msbook.models.systems import (
    LinearSystem,
    example_system,
    misspecified_controlled_system,
    misspecified_system,
)


def _random_predictors(shape, seed):
    return 0.3 * random_generator(seed).standard_normal(shape)


def test_excess_loss_is_the_weighted_trace_for_each_predictor_of_a_batch():
    rng = random_generator(0)
    root = rng.standard_normal((5, 5))
    sigma = root @ root.T
    G_star = rng.standard_normal((4, 5))
    G = rng.standard_normal((2, 3, 4, 5))
    ours = np.asarray(excess_loss(jnp.asarray(G), jnp.asarray(G_star), jnp.asarray(sigma)))
    assert ours.shape == (2, 3)
    for index in np.ndindex(2, 3):
        difference = G[index] - G_star
        assert ours[index] == pytest.approx(np.trace(difference @ sigma @ difference.T), rel=1e-12)
    assert float(excess_loss(jnp.asarray(G_star), jnp.asarray(G_star), jnp.asarray(sigma))) == 0


def test_well_specified_loss_splits_into_excess_and_noise(rich_system):
    """L(G) = ||(G - G*) Sigma_z^{1/2}||_F^2 + ||Gamma_w||_F^2 (the module's identity), with
    L from the stationary moments of (y, u) and the excess from Sigma_z and G*."""
    horizon = 3
    g_star = true_predictor(rich_system.A, rich_system.B, horizon)
    noise = np.sum(noise_response(rich_system.A, rich_system.Bw, horizon) ** 2)
    sigma_z = regressor_covariance(rich_system, horizon)
    G = g_star + _random_predictors((4,) + g_star.shape, seed=1)
    losses = population_loss(G, rich_system, horizon)
    assert losses.shape == (4,)
    excess = np.asarray(excess_loss(jnp.asarray(G), jnp.asarray(g_star), jnp.asarray(sigma_z)))
    np.testing.assert_allclose(losses, excess + noise, rtol=1e-10)
    assert float(population_loss(g_star, rich_system, horizon)) == pytest.approx(noise, rel=1e-10)


@pytest.fixture(scope="module")
def short_rollouts():
    system = misspecified_controlled_system(0.5)
    trajectories = simulate(system, random_key(4), n_datasets=3, length=200)
    return system, trajectories


def test_empirical_loss_is_the_mean_squared_residual(short_rollouts):
    _, trajectories = short_rollouts
    horizon, lengths = 3, np.array([50, 200])
    outputs, inputs = np.asarray(trajectories.outputs), np.asarray(trajectories.inputs)
    grams = regression_grams(trajectories.outputs, trajectories.inputs, horizon, lengths)
    G = _random_predictors((3, 2, horizon, 1 + horizon), seed=2)
    ours = np.asarray(empirical_loss(jnp.asarray(G), grams))
    assert ours.shape == (3, 2)
    for dataset in range(3):
        for g, length in enumerate(lengths):
            n = length - horizon
            y, u = outputs[dataset], inputs[dataset]
            z = np.hstack([y[:n]] + [u[i : i + n] for i in range(horizon)])
            Y = np.hstack([y[k : k + n] for k in range(1, horizon + 1)])
            residual = Y - z @ G[dataset, g].T
            assert ours[dataset, g] == pytest.approx(np.mean(np.sum(residual**2, 1)), rel=1e-10)


def test_loss_from_grams_is_the_numpy_twin_of_empirical_loss(short_rollouts):
    _, trajectories = short_rollouts
    grams = regression_grams(trajectories.outputs, trajectories.inputs, 3, np.array([200]))
    one = RegressionGrams(*(np.asarray(g)[1, 0] for g in grams))
    G = _random_predictors((5, 3, 4), seed=3)
    ours = loss_from_grams(G, one)
    assert ours.shape == (5,)
    reference = np.asarray(
        empirical_loss(jnp.asarray(G), RegressionGrams(*(jnp.asarray(g) for g in one)))
    )
    np.testing.assert_allclose(ours, reference, rtol=1e-12)


def test_population_loss_is_empirical_loss_on_population_grams():
    system, horizon = misspecified_controlled_system(0.75), 4
    grams = population_grams(system, horizon)
    G = _random_predictors((3, horizon, 1 + horizon), seed=4)
    jax_grams = RegressionGrams(*(jnp.asarray(g) for g in grams))
    np.testing.assert_allclose(
        population_loss(G, system, horizon),
        np.asarray(empirical_loss(jnp.asarray(G), jax_grams)),
        rtol=1e-12,
    )


def test_population_loss_matches_a_monte_carlo_of_stationary_rollouts():
    """Partially observed, with an input and sensor noise: the mean over independent datasets
    of the empirical loss of a fixed G is within 5 standard errors of L(G)."""
    system = LinearSystem(
        A=np.array([[0.6, 0.4], [-0.3, 0.5]]),
        B=np.array([[0.0], [1.0]]),
        Bw=np.array([[0.5, 0.0], [0.2, 0.4]]),
        C=np.array([[1.0, 0.5]]),
        Dv=np.array([[0.3]]),
    )
    horizon, length = 2, 1000
    G = np.array([[0.5, 0.4, 0.0], [0.2, 0.3, 0.4]])
    trajectories = simulate(system, random_key(9), 48, length, stationary_start=True)
    grams = regression_grams(trajectories.outputs, trajectories.inputs, horizon, [length])
    samples = np.asarray(empirical_loss(jnp.broadcast_to(jnp.asarray(G), (48, 1, 2, 3)), grams))
    mean, error = samples.mean(), samples.std(ddof=1) / np.sqrt(samples.size)
    expected = float(population_loss(G, system, horizon))
    assert abs(mean - expected) <= 5 * error
    assert error < 0.02 * expected  # the check is sharp


@pytest.mark.parametrize(
    "system", [example_system(), misspecified_system(0.5)], ids=["example", "misspecified"]
)
@pytest.mark.parametrize("horizon", [1, 4])
def test_innovations_loss_equals_the_direct_population_loss(system, horizon):
    """Section IV's decomposition against the stationary-moment route, for several G; and
    the loss of the population least-squares predictor lies above the floor ||Gamma_e||_F^2."""
    _, g_star, gamma_e = innovations_matrices(system, horizon)
    candidates = [g_star, np.zeros_like(g_star)]
    candidates += list(g_star + _random_predictors((3,) + g_star.shape, seed=horizon))
    grams = population_grams(system, horizon)
    least_squares = np.linalg.solve(np.asarray(grams.zz), np.asarray(grams.Yz).T).T
    candidates.append(least_squares)
    for G in candidates:
        assert innovations_loss(G, system, horizon) == pytest.approx(
            float(population_loss(G, system, horizon)), rel=1e-10
        )
    floor = np.sum(gamma_e**2)
    assert float(population_loss(least_squares, system, horizon)) >= floor * (1 - 1e-12)
    # least squares minimises L: no candidate does better
    losses = [float(population_loss(G, system, horizon)) for G in candidates]
    assert min(losses) == pytest.approx(losses[-1], rel=1e-12)
