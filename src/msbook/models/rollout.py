"""Block matrices of rolled-out single-step models (Section III and its appendix).

An H-step predictor maps the regressor z_t = [y_t; u_t; ...; u_{t+H-1}] to the stacked
forecast [y_{t+1}; ...; y_{t+H}] through a matrix G of shape (H d_y, d_y + H d_u).
Rolling out a single-step model (G_y, G_u) gives the structured matrix

    G(G_y, G_u) = [[G_y,   G_u,          0,   ..., 0  ],
                   [G_y^2, G_y G_u,      G_u, ..., 0  ],
                   ...
                   [G_y^H, G_y^{H-1} G_u, ...,    G_u]],

and at the truth (G_y, G_u) = (A, B) this is G*. The remaining matrices (Gamma, Gamma_w, F)
describe the noise response and the first-order perturbation of G(G_y, G_u).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "noise_response",
    "noise_transfer",
    "predicted_state_map",
    "rollout_derivatives",
    "rollout_predictor",
    "rollout_predictor_numpy",
    "true_predictor",
]


@partial(jax.jit, static_argnames="horizon")
def rollout_predictor(G_y: jnp.ndarray, G_u: jnp.ndarray, horizon: int) -> jnp.ndarray:
    """The H-step matrix G(G_y, G_u) of a single-step model applied autoregressively.

    Parameters
    ----------
    G_y : array, shape (d_y, d_y)
        Single-step state (observation) coefficient.
    G_u : array, shape (d_y, d_u)
        Single-step input coefficient (d_u may be 0).
    horizon : int
        H, the number of predicted steps.

    Returns
    -------
    jax.Array, shape (H d_y, d_y + H d_u)
        Block row k (k = 1..H) is [G_y^k, G_y^{k-1} G_u, ..., G_u, 0, ..., 0].

    One jitted program per shape and H (called outside ``jax.jit``, its dozen array operations
    would each compile a program of their own).

    Examples
    --------
    The scalar model y_{t+1} = 0.5 y_t + u_t rolled out over H = 2 steps:

    >>> import msbook as ms
    >>> np.asarray(ms.rollout_predictor(np.array([[0.5]]), np.array([[1.0]]), 2)).tolist()
    [[0.5, 1.0, 0.0], [0.25, 0.5, 1.0]]
    """
    return _rollout(G_y, G_u, horizon, jnp)


def _rollout(G_y, G_u, horizon: int, xp):
    """G(G_y, G_u) with the array module ``xp`` (numpy for closed forms, jax.numpy in fits).

    Built from the H + 1 powers G_y^m and the H products G_y^m G_u, placed by one gather, so
    the traced graph grows like H, not H^2 (this keeps JAX compile times short at H = 20).
    """
    d_y, d_u = G_u.shape
    powers = [xp.eye(d_y, dtype=G_y.dtype)]
    for _ in range(horizon):
        powers.append(powers[-1] @ G_y)
    powers = xp.stack(powers)  # (H + 1, d_y, d_y): G_y^0 .. G_y^H
    state_part = powers[1:].reshape(horizon * d_y, d_y)
    if d_u == 0:
        return state_part
    responses = powers[:horizon] @ G_u  # (H, d_y, d_u): G_y^m G_u
    lag = np.arange(horizon)[:, None] - np.arange(horizon)[None, :]  # block (k, j): m = k - j
    blocks = xp.where((lag >= 0)[:, :, None, None], responses[np.clip(lag, 0, None)], 0.0)
    input_part = blocks.transpose(0, 2, 1, 3).reshape(horizon * d_y, horizon * d_u)
    return xp.concatenate([state_part, input_part], axis=1)


def rollout_predictor_numpy(G_y: np.ndarray, G_u: np.ndarray, horizon: int) -> np.ndarray:
    """NumPy twin of :func:`rollout_predictor`, for closed forms (no JAX compilation).

    Real inputs give a float array; complex ones stay complex (the complex step of the tests).

    Parameters
    ----------
    G_y : numpy.ndarray, shape (d_y, d_y)
        Single-step state (observation) coefficient.
    G_u : numpy.ndarray, shape (d_y, d_u)
        Single-step input coefficient (d_u may be 0).
    horizon : int
        H.

    Returns
    -------
    numpy.ndarray, shape (H d_y, d_y + H d_u)
        G(G_y, G_u), as :func:`rollout_predictor` returns it.
    """
    dtype = np.result_type(np.asarray(G_y), np.asarray(G_u), float)
    return _rollout(np.asarray(G_y, dtype=dtype), np.asarray(G_u, dtype=dtype), horizon, np)


def _assemble(powers: np.ndarray, responses: np.ndarray) -> np.ndarray:
    """G from G_y^1..G_y^H (shape (H, ..., d_y, d_y)) and G_y^m G_u, m < H (H, ..., d_y, d_u).

    The block layout of :func:`rollout_predictor`, for any batch axes: block (k, j) of the
    input part is G_y^{k-j} G_u for k >= j and zero above the diagonal, placed by one gather.
    """
    horizon, batch = powers.shape[0], powers.shape[1:-2]
    d_y, d_u = responses.shape[-2:]
    lag = np.arange(horizon)[:, None] - np.arange(horizon)[None, :]
    padded = np.concatenate([np.zeros_like(responses[:1]), responses])  # entry 0: the zero block
    blocks = np.moveaxis(padded[np.where(lag >= 0, lag + 1, 0)], (0, 1), (-4, -2))
    input_part = blocks.reshape(*batch, horizon * d_y, horizon * d_u)
    state_part = np.moveaxis(powers, 0, -3).reshape(*batch, horizon * d_y, d_y)
    return np.concatenate([state_part, input_part], axis=-1)


def rollout_derivatives(model: np.ndarray, horizon: int, order: int = 2) -> tuple[np.ndarray, ...]:
    """G(θ), ∂G/∂θ_i and ∂²G/∂θ_i∂θ_j, exact, for θ = row-major vec of [G_y, G_u].

    The closed forms' one route to derivatives of the rollout (the population limits'
    Levenberg-Marquardt and Newton steps, the Jacobian of Section III, the finite-N
    expansions); the fits differentiate their objective in JAX
    (:mod:`msbook.fit.intermediate_objective`). A hyper-dual recursion:
    P_{m+1} = P_m G_y gives
    ∂_i P_{m+1} = ∂_i P_m G_y + P_m ∂_i G_y and
    ∂_ij P_{m+1} = ∂_ij P_m G_y + ∂_i P_m ∂_j G_y + ∂_j P_m ∂_i G_y, and likewise for the
    input responses G_y^m G_u.

    Parameters
    ----------
    model : numpy.ndarray, shape (..., d_y, d_y + d_u)
        [G_y, G_u], with any leading batch axes (e.g. the starts of a multi-start fit).
    horizon : int
        H.
    order : {1, 2}
        Highest order returned: (G, dG) for 1, (G, dG, ddG) for 2.

    Returns
    -------
    (G, dG, ddG), shapes (..., H d_y, d_z), (..., p, H d_y, d_z), (..., p, p, H d_y, d_z),
    p = d_y (d_y + d_u); ddG only for ``order=2``.
    """
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got {order!r}")
    model = np.asarray(model, dtype=float)
    d_y, batch = model.shape[-2], model.shape[:-2]
    p = d_y * model.shape[-1]
    basis = np.eye(p).reshape(p, *model.shape[-2:])
    G_y, G_u = model[..., :d_y], model[..., d_y:]
    dG_y, dG_u = basis[..., :d_y], basis[..., d_y:]
    power = np.broadcast_to(np.eye(d_y), (*batch, d_y, d_y))
    d_power = np.zeros((*batch, p, d_y, d_y))
    dd_power = np.zeros((*batch, p, p, d_y, d_y)) if order == 2 else None
    powers: list[list[np.ndarray]] = []  # per step m: [P_m, dP_m(, ddP_m)], P_m = G_y^m
    responses: list[list[np.ndarray]] = []  # per step m: the same of G_y^{m-1} G_u
    for _ in range(horizon):
        response = [power @ G_u, d_power @ G_u[..., None, :, :] + power[..., None, :, :] @ dG_u]
        next_d_power = d_power @ G_y[..., None, :, :] + power[..., None, :, :] @ dG_y
        if dd_power is not None:
            cross_u = np.einsum("...iab,jbc->...ijac", d_power, dG_u)
            cross_y = np.einsum("...iab,jbc->...ijac", d_power, dG_y)
            response.append(
                dd_power @ G_u[..., None, None, :, :] + cross_u + np.swapaxes(cross_u, -4, -3)
            )
            dd_power = (
                dd_power @ G_y[..., None, None, :, :] + cross_y + np.swapaxes(cross_y, -4, -3)
            )
        d_power = next_d_power
        power = power @ G_y
        responses.append(response)
        powers.append([power, d_power] if dd_power is None else [power, d_power, dd_power])
    return tuple(
        _assemble(np.stack([p_[k] for p_ in powers]), np.stack([r[k] for r in responses]))
        for k in range(order + 1)
    )


def true_predictor(A: np.ndarray, B: np.ndarray, horizon: int) -> np.ndarray:
    """G* = G(A, B), the Bayes-optimal H-step predictor of a fully observed system.

    Parameters
    ----------
    A : numpy.ndarray, shape (d_x, d_x)
        State transition matrix.
    B : numpy.ndarray, shape (d_x, d_u)
        Input matrix (d_u may be 0).
    horizon : int
        H.

    Returns
    -------
    numpy.ndarray, shape (H d_x, d_x + H d_u)
        G*.

    Examples
    --------
    >>> import msbook as ms
    >>> ms.true_predictor(np.array([[0.5]]), np.zeros((1, 0)), 3).tolist()
    [[0.5], [0.25], [0.125]]
    >>> system = ms.well_specified_system(0.5)
    >>> ms.true_predictor(system.A, system.B, 3).shape
    (6, 5)
    """
    return rollout_predictor_numpy(A, B, horizon)


def noise_transfer(A: np.ndarray, horizon: int) -> np.ndarray:
    """Gamma, the block lower-triangular matrix with block (i, j) = A^{i-j} for i >= j.

    Parameters
    ----------
    A : numpy.ndarray, shape (d_x, d_x)
        State transition matrix.
    horizon : int
        H.

    Returns
    -------
    numpy.ndarray, shape (H d_x, H d_x)
        Gamma.
    """
    d_x = A.shape[0]
    powers = [np.linalg.matrix_power(A, k) for k in range(horizon)]
    gamma = np.zeros((horizon * d_x, horizon * d_x))
    for i in range(horizon):
        for j in range(i + 1):
            gamma[i * d_x : (i + 1) * d_x, j * d_x : (j + 1) * d_x] = powers[i - j]
    return gamma


def noise_response(A: np.ndarray, Bw: np.ndarray, horizon: int) -> np.ndarray:
    """Gamma_w = Gamma (I_H kron B_w): x_{t+1:t+H} = G* z_t + Gamma_w w_{t:t+H-1}.

    Parameters
    ----------
    A : numpy.ndarray, shape (d_x, d_x)
        State transition matrix.
    Bw : numpy.ndarray, shape (d_x, d_w)
        Process-noise matrix B_w.
    horizon : int
        H.

    Returns
    -------
    numpy.ndarray, shape (H d_x, H d_w)
        Gamma_w.

    Examples
    --------
    >>> import msbook as ms
    >>> ms.noise_response(np.array([[0.5]]), np.array([[1.0]]), 3).tolist()
    [[1.0, 0.0, 0.0], [0.5, 1.0, 0.0], [0.25, 0.5, 1.0]]
    """
    return noise_transfer(A, horizon) @ np.kron(np.eye(horizon), Bw)


def predicted_state_map(A: np.ndarray, B: np.ndarray, horizon: int) -> np.ndarray:
    """F: maps z_t to the stacked noise-free single-step regressors.

    Block row j (j = 1..H) of ``F @ z_t`` is [x̄_{t+j-1}; u_{t+j-1}], where
    x̄_{t+j-1} = A^{j-1} x_t + sum_i A^{j-2-i} B u_{t+i} is the noise-free forecast. Then
    G(A + Δ_y, B + Δ_u) - G* = Gamma (I_H kron [Δ_y, Δ_u]) F + O(norm(Δ)^2).

    Parameters
    ----------
    A : numpy.ndarray, shape (d_x, d_x)
        State transition matrix.
    B : numpy.ndarray, shape (d_x, d_u)
        Input matrix (d_u may be 0).
    horizon : int
        H.

    Returns
    -------
    numpy.ndarray, shape (H (d_x + d_u), d_x + H d_u)
        F.
    """
    d_x, d_u = B.shape
    g_star = true_predictor(A, B, horizon)
    rows = []
    for j in range(horizon):
        if j == 0:
            state_row = np.hstack([np.eye(d_x), np.zeros((d_x, horizon * d_u))])
        else:
            state_row = g_star[(j - 1) * d_x : j * d_x]
        input_row = np.zeros((d_u, d_x + horizon * d_u))
        input_row[:, d_x + j * d_u : d_x + (j + 1) * d_u] = np.eye(d_u)
        rows.extend([state_row, input_row])
    return np.vstack(rows)
