import jax
import jax.numpy as jnp
import numpy as np
import pytest

from msbook.estimators import (
    intermediate_model,
    intermediate_predictor,
    multi_step_loss,
    multi_step_predictor,
    single_step_model,
    single_step_predictor,
)
from msbook.rollout import rollout_predictor
from msbook.simulation import simulate
from msbook.statistics import RegressionGrams, prefix_gram, regression_grams, regression_vectors
from msbook.systems import well_specified_system

HORIZON = 4


@pytest.fixture(scope="module")
def data():
    system = well_specified_system(0.75)
    trajectories = simulate(system, jax.random.key(3), n_datasets=3, length=700)
    lengths = np.array([20, 21, 64, 65, 128, 300, 513, 700])
    return system, trajectories, lengths


def _from_scratch_regression(outputs, inputs, horizon, length):
    """Plain numpy least squares on the explicit regressor and target matrices."""
    n = length - horizon
    regressors = np.hstack([outputs[:n]] + [inputs[i : i + n] for i in range(horizon)])
    targets = np.hstack([outputs[k : k + n] for k in range(1, horizon + 1)])
    coefficient, *_ = np.linalg.lstsq(regressors, targets, rcond=None)
    return coefficient.T


def test_prefix_gram_matches_direct_sum():
    rng = np.random.default_rng(0)
    vectors = rng.standard_normal((2, 200, 3))
    counts = np.array([1, 63, 64, 65, 127, 128, 200])
    grams = np.asarray(prefix_gram(vectors, counts, block_size=64))
    for g, count in enumerate(counts):
        direct = np.einsum("bti,btj->bij", vectors[:, :count], vectors[:, :count])
        assert np.allclose(grams[:, g], direct, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="counts"):
        prefix_gram(vectors, np.array([0, 5]))


@pytest.mark.parametrize("horizon", [1, HORIZON])
def test_prefix_sum_estimates_equal_refit(data, horizon):
    system, trajectories, lengths = data
    outputs, inputs = np.asarray(trajectories.outputs), np.asarray(trajectories.inputs)
    grams = regression_grams(trajectories.outputs, trajectories.inputs, horizon, lengths)
    estimates = np.asarray(multi_step_predictor(grams))
    for dataset in range(outputs.shape[0]):
        for g, length in enumerate(lengths):
            refit = _from_scratch_regression(outputs[dataset], inputs[dataset], horizon, length)
            assert np.max(np.abs(estimates[dataset, g] - refit)) < 1e-10


def test_single_step_predictor_is_the_rollout(data):
    _, trajectories, lengths = data
    grams = regression_grams(trajectories.outputs, trajectories.inputs, 1, lengths)
    G_y, G_u = single_step_model(grams)
    G = np.asarray(single_step_predictor(grams, HORIZON))
    expected = np.asarray(rollout_predictor(G_y[1, 2], G_u[1, 2], HORIZON))
    # explicit atol: numpy's default 1e-8 would hide any difference at the stated 1e-13
    assert np.allclose(G[1, 2], expected, rtol=1e-13, atol=1e-14)
    # manual rollout of a forecast
    z = np.array([0.3, -1.0, 0.5, 0.2, -0.4, 1.1])
    forecast, state = [], z[:2]
    gy, gu = np.asarray(G_y[1, 2]), np.asarray(G_u[1, 2])
    for k in range(HORIZON):
        state = gy @ state + gu @ z[2 + k : 3 + k]
        forecast.append(state)
    assert np.allclose(G[1, 2] @ z, np.concatenate(forecast), rtol=1e-12, atol=1e-13)


def test_regression_vectors_layout():
    outputs = np.arange(10.0).reshape(1, 10, 1)
    inputs = 100 + np.arange(10.0).reshape(1, 10, 1)
    vectors = np.asarray(regression_vectors(outputs, inputs, 2))
    assert vectors.shape == (1, 8, 5)
    assert np.array_equal(vectors[0, 0], [0.0, 100.0, 101.0, 1.0, 2.0])


@pytest.fixture(scope="module")
def intermediate_fits(data):
    _, trajectories, lengths = data
    single = regression_grams(trajectories.outputs, trajectories.inputs, 1, lengths)
    multi = regression_grams(trajectories.outputs, trajectories.inputs, HORIZON, lengths)
    G_y, G_u = single_step_model(single)
    return multi, (G_y, G_u), intermediate_model(multi, G_y, G_u, HORIZON)


def test_intermediate_is_a_stationary_point_and_beats_ss(intermediate_fits):
    multi, (G_y, G_u), fit = intermediate_fits
    assert bool(np.all(fit.converged))
    assert float(np.max(fit.gradient_norm)) < 1e-8
    one = RegressionGrams(*(g[0, -1] for g in multi))
    loss_i = float(multi_step_loss(fit.G_y[0, -1], fit.G_u[0, -1], one, HORIZON))
    loss_ss = float(multi_step_loss(G_y[0, -1], G_u[0, -1], one, HORIZON))
    assert loss_i < loss_ss
    # perturbing the minimiser raises the loss
    rng = np.random.default_rng(1)
    for _ in range(5):
        bump = 1e-4 * rng.standard_normal(fit.G_y[0, -1].shape)
        assert float(multi_step_loss(fit.G_y[0, -1] + bump, fit.G_u[0, -1], one, HORIZON)) > loss_i


def test_intermediate_with_horizon_one_is_single_step(data):
    _, trajectories, lengths = data
    single = regression_grams(trajectories.outputs, trajectories.inputs, 1, lengths)
    G_y, G_u = single_step_model(single)
    fit = intermediate_model(single, G_y + 0.05, G_u - 0.05, 1)
    assert np.allclose(fit.G_y, G_y, atol=1e-9) and np.allclose(fit.G_u, G_u, atol=1e-9)


def test_adam_reaches_the_same_minimiser_roughly(intermediate_fits):
    multi, (G_y, G_u), fit = intermediate_fits
    adam = intermediate_model(multi, G_y, G_u, HORIZON, method="adam", max_steps=3000)
    G_lm = np.asarray(intermediate_predictor(fit, HORIZON))
    G_adam = np.asarray(intermediate_predictor(adam, HORIZON))
    assert np.max(np.abs(G_lm[:, -1] - G_adam[:, -1])) < 1e-2
    # Adam with a fixed step of 1e-2 does not reach the LM gradient tolerance
    assert float(np.median(adam.gradient_norm)) > float(np.median(fit.gradient_norm))


def test_unknown_method(intermediate_fits):
    multi, (G_y, G_u), _ = intermediate_fits
    with pytest.raises(ValueError, match="method"):
        intermediate_model(multi, G_y, G_u, HORIZON, method="sgd")


def test_scanned_rollout_distance_matches_explicit_rollout():
    """The Hessian-friendly scan equals tr((G(G_y, G_u) - T) S (G(G_y, G_u) - T)^T)."""
    from msbook.estimators import _weighted_rollout_distance
    from msbook.rollout import rollout_predictor_numpy

    rng = np.random.default_rng(4)
    d_y, d_u, horizon = 3, 2, 6
    G_y, G_u = 0.5 * rng.standard_normal((d_y, d_y)), rng.standard_normal((d_y, d_u))
    target = rng.standard_normal((horizon * d_y, d_y + horizon * d_u))
    root = rng.standard_normal((d_y + horizon * d_u,) * 2)
    second_moment = root @ root.T
    difference = rollout_predictor_numpy(G_y, G_u, horizon) - target
    explicit = np.trace(difference @ second_moment @ difference.T)
    scanned = _weighted_rollout_distance(G_y, G_u, target, second_moment, horizon)
    assert float(scanned) == pytest.approx(explicit, rel=1e-12)


def test_large_batches_fitted_in_slices_give_the_same_fits(intermediate_fits, monkeypatch):
    """A working-set limit small enough to force 256-fit slices (with padding) changes nothing."""
    import msbook.estimators as estimators

    multi, (G_y, G_u), whole = intermediate_fits
    repeat = lambda a: jnp.concatenate([a] * 15)  # noqa: E731  (3 x 15 = 45 datasets)
    big = RegressionGrams(*(repeat(g) for g in multi))
    monkeypatch.setattr(estimators, "FIT_WORKING_SET", 1.0)
    jax.clear_caches()
    sliced = intermediate_model(big, repeat(G_y), repeat(G_u), HORIZON)
    jax.clear_caches()
    n = whole.G_y.shape[0]
    for index in (0, 1, 2, 44):
        np.testing.assert_allclose(sliced.G_y[index], whole.G_y[index % n], rtol=1e-9, atol=1e-12)
    assert bool(sliced.converged.all()) == bool(whole.converged.all())
