"""The predictors at p lags (msbook.models.lags): layout, least squares, the fit of I."""

import jax.numpy as jnp
import numpy as np
import pytest

from msbook.models.lags import (
    companion_rollout,
    companion_rollout_derivatives,
    intermediate_lagged_fit,
    lagged_predictors,
    lagged_regression_vectors,
    multistep_loss,
)
from msbook.models.rollout import rollout_derivatives, rollout_predictor_numpy
from msbook.models.systems import LinearSystem
from msbook.theory.lagged import lagged_second_moment


def _arx_series(length: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """An ARX(2) series with one input and MA noise (so that no finite AR order is exact)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(length, 1))
    e = rng.normal(size=length + 1)
    y = np.zeros((length, 1))
    for t in range(2, length):
        y[t] = 0.5 * y[t - 1] + 0.2 * y[t - 2] + 0.8 * u[t - 1] + e[t] + 0.6 * e[t - 1]
    return y, u


def _sample_moment(outputs, inputs, horizon, lags):
    w = lagged_regression_vectors(outputs, inputs, horizon, lags)
    return np.einsum("...ta,...tb->...ab", w, w)  # a sum: least squares is scale free


def test_companion_rollout_at_one_lag_is_the_rollout_predictor():
    rng = np.random.default_rng(0)
    A, B = 0.4 * rng.normal(size=(2, 2)), rng.normal(size=(2, 3))
    expected = rollout_predictor_numpy(A, B, 4)  # rollout_predictor's NumPy twin
    np.testing.assert_allclose(companion_rollout(A, B, 4), expected, atol=1e-15)
    batched = companion_rollout(np.stack([A, 2 * A]), np.stack([B, B]), 4)
    np.testing.assert_allclose(batched[0], expected, atol=1e-15)
    assert batched.shape == (2, 8, 2 + 12)


def test_companion_rollout_places_the_lags_and_the_inputs():
    # y_{t+1} = a1 y_t + a2 y_{t-1} + b u_t over H = 3
    a1, a2, b = 0.5, 0.25, 2.0
    G = companion_rollout(np.array([[a1, a2]]), np.array([[b]]), 3)
    second = [a1 * a1 + a2, a1 * a2]
    third = [a1 * second[0] + a2 * a1, a1 * second[1] + a2 * a2]
    expected = [
        [a1, a2, b, 0.0, 0.0],
        [*second, a1 * b, b, 0.0],
        [*third, (a1 * a1 + a2) * b, a1 * b, b],
    ]
    np.testing.assert_allclose(G, expected, atol=1e-15)


def test_rollout_derivatives_are_exact():
    rng = np.random.default_rng(1)
    A, B = 0.4 * rng.normal(size=(2, 2)), rng.normal(size=(2, 1))
    model = np.hstack([A, B])
    for mine, reference in zip(
        companion_rollout_derivatives(A, B, 3), rollout_derivatives(model, 3), strict=True
    ):
        np.testing.assert_allclose(mine, reference, atol=1e-14)
    # p = 2: the complex step gives dG exactly, central differences of dG give ddG
    A, B = 0.3 * rng.normal(size=(1, 2)), rng.normal(size=(1, 1))
    G, dG, ddG = companion_rollout_derivatives(A, B, 4)
    theta = np.hstack([A, B]).ravel()
    for i in range(theta.size):
        step = np.zeros(theta.size)
        step[i] = 1.0
        shifted = (theta + 1e-30j * step).reshape(1, 3)
        complex_step = companion_rollout(shifted[:, :2], shifted[:, 2:], 4).imag / 1e-30
        np.testing.assert_allclose(dG[i], complex_step, atol=1e-14)
        up, down = ((theta + h * step).reshape(1, 3) for h in (1e-6, -1e-6))
        difference = (
            companion_rollout_derivatives(up[:, :2], up[:, 2:], 4)[1]
            - companion_rollout_derivatives(down[:, :2], down[:, 2:], 4)[1]
        ) / 2e-6
        np.testing.assert_allclose(ddG[i], difference, atol=1e-8)


def test_regression_vectors_layout():
    outputs = np.arange(10.0, 17.0)[:, None]  # y_t = 10 + t
    inputs = np.arange(0.0, 7.0)[:, None] / 10  # u_t = t / 10
    w = lagged_regression_vectors(outputs, inputs, 2, 3)  # t = 2 .. 4
    assert w.shape == (3, 3 + 2 + 2)
    np.testing.assert_allclose(w[0], [12, 11, 10, 0.2, 0.3, 13, 14])
    np.testing.assert_allclose(w[-1], [14, 13, 12, 0.4, 0.5, 15, 16])
    batched = lagged_regression_vectors(np.stack([outputs, -outputs]), np.stack([inputs] * 2), 2, 3)
    np.testing.assert_allclose(batched[1, :, :3], -w[:, :3])
    traced = lagged_regression_vectors(jnp.asarray(outputs), jnp.asarray(inputs), 2, 3)
    np.testing.assert_allclose(np.asarray(traced), w)
    with pytest.raises(ValueError, match="T >= H \\+ p"):
        lagged_regression_vectors(outputs[:4], inputs[:4], 2, 3)


def test_least_squares_predictors_are_the_regressions_of_the_data():
    y, u = _arx_series(300, seed=2)
    horizon, lags = 4, 3
    fit = lagged_predictors(_sample_moment(y, u, horizon, lags), 1, 1, horizon, lags)
    w = lagged_regression_vectors(y, u, horizon, lags)
    d_z = lags + horizon
    single = np.linalg.lstsq(w[:, : lags + 1], w[:, d_z], rcond=None)[0]
    np.testing.assert_allclose(fit.A[0], single[:lags], rtol=1e-10)
    np.testing.assert_allclose(fit.B[0], single[lags:], rtol=1e-10)
    np.testing.assert_allclose(fit.predictors["SS"], companion_rollout(fit.A, fit.B, horizon))
    direct = np.linalg.lstsq(w[:, :d_z], w[:, d_z:], rcond=None)[0].T
    np.testing.assert_allclose(fit.predictors["MS"], direct, rtol=1e-9, atol=1e-12)


def test_the_fit_of_I_is_a_minimum_between_SS_and_MS_and_free_of_units():
    y, u = _arx_series(200, seed=3)
    horizon, lags = 4, 2
    sigma = _sample_moment(np.stack([y, y[::-1]]), np.stack([u, u[::-1]]), horizon, lags)
    fit = intermediate_lagged_fit(sigma, 1, 1, horizon, lags)
    assert fit.converged.all() and fit.A.shape == (2, 1, 2) and fit.G.shape == (2, 4, 6)
    # the gradient of L(G(θ); Σ) per sample vanishes
    _, dG, _ = companion_rollout_derivatives(fit.A, fit.B, horizon)
    per_sample = sigma / sigma[:, :1, :1]
    d_z = lags + horizon
    residual = fit.G @ per_sample[:, :d_z, :d_z] - per_sample[:, d_z:, :d_z]
    gradient = 2 * np.einsum("sab,siab->si", residual, dG)
    assert np.abs(gradient).max() < 1e-8
    least_squares = lagged_predictors(sigma, 1, 1, horizon, lags).predictors
    loss = {name: multistep_loss(G, sigma) for name, G in least_squares.items()}
    loss["I"] = multistep_loss(fit.G, sigma)
    slack = 1e-12 * loss["MS"]
    assert np.all(loss["MS"] - slack <= loss["I"]) and np.all(loss["I"] <= loss["SS"] + slack)
    assert np.all(loss["I"] < loss["SS"] - 1e-6 * loss["MS"])  # I moved from its start
    # y -> 1000 y, u -> u / 100: the same A, B scaled by 1e5, the same steps
    scaled = _sample_moment(
        1000 * np.stack([y, y[::-1]]), np.stack([u, u[::-1]]) / 100, horizon, lags
    )
    rescaled = intermediate_lagged_fit(scaled, 1, 1, horizon, lags)
    np.testing.assert_allclose(rescaled.A, fit.A, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rescaled.B, 1e5 * fit.B, rtol=1e-9)
    np.testing.assert_array_equal(rescaled.steps, fit.steps)
    # the exact NumPy derivatives take the same steps
    exact = intermediate_lagged_fit(sigma, 1, 1, horizon, lags, derivatives="exact")
    np.testing.assert_allclose(exact.A, fit.A, rtol=1e-10, atol=1e-13)
    np.testing.assert_array_equal(exact.steps, fit.steps)


def test_at_the_true_order_the_three_predictors_agree():
    # the AR(2) y_{t+1} = 0.6 y_t + 0.3 y_{t-1} + e_{t+1} in companion form, observed exactly
    system = LinearSystem(
        A=[[0.6, 0.3], [1.0, 0.0]], B=[], Bw=[[1.0], [0.0]], C=[[1.0, 0.0]], Dv=[[0.0]]
    )
    horizon, lags = 4, 2
    sigma = lagged_second_moment(system, horizon, lags)
    least_squares = lagged_predictors(sigma, 1, 0, horizon, lags)
    fit = intermediate_lagged_fit(sigma, 1, 0, horizon, lags, derivatives="exact")
    np.testing.assert_allclose(least_squares.A, [[0.6, 0.3]], atol=1e-12)
    np.testing.assert_allclose(fit.A, [[0.6, 0.3]], atol=1e-9)
    truth = companion_rollout(np.array([[0.6, 0.3]]), np.zeros((1, 0)), horizon)
    for G in (least_squares.predictors["SS"], least_squares.predictors["MS"], fit.G):
        np.testing.assert_allclose(G, truth, atol=1e-9)


def test_bic_picks_the_true_order_of_a_clear_autoregression_and_refuses_bad_orders():
    """On AR(3) series of 3,000 rows whose third coefficient is large (-0.5), BIC's order is 3
    on each of three seeds (the penalty log n per coefficient against a likelihood gain of
    n log(1 + 0.5^2 ...) in the thousands); an order outside 1..10 is one line."""
    from msbook.models.lags import bic_lag_order, check_lags
    from msbook.models.seeds import random_generator

    for seed in (0, 1, 2):
        noise = random_generator(seed).standard_normal(3000)
        y = np.zeros(3000)
        for t in range(3, 3000):
            y[t] = 0.5 * y[t - 1] + 0.3 * y[t - 2] - 0.5 * y[t - 3] + noise[t]
        order, bic = bic_lag_order(y[:, None])
        assert order == 3 and set(bic) == set(range(1, 11))
        assert bic[2] - bic[3] > 100  # far from a close call
    for bad in (0, 11, 2.5, "3", True):
        with pytest.raises(ValueError, match="lag order p must be an integer from 1 to 10"):
            check_lags(bad)
