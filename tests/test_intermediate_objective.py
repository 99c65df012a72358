"""msbook.fit.intermediate_objective: the I objective, explicitly and by compressed blocks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from msbook.fit.intermediate_objective import (
    FEW_FITS,
    SCAN_FOR_FEW_FITS_FROM,
    SCAN_FROM_HORIZON,
    autodiff_derivatives,
    compress,
    structured_derivatives,
    structured_gradient,
    uses_scan,
    weighted_rollout_distance,
)
from msbook.models.rollout import rollout_predictor
from msbook.models.seeds import random_generator


@pytest.mark.parametrize(("horizon", "d_u"), [(21, 2), (25, 0)])
def test_scanned_rollout_distance_matches_explicit_rollout(horizon, d_u):
    """The scan branch (H >= SCAN_FROM_HORIZON) equals tr((G - T) S (G - T)^T) with G built
    explicitly, and so do its gradient and Hessian (what Levenberg-Marquardt uses)."""
    assert horizon >= SCAN_FROM_HORIZON
    rng = random_generator(4)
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
def test_row_weights_drop_the_weighted_rows(rollout_problem, scan):
    """Zero weights on the last rows give the objective of the shorter horizon."""
    horizon, short, d_y, d_u = 6, 4, 2, 1
    target, second_moment, G_y, G_u = rollout_problem(1, horizon, d_y, d_u)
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


def test_few_fits_use_the_row_scan_and_many_the_explicit_rollout():
    """The choice only moves compile time against run time; both routes are checked against
    independent minimisers in the tests above (short H explicit, long H scanned)."""
    assert not uses_scan(SCAN_FOR_FEW_FITS_FROM - 1, 1)
    assert uses_scan(SCAN_FOR_FEW_FITS_FROM, FEW_FITS)
    assert not uses_scan(20, FEW_FITS + 1)
    assert uses_scan(SCAN_FROM_HORIZON, 10**7)


@pytest.mark.parametrize(
    "horizon, d_y, d_u", [(1, 2, 1), (3, 1, 0), (5, 2, 1), (8, 3, 2), (20, 2, 1)]
)
def test_structured_derivatives_equal_autodiff_of_the_explicit_objective(
    rollout_problem, horizon, d_y, d_u
):
    """The closed-form gradient (adjoint sweep on compressed blocks) and the Hessian (its
    forward derivative) equal forward-over-reverse autodiff of the explicit f, with row
    weights (zeros included, as in padded fits), inputs or none, one to three outputs."""
    target, second_moment, G_y, G_u = rollout_problem(3, horizon, d_y, d_u)
    target, second_moment = target[0], second_moment[0]
    weights = jnp.asarray(random_generator(0).uniform(0.5, 1.5, horizon))
    weights = weights.at[horizon // 2 :].set(0.0) if horizon > 2 else weights
    theta = jnp.concatenate([jnp.asarray(G_y[0]).ravel(), jnp.asarray(G_u[0]).ravel()])

    def explicit(t):
        gy, gu = t[: d_y * d_y].reshape(d_y, d_y), t[d_y * d_y :].reshape(d_y, d_u)
        return weighted_rollout_distance(gy, gu, target, second_moment, horizon, weights, False)

    blocks = jax.jit(compress, static_argnums=2)(target, second_moment, d_u, weights)
    gradient, hessian = jax.jit(structured_derivatives, static_argnums=2)(theta, blocks, d_y)
    reference_gradient, reference_hessian = jax.jit(lambda t: autodiff_derivatives(explicit, t))(
        theta
    )
    scale = float(jnp.max(jnp.abs(reference_hessian)))
    np.testing.assert_allclose(gradient, reference_gradient, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(hessian, reference_hessian, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(hessian, hessian.T, rtol=0, atol=1e-12 * scale)


def test_structured_gradient_vanishes_at_an_exact_fit():
    """With T = G(G_y, G_u) itself the residual is zero, and so is the closed-form gradient."""
    rng = random_generator(5)
    horizon, d_y, d_u = 6, 2, 2
    G_y, G_u = 0.4 * rng.standard_normal((d_y, d_y)), rng.standard_normal((d_y, d_u))
    root = rng.standard_normal((d_y + horizon * d_u,) * 2)
    target = rollout_predictor(jnp.asarray(G_y), jnp.asarray(G_u), horizon)
    blocks = jax.jit(compress, static_argnums=2)(
        target, jnp.asarray(root @ root.T), d_u, jnp.ones(horizon)
    )
    gradient = jax.jit(structured_gradient)(jnp.asarray(G_y), jnp.asarray(G_u), blocks)
    assert float(jnp.max(jnp.abs(gradient))) < 1e-11


def test_compressed_blocks_are_the_sums_of_the_module_docstring(rollout_problem):
    """X, D and E against their definitions, summed entry by entry over the block rows k
    (1-based): X_km = w_k S_{y, u_(k-m)} (m < k), D_mp = sum_k w_k S_{u_(k-m), u_(k-p)}
    (m, p < k), E_m = sum_k w_k C_{k, u_(k-m)} with C = T S, input blocks u_1..u_H."""
    horizon, d_y, d_u = 4, 2, 2
    target, second_moment, _, _ = rollout_problem(7, horizon, d_y, d_u)
    T, S = np.asarray(target[0]), np.asarray(second_moment[0])
    w = random_generator(1).uniform(0.5, 1.5, horizon)
    blocks = jax.jit(compress, static_argnums=2)(T, S, d_u, jnp.asarray(w))
    C = T @ S
    u = lambda j: slice(d_y + (j - 1) * d_u, d_y + j * d_u)  # noqa: E731  (input block j)
    X = np.zeros((horizon * d_y, horizon * d_u))
    D = np.zeros((horizon * d_u, horizon * d_u))
    E = np.zeros((d_y, horizon * d_u))
    for k in range(1, horizon + 1):
        rows = slice((k - 1) * d_y, k * d_y)
        for m in range(k):
            X[rows, m * d_u : (m + 1) * d_u] = w[k - 1] * S[:d_y, u(k - m)]
            E[:, m * d_u : (m + 1) * d_u] += w[k - 1] * C[rows, u(k - m)]
            for p in range(k):
                D[m * d_u : (m + 1) * d_u, p * d_u : (p + 1) * d_u] += (
                    w[k - 1] * S[u(k - m), u(k - p)]
                )
    np.testing.assert_allclose(blocks.X, X, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(blocks.D, D, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(blocks.E, E, rtol=1e-13, atol=1e-13)
