"""msbook.levenberg_marquardt: the batched damped-Newton solver behind the I fit."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

from msbook.levenberg_marquardt import (
    FEW_FITS,
    SCAN_FOR_FEW_FITS_FROM,
    SCAN_FROM_HORIZON,
    minimise_rollout_distance,
    uses_scan,
    weighted_rollout_distance,
)
from msbook.rollout import rollout_predictor, rollout_predictor_numpy


def _problem(seed, horizon, d_y, d_u, n=1):
    """Random targets T near a rolled-out model and positive definite weights S."""
    rng = np.random.default_rng(seed)
    G_y = 0.5 * rng.standard_normal((n, d_y, d_y)) / np.sqrt(d_y)
    G_u = rng.standard_normal((n, d_y, d_u))
    target = np.stack(
        [rollout_predictor_numpy(G_y[i], G_u[i], horizon) for i in range(n)]
    ) + 0.05 * rng.standard_normal((n, horizon * d_y, d_y + horizon * d_u))
    root = rng.standard_normal((n, d_y + horizon * d_u, d_y + horizon * d_u))
    second_moment = root @ np.swapaxes(root, -1, -2) / (d_y + horizon * d_u)
    return jnp.asarray(target), jnp.asarray(second_moment), G_y, G_u


@pytest.mark.parametrize("horizon", [21, 25])
@pytest.mark.parametrize("d_u", [0, 2])
def test_scanned_rollout_distance_matches_explicit_rollout(horizon, d_u):
    """The scan branch (H >= SCAN_FROM_HORIZON) equals tr((G - T) S (G - T)^T) with G built
    explicitly, and so do its gradient and Hessian (what Levenberg-Marquardt uses)."""
    assert horizon >= SCAN_FROM_HORIZON
    rng = np.random.default_rng(4)
    d_y = 3
    G_y, G_u = 0.3 * rng.standard_normal((d_y, d_y)), rng.standard_normal((d_y, d_u))
    target = rng.standard_normal((horizon * d_y, d_y + horizon * d_u))
    root = rng.standard_normal((d_y + horizon * d_u,) * 2)
    second_moment = root @ root.T

    def explicit(theta):
        gy, gu = theta[: d_y * d_y].reshape(d_y, d_y), theta[d_y * d_y :].reshape(d_y, d_u)
        difference = rollout_predictor(gy, gu, horizon) - target
        return jnp.sum((difference @ second_moment) * difference)

    def scanned(theta):
        gy, gu = theta[: d_y * d_y].reshape(d_y, d_y), theta[d_y * d_y :].reshape(d_y, d_u)
        return weighted_rollout_distance(gy, gu, target, second_moment, horizon)

    theta = jnp.concatenate([G_y.ravel(), G_u.ravel()])
    value = float(jax.jit(scanned)(theta))
    assert value == pytest.approx(float(jax.jit(explicit)(theta)), rel=1e-12)
    for derivative in (jax.grad, jax.hessian):
        ours = jax.jit(derivative(scanned))(theta)
        reference = jax.jit(derivative(explicit))(theta)
        scale = float(jnp.max(jnp.abs(reference)))
        assert np.allclose(ours, reference, rtol=0, atol=1e-11 * scale)


@pytest.mark.parametrize("scan", [False, True])
def test_row_weights_drop_the_weighted_rows(scan):
    """Zero weights on the last rows give the objective of the shorter horizon."""
    horizon, short, d_y, d_u = 6, 4, 2, 1
    target, second_moment, G_y, G_u = _problem(1, horizon, d_y, d_u)
    weights = jnp.asarray(np.arange(horizon) < short, dtype=float)
    rows, cols = short * d_y, d_y + short * d_u
    target = target.at[:, :rows, cols:].set(0.0)  # as in padded Grams: no target there
    masked = weighted_rollout_distance(
        G_y[0], G_u[0], target[0], second_moment[0], horizon, weights, scan
    )
    difference = rollout_predictor(G_y[0], G_u[0], short) - target[0][:rows, :cols]
    # the short rows never reach the input columns beyond ``short``: only S's leading block
    reference = jnp.sum((difference @ second_moment[0][:cols, :cols]) * difference)
    assert float(masked) == pytest.approx(float(reference), rel=1e-12)


@pytest.mark.parametrize("horizon, d_u", [(3, 0), (5, 2), (22, 1)])
def test_minimiser_is_stationary_and_matches_scipy(horizon, d_u):
    """Every fit of a batch stops at ||grad f|| <= tolerance, at scipy's LM minimiser."""
    d_y, n = 2, 4
    target, second_moment, G_y, G_u = _problem(2, horizon, d_y, d_u, n)
    start_y, start_u = jnp.asarray(G_y * 0.9), jnp.asarray(G_u * 0.9)
    fit = jax.jit(minimise_rollout_distance, static_argnums=(4, 5))(
        target, second_moment, start_y, start_u, horizon, 60, 1e-10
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


def test_few_fits_use_the_row_scan_and_many_the_explicit_rollout():
    """The choice only moves compile time against run time; both routes are checked against
    independent minimisers in the tests above (short H explicit, long H scanned)."""
    assert not uses_scan(SCAN_FOR_FEW_FITS_FROM - 1, 1)
    assert uses_scan(SCAN_FOR_FEW_FITS_FROM, FEW_FITS)
    assert not uses_scan(20, FEW_FITS + 1)
    assert uses_scan(SCAN_FROM_HORIZON, 10**7)
