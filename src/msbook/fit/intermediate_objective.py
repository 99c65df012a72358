"""The intermediate predictor's objective and its derivatives, explicit and in closed form.

Fitting I minimises, over single-step models theta = (G_y, G_u),

    f(theta) = sum_k w_k tr((G_k(theta) - T_k) S (G_k(theta) - T_k)^T),

with G_k the k-th block row of the rolled-out predictor G(G_y, G_u) (see
:mod:`msbook.models.rollout`), T = Ĝ^MS, S = S_zz / n and row weights w_k (1, or 0 on the padded
rows of a padded fit). This module evaluates f two ways:

* **explicitly** (:func:`weighted_rollout_distance`): G(theta) - T is formed, so f has no
  cancellation; differentiated by automatic differentiation this is the *autodiff* fit;
* **by structure** (:func:`compress`, :func:`structured_gradient`,
  :func:`structured_derivatives`): block row k of G is [P_k, W_{k-1}, ..., W_0, 0, ...] with
  P_k = G_y^k and W_m = G_y^m G_u, so the quadratic part of f depends on the data only through
  a few compressed blocks of S and C = T S, computed once per fit:

      S_00 = S_yy,                              (d_y, d_y)
      X[(k, a), (m, b)] = w_k S_{y, u_{k-m}}     (H d_y, H d_u), zero for m >= k (Toeplitz),
      D[(m, b), (p, c)] = sum_k w_k S_{u_{k-m}, u_{k-p}}   (H d_u, H d_u), diagonal sums,
      E[a, (m, b)] = sum_k w_k C_{k, u_{k-m}},   C0_k = w_k C_{k, y}.

  In terms of u = (P_1..P_H, W_0..W_{H-1}), f is a quadratic form; its u-gradient (the
  adjoints)

      Pbar_k = 2 w_k P_k S_00 - 2 C0_k + 2 R_k^T,   R_k = sum_m X_km W_m^T,
      Wbar_m = 2 sum_p W_p D_pm + 2 sum_k P_k X_km - 2 E_m

  is pulled back through the power recursion P_k = P_{k-1} G_y in one reverse sweep, which
  gives grad f in O(H^2 d_y^2 d_u + H d_y^3) flops instead of the O(H^2 d_y (d_y + H d_u)^2)
  of the explicit form. The Hessian is the forward derivative of that gradient along each
  coordinate: its Gauss-Newton part J^T Q J plus the adjoint second-order term
  sum_i (Qu - b)_i nabla^2 u_i, exactly, with no reverse-mode tape.

The acceptance test of Levenberg-Marquardt needs f itself to rounding level near the optimum,
where the compressed quadratic form would lose digits to cancellation against the constant
tr(T S T^T); so f is always evaluated explicitly, and only its derivatives by structure.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from msbook.models.rollout import rollout_predictor

__all__ = [
    "Derivatives",
    "FEW_FITS",
    "RolloutBlocks",
    "SCAN_FOR_FEW_FITS_FROM",
    "SCAN_FROM_HORIZON",
    "UNROLL_UP_TO",
    "autodiff_derivatives",
    "compress",
    "structured_derivatives",
    "structured_gradient",
    "uses_scan",
    "weighted_rollout_distance",
]

Derivatives = Literal["structured", "autodiff"]
"""How the I fit differentiates f: closed form on compressed blocks, or autodiff of explicit f."""

SCAN_FROM_HORIZON = 21
"""Autodiff route: from this H on, f is evaluated by a scan over block rows (compile time
independent of H); below it, G(G_y, G_u) is built explicitly, which runs faster at H = 20
(Fig. 4's and Fig. 5's problems) and compiles longer."""

FEW_FITS = 5000
"""Autodiff route: a batch of at most this many fits uses the scan from
``SCAN_FOR_FEW_FITS_FROM`` on, where compilation, not running, dominates (as for Fig. 4's 900
fits at H = 20, which compile faster by the scan)."""
SCAN_FOR_FEW_FITS_FROM = 10


UNROLL_UP_TO = 8
"""Structured route: up to this H the power recursion and the reverse sweep are unrolled
(XLA's CPU loops cost more than their few small steps), beyond it they stay loops (compile
time independent of H)."""


def uses_scan(horizon: int, n_fits: int) -> bool:
    """Whether the autodiff route evaluates f for ``n_fits`` fits at horizon H by the row scan.

    Parameters
    ----------
    horizon : int
        H.
    n_fits : int
        Number of fits in the batch.

    Returns
    -------
    bool
        True from H = ``SCAN_FROM_HORIZON`` on, and from H = ``SCAN_FOR_FEW_FITS_FROM`` on
        for a batch of at most ``FEW_FITS`` fits.
    """
    return horizon >= SCAN_FROM_HORIZON or (
        horizon >= SCAN_FOR_FEW_FITS_FROM and n_fits <= FEW_FITS
    )


def weighted_rollout_distance(
    G_y: jax.Array,
    G_u: jax.Array,
    target: jax.Array,
    second_moment: jax.Array,
    horizon: int,
    row_weights: jax.Array | None = None,
    scan: bool | None = None,
) -> jax.Array:
    """The objective f = sum_k w_k tr((G_k - T_k) S (G_k - T_k)^T), G_k of G(G_y, G_u), explicitly.

    Without ``scan`` (default: H >= ``SCAN_FROM_HORIZON``) G(G_y, G_u) is built explicitly.
    With it, one block row at a time: row k + 1 is [G_y^{k+1}, G_y^k G_u, (input part of row
    k)] with the input part shifted right by one block, so a ``lax.scan`` over k carries G_y^k
    and the previous input row, and the traced graph (and the compile time of its Hessian)
    does not grow with H.

    Parameters
    ----------
    G_y : jax.Array, shape (d_y, d_y)
        The output block of the single-step model theta.
    G_u : jax.Array, shape (d_y, d_u)
        Its input block.
    target : jax.Array, shape (H d_y, d_y + H d_u)
        T (for I: Ĝ^MS).
    second_moment : jax.Array, shape (d_y + H d_u, d_y + H d_u)
        S (for I: S_zz / n).
    horizon : int
        H (static).
    row_weights : jax.Array, optional
        w_k, shape (H,) (default all ones): zero masks the padded rows of a padded fit.
    scan : bool, optional
        Whether to evaluate row by row with ``lax.scan`` (default: from H =
        ``SCAN_FROM_HORIZON`` on).

    Returns
    -------
    jax.Array, shape ()
        f(theta).
    """
    if not (horizon >= SCAN_FROM_HORIZON if scan is None else scan):
        difference = rollout_predictor(G_y, G_u, horizon) - target
        if row_weights is None:
            return jnp.sum((difference @ second_moment) * difference)
        row_losses = jnp.sum(
            ((difference @ second_moment) * difference).reshape(horizon, -1), axis=1
        )
        return jnp.sum(row_weights * row_losses)
    d_y, d_u = G_u.shape
    target_rows = target.reshape(horizon, d_y, target.shape[-1])

    def row_step(carry, target_row):
        power, input_row = carry
        next_input_row = jnp.concatenate([power @ G_u, input_row[:, : input_row.shape[1] - d_u]], 1)
        next_power = power @ G_y
        difference = jnp.concatenate([next_power, next_input_row], axis=1) - target_row
        return (next_power, next_input_row), jnp.sum((difference @ second_moment) * difference)

    initial = (jnp.eye(d_y, dtype=G_y.dtype), jnp.zeros((d_y, horizon * d_u), G_y.dtype))
    _, row_losses = jax.lax.scan(row_step, initial, target_rows)
    return jnp.sum(row_losses if row_weights is None else row_weights * row_losses)


class RolloutBlocks(NamedTuple):
    """The compressed data of one fit (see the module docstring for the formulas).

    Each parameter is a field of the same name; C = T S.

    Parameters
    ----------
    S_00 : jax.Array, shape (d_y, d_y)
        S_yy, the output block of S.
    C_0 : jax.Array, shape (H, d_y, d_y)
        w_k C_{k, y}.
    X : jax.Array, shape (H d_y, H d_u)
        X[(k, a), (m, b)] = w_k S_{y, u_{k-m}}, zero for m > k (k, m from 0).
    D : jax.Array, shape (H d_u, H d_u)
        D[(m, b), (p, c)] = sum_k w_k S_{u_{k-m}, u_{k-p}}.
    E : jax.Array, shape (d_y, H d_u)
        E[a, (m, b)] = sum_k w_k C_{k, u_{k-m}}.
    row_weights : jax.Array, shape (H,)
        w_k.
    """

    S_00: jax.Array
    C_0: jax.Array
    X: jax.Array
    D: jax.Array
    E: jax.Array
    row_weights: jax.Array


def compress(
    target: jax.Array, second_moment: jax.Array, d_u: int, row_weights: jax.Array
) -> RolloutBlocks:
    """The blocks f's derivatives need, from T (H d_y, d_y + H d_u) and S of one fit.

    Row k of G (0-based) places W_{k-m} on input block m <= k, so with lag(k, m) = k - m:
    X[k, m] = w_k S_{y, u_lag} and E[m] = sum_k w_k C_{k, u_lag} (one gather each, over the
    (k, m) pairs), and D[m, p] = sum_{k >= m, p} w_k S_{u_(k-m), u_(k-p)}: the block-reversed
    S_uu, zero-padded, read at the offset H - 1 - k and weighted, summed over k by a loop whose
    compiled size does not grow with H.

    Parameters
    ----------
    target : jax.Array, shape (H d_y, d_y + H d_u)
        T.
    second_moment : jax.Array, shape (d_y + H d_u, d_y + H d_u)
        S.
    d_u : int
        The input dimension (static).
    row_weights : jax.Array, shape (H,)
        w_k; its length is H.

    Returns
    -------
    RolloutBlocks
        S_00, C_0, X, D, E and the row weights of the fit.
    """
    horizon = row_weights.shape[0]
    d_y = target.shape[0] // horizon
    w = row_weights
    C = target @ second_moment
    S_yu = second_moment[:d_y, d_y:].reshape(d_y, horizon, d_u).transpose(1, 0, 2)
    C_u = C[:, d_y:].reshape(horizon, d_y, horizon, d_u).transpose(0, 2, 1, 3)
    row, block = np.arange(horizon)[:, None], np.arange(horizon)[None, :]
    lag = np.clip(row - block, 0, None)
    weight = w[:, None] * (block <= row)  # (k, m): w_k where block m is filled
    X = weight[:, :, None, None] * S_yu[lag]  # (k, m, d_y, d_u)
    E = jnp.einsum("km,kmab->mab", weight, C_u[row, lag])
    n_u = horizon * d_u
    S_uu = second_moment[d_y:, d_y:].reshape(horizon, d_u, horizon, d_u)
    reversed_uu = S_uu[::-1, :, ::-1].reshape(n_u, n_u)  # block order reversed
    padded = jnp.zeros((2 * n_u, 2 * n_u), target.dtype).at[:n_u, :n_u].set(reversed_uu)

    def add_row(k, D):
        start = (horizon - 1 - k) * d_u
        return D + w[k] * jax.lax.dynamic_slice(padded, (start, start), (n_u, n_u))

    D = jax.lax.fori_loop(0, horizon, add_row, jnp.zeros((n_u, n_u), target.dtype))
    return RolloutBlocks(
        S_00=second_moment[:d_y, :d_y],
        C_0=C[:, :d_y].reshape(horizon, d_y, d_y) * w[:, None, None],
        X=X.transpose(0, 2, 1, 3).reshape(horizon * d_y, n_u),
        D=D,
        E=E.transpose(1, 0, 2).reshape(d_y, n_u),
        row_weights=w,
    )


def _powers(G_y: jax.Array, horizon: int) -> jax.Array:
    """G_y^0 .. G_y^H, shape (H + 1, d_y, d_y), by a scan (compile time independent of H)."""

    def multiply(power, _):
        return power @ G_y, power

    last, powers = jax.lax.scan(
        multiply,
        jnp.eye(G_y.shape[0], dtype=G_y.dtype),
        None,
        length=horizon,
        unroll=horizon <= UNROLL_UP_TO,
    )
    return jnp.concatenate([powers, last[None]])


def structured_gradient(G_y: jax.Array, G_u: jax.Array, blocks: RolloutBlocks) -> jax.Array:
    """The gradient of f at (G_y, G_u) in closed form: [vec_row(df/dG_y); vec_row(df/dG_u)].

    The adjoints Pbar_k and Wbar_m of the module docstring, pulled back through the power
    recursion P_k = P_{k-1} G_y in one reverse sweep.

    Parameters
    ----------
    G_y : jax.Array, shape (d_y, d_y)
        The output block of theta.
    G_u : jax.Array, shape (d_y, d_u)
        Its input block.
    blocks : RolloutBlocks
        The compressed data of the fit (:func:`compress`).

    Returns
    -------
    jax.Array, shape (d_y^2 + d_y d_u,)
        nabla f, in the order of theta = [vec_row G_y; vec_row G_u].
    """
    horizon = blocks.row_weights.shape[0]
    d_y, d_u = G_u.shape
    powers = _powers(G_y, horizon)
    P = powers[1:]
    P_bar = 2 * blocks.row_weights[:, None, None] * (P @ blocks.S_00) - 2 * blocks.C_0
    if d_u:
        W = powers[:horizon] @ G_u  # (H, d_y, d_u): W_m = G_y^m G_u
        W_rows = W.transpose(1, 0, 2).reshape(d_y, horizon * d_u)  # [W_0 ... W_{H-1}]
        W_columns = W.transpose(0, 2, 1).reshape(horizon * d_u, d_y)  # stacked W_m^T
        R = (blocks.X @ W_columns).reshape(horizon, d_y, d_y)
        P_bar = P_bar + 2 * jnp.swapaxes(R, 1, 2)
        P_X = P.transpose(1, 0, 2).reshape(d_y, horizon * d_y) @ blocks.X
        W_bar = 2 * (W_rows @ blocks.D + P_X - blocks.E)
        W_bar = W_bar.reshape(d_y, horizon, d_u).transpose(1, 0, 2)  # (H, d_y, d_u)
        gradient_u = jnp.sum(jnp.swapaxes(powers[:horizon], 1, 2) @ W_bar, axis=0)
        through_inputs = W_bar @ G_u.T  # W_m depends on P_m = G_y^m for m >= 1
    else:
        gradient_u = jnp.zeros((d_y, 0), G_y.dtype)
        through_inputs = jnp.zeros((horizon, d_y, d_y), G_y.dtype)
    # reverse sweep over P_k = P_{k-1} G_y: the total adjoint of P_k is
    # Pbar_k + Wbar_k G_u^T (k < H) + adj_{k+1} G_y^T, and dG_y = sum_k P_{k-1}^T adj_k
    later = jnp.concatenate([through_inputs[1:], jnp.zeros_like(through_inputs[:1])])

    def back(adjoint, own):
        adjoint = own + adjoint @ G_y.T
        return adjoint, adjoint

    _, adjoints = jax.lax.scan(
        back, jnp.zeros_like(G_y), P_bar + later, reverse=True, unroll=horizon <= UNROLL_UP_TO
    )
    gradient_y = jnp.sum(jnp.swapaxes(powers[:horizon], 1, 2) @ adjoints, 0)
    return jnp.concatenate([gradient_y.ravel(), gradient_u.ravel()])


def structured_derivatives(
    theta: jax.Array, blocks: RolloutBlocks, d_y: int
) -> tuple[jax.Array, jax.Array]:
    """(grad f, nabla^2 f) at theta = [vec_row G_y; vec_row G_u], by structure.

    The closed-form gradient and its forward derivative along each coordinate (the exact
    Hessian). The G_u columns are differentiated on their own, with G_y held fixed, so the
    power recursion and the reverse sweep carry no tangents there.

    Parameters
    ----------
    theta : jax.Array, shape (p,)
        [vec_row G_y; vec_row G_u], p = d_y^2 + d_y d_u.
    blocks : RolloutBlocks
        The compressed data of the fit (:func:`compress`).
    d_y : int
        The output dimension (static).

    Returns
    -------
    gradient : jax.Array, shape (p,)
        nabla f at theta.
    hessian : jax.Array, shape (p, p)
        nabla^2 f at theta.
    """
    n_y = d_y * d_y
    G_y, G_u = theta[:n_y].reshape(d_y, d_y), theta[n_y:].reshape(d_y, -1)

    def along(function, point, n_directions):
        directions = jnp.eye(n_directions, dtype=theta.dtype).reshape(-1, *point.shape)
        return jax.vmap(lambda v: jax.jvp(function, (point,), (v,)))(directions)

    gradients, hessian_y = along(lambda a: structured_gradient(a, G_u, blocks), G_y, n_y)
    if G_u.size == 0:
        return gradients[0], hessian_y
    _, hessian_u = along(lambda b: structured_gradient(G_y, b, blocks), G_u, G_u.size)
    return gradients[0], jnp.concatenate([hessian_y, hessian_u])


def autodiff_derivatives(
    objective: Callable[[jax.Array], jax.Array], theta: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """(grad f, nabla^2 f) of a scalar ``objective`` at theta: forward-over-reverse autodiff.

    Parameters
    ----------
    objective : callable
        theta -> f(theta), a scalar (for I: :func:`weighted_rollout_distance` of theta).
    theta : jax.Array, shape (p,)
        The point.

    Returns
    -------
    gradient : jax.Array, shape (p,)
        nabla f at theta.
    hessian : jax.Array, shape (p, p)
        nabla^2 f at theta, one forward derivative of the gradient per coordinate.
    """
    gradient_of = jax.grad(objective)
    gradients, hessian = jax.vmap(lambda v: jax.jvp(gradient_of, (theta,), (v,)))(
        jnp.eye(theta.size, dtype=theta.dtype)
    )
    return gradients[0], hessian
