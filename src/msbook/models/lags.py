"""Lag orders p: the three predictors regressing on y_t, ..., y_{t-p+1} and the inputs.

With p lags the regressor of the H-step predictors is

    z_t = [y_t; y_{t-1}; ...; y_{t-p+1}; u_t; ...; u_{t+H-1}]    (p d_y + H d_u entries)

and the target Y_t = [y_{t+1}; ...; y_{t+H}]; w_t = [z_t; Y_t] stacks both
(:func:`lagged_regression_vectors`) and Σ = E[w_t w_t^T] (or its sample version) holds all a
fit reads. A single-step model θ = (A, B), A = [A_1, ..., A_p] of shape (d_y, p d_y) and B of
shape (d_y, d_u), is the ARX(p) model y_{t+1} = sum_i A_i y_{t+1-i} + B u_t; its companion
form has the state s_t = [y_t; ...; y_{t-p+1}],

    F = [[A_1, A_2, ..., A_p], [I, 0, ..., 0], ..., [0, ..., I, 0]],    B_c = [B; 0; ...; 0],

and rolled out over H steps it predicts Y_t by G(θ) z_t, block row k (k = 1..H) being the
first d_y rows of [F^k, F^{k-1} B_c, ..., B_c, 0, ..., 0] (:func:`companion_rollout`; at
p = 1 it is :func:`msbook.models.rollout.rollout_predictor`). The three predictors of Σ
(:func:`lagged_predictors`, :func:`intermediate_lagged_fit`):

* SS: least squares of y_{t+1} on [y_t; ...; y_{t-p+1}; u_t] (the recursive AR(p) / ARX(p)),
  rolled out: G^SS = G(θ_SS);
* MS: G^MS = Σ_Yz Σ_zz^{-1} (the direct one);
* I: G^I = G(θ_I), θ_I the minimiser of the multi-step loss L(G(θ); Σ) over θ, started at
  θ_SS, L(G; Σ) = tr([-G, I] Σ [-G, I]^T) (:func:`multistep_loss`): the H future outputs
  weighted alike, as for p = 1.

Least squares is invariant to the scale of Σ, so Σ may be a sum or a mean over the samples.
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from msbook.models import damped_newton

__all__ = [
    "LAGGED_GRADIENT_TOLERANCE",
    "LAGGED_MAX_STEPS",
    "MAX_LAGS",
    "LaggedFit",
    "LaggedPredictors",
    "bic_lag_order",
    "check_lags",
    "companion_rollout",
    "companion_rollout_derivatives",
    "intermediate_lagged_fit",
    "lagged_predictors",
    "lagged_regression_vectors",
    "lagged_window_fits",
    "minimum_lagged_length",
    "multistep_loss",
    "window_second_moments",
]

MAX_LAGS = 10
"""The largest lag order p of ``--lags`` (advise, forecast) and of :func:`bic_lag_order`."""
LAGGED_GRADIENT_TOLERANCE = 1e-8
"""A fit of I counts as converged when ||∇f|| <= this on the data rescaled to unit mean second
moments of an output and an input (the scale-free norm of
:func:`msbook.fit.levenberg_marquardt.scaled_gradient_norm`, here for p lags)."""
LAGGED_MAX_STEPS = 60
"""Attempted damped Newton steps per fit of I, at most (a handful usually suffice from SS)."""
_CHUNK = 64
"""One evaluation of the I objective runs on this many problems: the running fits (a shrinking
set) are padded to a multiple of it and evaluated chunk by chunk, so a batch of any size
compiles one program per (H, p, d_y, d_u); per problem a chunk of 64 costs about what a batch
of thousands does."""


def _namespace(*arrays: Any):
    """jax.numpy if any of ``arrays`` is a JAX array, else numpy."""
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def lagged_regression_vectors(outputs, inputs, horizon: int, lags: int):
    """w_t = [y_t; ...; y_{t-p+1}; u_t; ...; u_{t+H-1}; y_{t+1}; ...; y_{t+H}] for every t.

    Every t whose entries lie inside the series: t = p - 1, ..., T - H - 1 (0-based).

    Parameters
    ----------
    outputs : array, shape (..., T, d_y)
        y_0, ..., y_{T-1}, with any leading batch axes (datasets).
    inputs : array, shape (..., T, d_u)
        u_0, ..., u_{T-1} (d_u may be 0).
    horizon : int
        H >= 1.
    lags : int
        p >= 1.

    Returns
    -------
    array, shape (..., T - H - p + 1, p d_y + H d_u + H d_y)
        The rows w_t (a JAX array if ``outputs`` or ``inputs`` is one, else NumPy).

    Raises
    ------
    ValueError
        If the series is shorter than H + p or H or p is below 1.

    Examples
    --------
    >>> from msbook.models.lags import lagged_regression_vectors
    >>> y = np.arange(6.0)[:, None]
    >>> lagged_regression_vectors(y, np.zeros((6, 0)), 2, 2).tolist()
    [[1.0, 0.0, 2.0, 3.0], [2.0, 1.0, 3.0, 4.0], [3.0, 2.0, 4.0, 5.0]]
    """
    xp = _namespace(outputs, inputs)
    outputs, inputs = xp.asarray(outputs), xp.asarray(inputs)
    if horizon < 1 or lags < 1:
        raise ValueError(f"H and p must be >= 1, got H = {horizon}, p = {lags}")
    length = outputs.shape[-2]
    rows = length - horizon - lags + 1
    if rows < 1:
        raise ValueError(f"need T >= H + p, got T = {length}, H = {horizon}, p = {lags}")

    def window(series, offset):  # the series at t + offset for every row t
        start = lags - 1 + offset
        return series[..., start : start + rows, :]

    pieces = [window(outputs, -j) for j in range(lags)]
    pieces += [window(inputs, i) for i in range(horizon)]
    pieces += [window(outputs, k) for k in range(1, horizon + 1)]
    return xp.concatenate(pieces, axis=-1)


def companion_rollout(A, B, horizon: int, xp=np):
    """G(θ), the H-step matrix of the ARX(p) model θ = (A, B) rolled out in companion form.

    Parameters
    ----------
    A : array, shape (..., d_y, p d_y)
        [A_1, ..., A_p], with any leading batch axes.
    B : array, shape (..., d_y, d_u)
        The input coefficient (d_u may be 0).
    horizon : int
        H >= 1.
    xp : module
        numpy or jax.numpy.

    Returns
    -------
    array, shape (..., H d_y, p d_y + H d_u)
        Block row k (k = 1..H) is the first d_y rows of [F^k, F^{k-1} B_c, ..., B_c, 0, ...,
        0]; at p = 1, [A^k, A^{k-1} B, ..., B, 0, ..., 0].

    Examples
    --------
    The AR(2) model y_{t+1} = 0.5 y_t + 0.25 y_{t-1} over H = 2 steps:

    >>> from msbook.models.lags import companion_rollout
    >>> companion_rollout(np.array([[0.5, 0.25]]), np.zeros((1, 0)), 2).tolist()
    [[0.5, 0.25], [0.5, 0.125]]
    """
    A, B = xp.asarray(A), xp.asarray(B)
    if xp is np:
        dtype = np.result_type(A, B, float)
        A, B = A.astype(dtype), B.astype(dtype)
    d_y, n_state = A.shape[-2], A.shape[-1]
    # R_m = the first d_y rows of F^m: R_{m+1} = R_m[:, :d_y] A + [R_m[:, d_y:], 0]
    first = xp.broadcast_to(xp.eye(d_y, n_state, dtype=A.dtype), (*A.shape[:-2], d_y, n_state))
    rows = [first]
    for _ in range(horizon):
        rows.append(rows[-1][..., :d_y] @ A + _shift(rows[-1], d_y, xp))
    # the first d_y rows of F^m B_c: R_m[:, :d_y] B, m = 0..H-1
    responses = [row[..., :d_y] @ B for row in rows[:horizon]]
    return _assemble(rows[1:], responses, xp)


def _shift(rows, d_y: int, xp):
    """[R[:, d_y:], 0]: the rows of the companion matrix's shift part applied to R."""
    return xp.concatenate([rows[..., d_y:], xp.zeros_like(rows[..., :d_y])], axis=-1)


def _assemble(rows, responses, xp):
    """G from R_1..R_H (each (..., d_y, p d_y)) and R_m[:, :d_y] B, m < H ((..., d_y, d_u)).

    Block row k is [R_k, M_{k-1}, ..., M_0, 0, ..., 0]: block (k, j) of the input part is
    M_{k-j} for k >= j and zero above the diagonal, placed by one gather.
    """
    horizon = len(rows)
    d_y, n_state = rows[0].shape[-2:]
    d_u = responses[0].shape[-1]
    batch = rows[0].shape[:-2]
    state_part = xp.stack(rows, axis=-3).reshape(*batch, horizon * d_y, n_state)
    if d_u == 0:
        return state_part
    stacked = xp.stack(responses, axis=-3)
    padded = xp.concatenate([xp.zeros_like(stacked[..., :1, :, :]), stacked], axis=-3)
    lag = np.arange(horizon)[:, None] - np.arange(horizon)[None, :]
    blocks = xp.take(padded, np.where(lag >= 0, lag + 1, 0), axis=-3)  # (..., H, H, d_y, d_u)
    input_part = xp.swapaxes(blocks, -3, -2).reshape(*batch, horizon * d_y, horizon * d_u)
    return xp.concatenate([state_part, input_part], axis=-1)


def companion_rollout_derivatives(A, B, horizon: int):
    """G(θ), ∂G/∂θ_i and ∂²G/∂θ_i∂θ_j, exact (NumPy), θ the row-major vec of [A, B].

    A hyper-dual recursion on R_m, the first d_y rows of F^m: R_{m+1} = R_m[:, :d_y] A +
    [R_m[:, d_y:], 0] gives ∂_i R_{m+1} = ∂_i R_m[:, :d_y] A + R_m[:, :d_y] ∂_i A + [∂_i R_m[:,
    d_y:], 0] and ∂_ij R_{m+1} = ∂_ij R_m[:, :d_y] A + ∂_i R_m[:, :d_y] ∂_j A + ∂_j R_m[:, :d_y]
    ∂_i A + [∂_ij R_m[:, d_y:], 0], and likewise for the input responses R_m[:, :d_y] B.

    Parameters
    ----------
    A : array_like, shape (..., d_y, p d_y)
        [A_1, ..., A_p], with any leading batch axes.
    B : array_like, shape (..., d_y, d_u)
        The input coefficient (d_u may be 0).
    horizon : int
        H >= 1.

    Returns
    -------
    G : numpy.ndarray, shape (..., H d_y, p d_y + H d_u)
        :func:`companion_rollout`.
    dG : numpy.ndarray, shape (..., P, H d_y, p d_y + H d_u)
        ∂G/∂θ_i, P = d_y (p d_y + d_u).
    ddG : numpy.ndarray, shape (..., P, P, H d_y, p d_y + H d_u)
        ∂²G/∂θ_i∂θ_j.

    Examples
    --------
    >>> from msbook.models.lags import companion_rollout_derivatives
    >>> G, dG, ddG = companion_rollout_derivatives(np.array([[0.5, 0.25]]), np.zeros((1, 0)), 2)

    Step 2 predicts [A_1^2 + A_2, A_1 A_2] z_t; its derivatives along A_1 and A_2, and its
    second derivative along A_1:

    >>> dG[:, 1].tolist(), ddG[0, 0, 1].tolist()
    ([[1.0, 0.25], [1.0, 0.5]], [2.0, 0.0])
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    d_y, n_state = A.shape[-2:]
    d_u = B.shape[-1]
    batch = A.shape[:-2]
    n_params = d_y * (n_state + d_u)
    basis = np.eye(n_params).reshape(n_params, d_y, n_state + d_u)
    dA, dB = basis[..., :n_state], basis[..., n_state:]
    row = np.broadcast_to(np.eye(d_y, n_state), (*batch, d_y, n_state))
    d_row = np.zeros((*batch, n_params, d_y, n_state))
    dd_row = np.zeros((*batch, n_params, n_params, d_y, n_state))
    rows: list[list[np.ndarray]] = []  # per step m = 1..H: R_m and its derivatives
    responses: list[list[np.ndarray]] = []  # per m = 0..H-1: R_m[:, :d_y] B and its derivatives
    for _ in range(horizon):
        lead, d_lead, dd_lead = row[..., :d_y], d_row[..., :d_y], dd_row[..., :d_y]
        cross_u = np.einsum("...iab,jbc->...ijac", d_lead, dB)
        responses.append(
            [
                lead @ B,
                d_lead @ B[..., None, :, :] + lead[..., None, :, :] @ dB,
                dd_lead @ B[..., None, None, :, :] + cross_u + np.swapaxes(cross_u, -4, -3),
            ]
        )
        cross_y = np.einsum("...iab,jbc->...ijac", d_lead, dA)
        row, d_row, dd_row = (
            lead @ A + _shift(row, d_y, np),
            d_lead @ A[..., None, :, :] + lead[..., None, :, :] @ dA + _shift(d_row, d_y, np),
            dd_lead @ A[..., None, None, :, :]
            + cross_y
            + np.swapaxes(cross_y, -4, -3)
            + _shift(dd_row, d_y, np),
        )
        rows.append([row, d_row, dd_row])
    return tuple(_assemble([r[k] for r in rows], [m[k] for m in responses], np) for k in range(3))


class LaggedPredictors(NamedTuple):
    """The least-squares predictors of one second moment (or of a batch of them).

    Each parameter is a field of the same name.

    Parameters
    ----------
    predictors : dict of str to numpy.ndarray
        "SS": G^SS = G(θ_SS) and "MS": G^MS = Σ_Yz Σ_zz^{-1}, each of shape
        (..., H d_y, p d_y + H d_u).
    A : numpy.ndarray, shape (..., d_y, p d_y)
        [A_1, ..., A_p] of the single-step least squares θ_SS.
    B : numpy.ndarray, shape (..., d_y, d_u)
        The input coefficient of θ_SS.
    """

    predictors: dict[str, np.ndarray]
    A: np.ndarray
    B: np.ndarray


def _check_layout(second_moment, d_y: int, d_u: int, horizon: int, lags: int) -> int:
    """The regressor's size p d_y + H d_u, after checking Σ's shape against it."""
    regressor = lags * d_y + horizon * d_u
    size = regressor + horizon * d_y
    if np.shape(second_moment)[-2:] != (size, size):
        raise ValueError(
            f"second_moment must be (..., {size}, {size}) for d_y = {d_y}, d_u = {d_u}, "
            f"H = {horizon}, p = {lags}; got {np.shape(second_moment)}"
        )
    return regressor


def _least_squares(second_moment: np.ndarray, regressors: int, targets: slice) -> np.ndarray:
    """The coefficient of the targets on the first ``regressors`` entries of w (solves)."""
    gram = second_moment[..., :regressors, :regressors]
    cross = second_moment[..., :regressors, targets]
    return np.swapaxes(np.linalg.solve(gram, cross), -1, -2)


def lagged_predictors(
    second_moment, d_y: int, d_u: int, horizon: int, lags: int
) -> LaggedPredictors:
    """G^SS and G^MS at p lags from Σ, the second moment of w_t, and θ_SS = (A, B).

    Parameters
    ----------
    second_moment : array_like, shape (..., d, d)
        Σ of w_t = [z_t; Y_t] (:func:`lagged_regression_vectors`), d = p d_y + H d_u + H d_y,
        any positive scale (a sum or a mean over samples), any leading batch axes.
    d_y, d_u : int
        The output and input dimensions.
    horizon : int
        H.
    lags : int
        p.

    Returns
    -------
    LaggedPredictors
        {"SS", "MS"} and the single-step least squares (A, B).

    Examples
    --------
    The population Σ of the AR(1) series y_{t+1} = 0.5 y_t + e_t at H = 2 and p = 2: the
    second lag gets no weight and SS = MS = G*:

    >>> from msbook.models.lags import lagged_predictors
    >>> sigma = (4 / 3) * 0.5 ** np.abs(np.subtract.outer([0, -1, 1, 2], [0, -1, 1, 2]))
    >>> fit = lagged_predictors(sigma, 1, 0, 2, 2)
    >>> np.round(fit.A, 6).tolist(), np.round(fit.predictors["MS"], 6).tolist()
    ([[0.5, 0.0]], [[0.5, 0.0], [0.25, 0.0]])
    """
    second_moment = np.asarray(second_moment, dtype=float)
    regressor = _check_layout(second_moment, d_y, d_u, horizon, lags)
    single = lags * d_y + d_u
    model = _least_squares(second_moment, single, slice(regressor, regressor + d_y))
    A, B = model[..., : lags * d_y], model[..., lags * d_y :]
    multi = _least_squares(second_moment, regressor, slice(regressor, None))
    predictors = {"SS": companion_rollout(A, B, horizon), "MS": multi}
    return LaggedPredictors(predictors, A, B)


def multistep_loss(G, second_moment):
    """L(G; Σ) = tr([-G, I] Σ [-G, I]^T): the H-step loss of G, unit weight per step.

    Parameters
    ----------
    G : array, shape (..., H d_y, d_z)
        Predictors (broadcast against ``second_moment``'s batch axes).
    second_moment : array, shape (..., d_z + H d_y, d_z + H d_y)
        Σ of w_t = [z_t; Y_t].

    Returns
    -------
    array, shape (...)
        L of each predictor (NumPy unless an argument is a JAX array).

    Examples
    --------
    >>> from msbook.models.lags import multistep_loss
    >>> sigma = np.array([[2.0, 1.0], [1.0, 3.0]])
    >>> float(multistep_loss(np.array([[0.5]]), sigma))  # 3 - 2 (0.5) 1 + 0.25 (2)
    2.5
    """
    xp = _namespace(G, second_moment)
    G, second_moment = xp.asarray(G), xp.asarray(second_moment)
    d_z = G.shape[-1]
    zz, zY, YY = second_moment[..., :d_z, :d_z], second_moment[..., :d_z, d_z:], second_moment
    YY = YY[..., d_z:, d_z:]
    return (
        xp.trace(YY, axis1=-2, axis2=-1)
        - 2 * xp.sum(G * xp.swapaxes(zY, -1, -2), axis=(-2, -1))
        + xp.sum((G @ zz) * G, axis=(-2, -1))
    )


class LaggedFit(NamedTuple):
    """Fits of I at p lags, one per second moment of the batch.

    Each parameter is a field of the same name.

    Parameters
    ----------
    A : numpy.ndarray, shape (..., d_y, p d_y)
        [A_1, ..., A_p] of θ_I.
    B : numpy.ndarray, shape (..., d_y, d_u)
        The input coefficient of θ_I.
    G : numpy.ndarray, shape (..., H d_y, p d_y + H d_u)
        G^I = G(θ_I).
    converged : numpy.ndarray of bool, shape (...)
        Whether the scale-free gradient norm met the tolerance.
    steps : numpy.ndarray of int, shape (...)
        Accepted damped Newton steps.
    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    converged: np.ndarray
    steps: np.ndarray


def _scales(second_moment: np.ndarray, d_y: int, d_u: int, lags: int) -> np.ndarray:
    """Per entry of w, 1 / the root mean second moment of an output (of an input, on u's).

    Read off y_t's block and u_t's block of Σ, as
    :func:`msbook.fit.levenberg_marquardt.scaled_gradient_norm` reads them at p = 1.
    """
    sigma_y = np.sqrt(np.trace(second_moment[..., :d_y, :d_y], axis1=-2, axis2=-1) / d_y)
    size = second_moment.shape[-1]
    scales = np.repeat((1 / sigma_y)[..., None], size, axis=-1)
    if d_u:
        u = slice(lags * d_y, lags * d_y + d_u)
        sigma_u = np.sqrt(np.trace(second_moment[..., u, u], axis1=-2, axis2=-1) / d_u)
        horizon = (size - lags * d_y) // (d_u + d_y)
        inputs = slice(lags * d_y, lags * d_y + horizon * d_u)
        scales[..., inputs] = (1 / sigma_u)[..., None]
    return scales


@partial(jax.jit, static_argnames=("horizon", "d_y", "d_u", "lags"))
def _autodiff_derivatives(thetas, targets, grams, horizon: int, d_y: int, d_u: int, lags: int):
    """f, ∇f, ∇²f of f(θ) = tr((G(θ) - T) S (G(θ) - T)^T) for a batch of (θ, T, S), by JAX.

    f = L(G(θ); Σ) - L(G^MS; Σ) with T = G^MS and S = Σ_zz (no cancellation near I = MS).
    """

    def value(theta, target, gram):
        model = theta.reshape(d_y, lags * d_y + d_u)
        G = companion_rollout(model[:, : lags * d_y], model[:, lags * d_y :], horizon, jnp)
        residual = G - target
        return jnp.sum((residual @ gram) * residual)

    def one(theta, target, gram):
        f, gradient = jax.value_and_grad(value)(theta, target, gram)
        return f, gradient, jax.hessian(value)(theta, target, gram)

    return jax.vmap(one)(thetas, targets, grams)


def _chunked_autodiff(thetas, targets, grams, horizon: int, d_y: int, d_u: int, lags: int):
    """:func:`_autodiff_derivatives` in chunks of ``_CHUNK`` problems (the last one padded)."""
    count = len(thetas)
    padding = -count % _CHUNK  # padded with the first problem: finite
    index = np.concatenate([np.arange(count), np.zeros(padding, dtype=int)])
    chunks = [
        _autodiff_derivatives(
            thetas[index[at : at + _CHUNK]],
            targets[index[at : at + _CHUNK]],
            grams[index[at : at + _CHUNK]],
            horizon,
            d_y,
            d_u,
            lags,
        )
        for at in range(0, count + padding, _CHUNK)
    ]
    return tuple(np.concatenate([np.asarray(c[k]) for c in chunks])[:count] for k in range(3))


_EXACT_CHUNK_ENTRIES = 20_000_000
"""The exact derivatives run on as many problems at once as keep the second derivatives of
the rollout (P^2 H d_y (p d_y + H d_u) entries per problem, P = d_y (p d_y + d_u)) within this
many entries (160 MB)."""


def _exact_derivatives(thetas, targets, grams, horizon: int, d_y: int, d_u: int, lags: int):
    """f, ∇f, ∇²f of :func:`_autodiff_derivatives`' f from the exact rollout derivatives.

    ∂_i f = 2 <(G - T) S, ∂_i G> and ∂_ij f = 2 <∂_i G S, ∂_j G> + 2 <(G - T) S, ∂_ij G>,
    in chunks of problems whose second derivatives fit ``_EXACT_CHUNK_ENTRIES``.
    """
    per_problem = thetas.shape[1] ** 2 * targets.shape[1] * targets.shape[2]
    chunk = max(1, _EXACT_CHUNK_ENTRIES // per_problem)
    if len(thetas) > chunk:
        parts = [
            _exact_derivatives(
                thetas[at : at + chunk],
                targets[at : at + chunk],
                grams[at : at + chunk],
                horizon,
                d_y,
                d_u,
                lags,
            )
            for at in range(0, len(thetas), chunk)
        ]
        return tuple(np.concatenate([part[k] for part in parts]) for k in range(3))
    model = thetas.reshape(-1, d_y, lags * d_y + d_u)
    G, dG, ddG = companion_rollout_derivatives(
        model[..., : lags * d_y], model[..., lags * d_y :], horizon
    )
    weighted = (G - targets) @ grams
    gradient = 2 * np.einsum("sab,sjab->sj", weighted, dG)
    hessian = 2 * np.einsum("siac,sjac->sij", dG @ grams[:, None], dG)
    hessian = hessian + 2 * np.einsum("sab,sijab->sij", weighted, ddG)
    return np.sum(weighted * (G - targets), axis=(1, 2)), gradient, hessian


_DERIVATIVES = {"autodiff": _chunked_autodiff, "exact": _exact_derivatives}


def intermediate_lagged_fit(
    second_moment,
    d_y: int,
    d_u: int,
    horizon: int,
    lags: int,
    max_steps: int = LAGGED_MAX_STEPS,
    tolerance: float = LAGGED_GRADIENT_TOLERANCE,
    derivatives: str = "autodiff",
) -> LaggedFit:
    """θ_I = argmin_θ L(G(θ); Σ) over ARX(p) models, for every Σ of a batch, started at SS.

    Each Σ is first rescaled to unit mean second moments of an output and an input (the fit
    is then free of the data's units: A is unchanged, B scales back by σ_y / σ_u), and the
    problem f(θ) = tr((G(θ) - G^MS) Σ_zz (G(θ) - G^MS)^T) = L(G(θ); Σ) - L(G^MS; Σ) is
    solved by :func:`msbook.models.damped_newton.minimise`, which evaluates only the fits
    still running, each with its own (G^MS, Σ_zz) (its ``data``). f, ∇f and ∇²f come from JAX
    autodiff, run in chunks of a fixed size (``_CHUNK``) so that a batch of any size compiles
    one program per (H, p, d_y, d_u), or from the exact derivatives of the rollout
    (:func:`companion_rollout_derivatives`, NumPy, nothing to compile): the same steps to
    rounding.

    Parameters
    ----------
    second_moment : array_like, shape (..., d, d)
        Σ of w_t (:func:`lagged_regression_vectors`), d = p d_y + H d_u + H d_y, any positive
        scale, any leading batch axes.
    d_y, d_u : int
        The output and input dimensions.
    horizon : int
        H.
    lags : int
        p.
    max_steps : int
        Attempted steps per fit, at most.
    tolerance : float
        On ||∇f|| of the rescaled problem (the scale-free gradient norm).
    derivatives : {"autodiff", "exact"}
        JAX autodiff (jitted, vmapped) or the exact NumPy derivatives of the rollout.

    Returns
    -------
    LaggedFit
        A, B, G^I, whether each fit converged, and its accepted steps.

    Raises
    ------
    ValueError
        If Σ's shape does not match (d_y, d_u, H, p) or ``derivatives`` is unknown.

    Examples
    --------
    On the population Σ of an AR(1) series the AR(2) fit of I is the truth (as SS and MS):

    >>> from msbook.models.lags import intermediate_lagged_fit
    >>> sigma = (4 / 3) * 0.5 ** np.abs(np.subtract.outer([0, -1, 1, 2], [0, -1, 1, 2]))
    >>> fit = intermediate_lagged_fit(sigma, 1, 0, 2, 2)
    >>> np.round(fit.A, 6).tolist(), bool(fit.converged)
    ([[0.5, 0.0]], True)
    """
    if derivatives not in _DERIVATIVES:
        raise ValueError(f"derivatives must be 'autodiff' or 'exact', got {derivatives!r}")
    differentiate = _DERIVATIVES[derivatives]
    second_moment = np.asarray(second_moment, dtype=float)
    regressor = _check_layout(second_moment, d_y, d_u, horizon, lags)
    batch = second_moment.shape[:-2]
    size = second_moment.shape[-1]
    sigma = second_moment.reshape(-1, size, size)
    scales = _scales(sigma, d_y, d_u, lags)
    scaled = sigma * scales[:, :, None] * scales[:, None, :]
    start = lagged_predictors(scaled, d_y, d_u, horizon, lags)
    targets = start.predictors["MS"]
    grams = scaled[:, :regressor, :regressor]
    n_fits = sigma.shape[0]
    thetas = np.concatenate([start.A, start.B], axis=-1).reshape(n_fits, -1)

    def evaluate(candidates, targets, grams):
        return differentiate(candidates, targets, grams, horizon, d_y, d_u, lags)

    minimum = damped_newton.minimise(evaluate, thetas, max_steps, tolerance, data=(targets, grams))
    model = minimum.theta.reshape(n_fits, d_y, lags * d_y + d_u)
    A = model[..., : lags * d_y]
    B = model[..., lags * d_y :]
    if d_u:  # B' = B σ_u / σ_y in the rescaled units
        B = B * (scales[:, lags * d_y] / scales[:, 0])[:, None, None]
    G = companion_rollout(A, B, horizon)
    return LaggedFit(
        A.reshape(*batch, d_y, lags * d_y),
        B.reshape(*batch, d_y, d_u),
        G.reshape(*batch, *G.shape[-2:]),
        minimum.converged.reshape(batch),
        minimum.steps.reshape(batch),
    )


def window_second_moments(y_window, u_window, horizon: int, lags: int) -> np.ndarray:
    """(1/n) sum_t w_t w_t^T of each window, w_t of :func:`lagged_regression_vectors`.

    Parameters
    ----------
    y_window : array_like, shape (K, N, d_y)
        The windows' outputs (as they are fitted: centred by the caller).
    u_window : array_like, shape (K, N, d_u)
        Their inputs.
    horizon, lags : int
        H and p.

    Returns
    -------
    numpy.ndarray, shape (K, d, d)
        Σ̂ of each window over its n = N - H - p + 1 samples, d = p d_y + H d_u + H d_y.

    Examples
    --------
    >>> from msbook.models.lags import window_second_moments
    >>> y = np.arange(12.0).reshape(2, 6, 1) - 2.5
    >>> window_second_moments(y, np.zeros((2, 6, 0)), 1, 2).shape
    (2, 3, 3)
    """
    vectors = lagged_regression_vectors(
        np.asarray(y_window, float), np.asarray(u_window, float), horizon, lags
    )
    return np.einsum("kti,ktj->kij", vectors, vectors) / vectors.shape[1]


def lagged_window_fits(
    y_window, u_window, horizon: int, lags: int, predictor: str, derivatives: str = "exact"
) -> tuple[np.ndarray, np.ndarray]:
    """Ĝ of SS, I or MS at p lags on each window, and whether each fit converged.

    SS is the least squares of y_{t+1} on [y_t; ...; y_{t-p+1}; u_t] over the window's N - p
    samples (its own single-step moment, as the fits at p = 1 have it), rolled out; MS and I
    read the H-step moment (I started at SS, by :func:`intermediate_lagged_fit`, by default
    with NumPy's exact derivatives: nothing to compile).

    Parameters
    ----------
    y_window : array_like, shape (K, N, d_y)
        The windows' outputs, centred.
    u_window : array_like, shape (K, N, d_u)
        Their inputs.
    horizon, lags : int
        H and p.
    predictor : {"SS", "I", "MS"}
        Which predictor.
    derivatives : {"exact", "autodiff"}
        How the fit of I differentiates (:func:`intermediate_lagged_fit`).

    Returns
    -------
    G : numpy.ndarray, shape (K, H d_y, p d_y + H d_u)
        Ĝ of each window.
    converged : numpy.ndarray of bool, shape (K,)
        Whether each fit converged (always, for SS and MS).

    Examples
    --------
    >>> from msbook.models.lags import lagged_window_fits
    >>> y = np.sin(np.arange(40.0) / 3).reshape(1, 40, 1)
    >>> G, converged = lagged_window_fits(y - y.mean(), np.zeros((1, 40, 0)), 3, 2, "I")
    >>> G.shape, bool(converged[0])
    ((1, 3, 2), True)
    """
    y_window, u_window = np.asarray(y_window, float), np.asarray(u_window, float)
    d_y, d_u = y_window.shape[-1], u_window.shape[-1]
    if predictor == "SS":
        single = lagged_predictors(
            window_second_moments(y_window, u_window, 1, lags), d_y, d_u, 1, lags
        )
        G = companion_rollout(single.A, single.B, horizon)
        return G, np.ones(len(G), dtype=bool)
    second_moment = window_second_moments(y_window, u_window, horizon, lags)
    if predictor == "MS":
        G = lagged_predictors(second_moment, d_y, d_u, horizon, lags).predictors["MS"]
        return G, np.ones(len(G), dtype=bool)
    if predictor != "I":
        raise ValueError(f"predictor must be SS, I or MS, got {predictor!r}")
    fit = intermediate_lagged_fit(second_moment, d_y, d_u, horizon, lags, derivatives=derivatives)
    return np.asarray(fit.G), np.asarray(fit.converged, dtype=bool)


def bic_lag_order(outputs, inputs=None, max_lags: int = MAX_LAGS) -> tuple[int, dict[int, float]]:
    """The lag order p in 1..max_lags of least BIC for the one-step ARX(p) least squares.

    Every p is fitted on the same samples (t from max_lags - 1 on, 0-based), each column
    centred by its mean: BIC(p) = n log det Σ̂_e(p) + k(p) log n, with Σ̂_e the residual
    covariance (divided by n), k(p) = d_y (p d_y + d_u) coefficients and n the samples.

    Parameters
    ----------
    outputs : array_like, shape (T, d_y)
        The series.
    inputs : array_like, shape (T, d_u), optional
        Its inputs.
    max_lags : int
        The largest p tried.

    Returns
    -------
    p : int
        The order of least BIC.
    bic : dict of int to float
        BIC(p) for every p tried.

    Raises
    ------
    ValueError
        If the series is too short for max_lags or a residual covariance is singular.

    Examples
    --------
    An AR(2) series of 2,000 rows:

    >>> import msbook as ms
    >>> from msbook.models.lags import bic_lag_order
    >>> noise = ms.random_generator(1).standard_normal(2000)
    >>> y = np.zeros(2000)
    >>> for t in range(2, 2000):
    ...     y[t] = 1.2 * y[t - 1] - 0.5 * y[t - 2] + noise[t]
    >>> bic_lag_order(y[:, None], max_lags=6)[0]
    2
    """
    y = np.asarray(outputs, dtype=float)
    y = y[:, None] if y.ndim == 1 else y
    samples, d_y = y.shape
    u = np.zeros((samples, 0)) if inputs is None else np.asarray(inputs, dtype=float)
    u = u[:, None] if u.ndim == 1 else u
    y, u = y - y.mean(axis=0), u - u.mean(axis=0)
    n = samples - max_lags
    if n <= max_lags * d_y + u.shape[1] + 1:
        raise ValueError(f"{samples} rows are too few for lag orders up to {max_lags}")
    target = y[max_lags:]
    lagged = [y[max_lags - i : samples - i] for i in range(1, max_lags + 1)]
    inputs_now = u[max_lags - 1 : samples - 1]
    bic = {}
    for p in range(1, max_lags + 1):
        regressors = np.concatenate([*lagged[:p], inputs_now], axis=1)
        coefficients, *_ = np.linalg.lstsq(regressors, target, rcond=None)
        residual = target - regressors @ coefficients
        sign, log_det = np.linalg.slogdet(residual.T @ residual / n)
        if sign <= 0:
            raise ValueError("a residual covariance is singular: the series is deterministic")
        bic[p] = float(n * log_det + d_y * regressors.shape[1] * np.log(n))
    return min(bic, key=lambda p: bic[p]), bic


def minimum_lagged_length(d_y: int, d_u: int, horizon: int, lags: int = 1) -> int:
    """The smallest N whose regressions at p lags are not singular: p d_y + H d_u + H + p.

    A window of N rows holds N - H - p + 1 samples of the p d_y + H d_u regressors; at p = 1
    this is :func:`msbook.models.systems.minimum_length`, d_y + H d_u + H + 1.

    Parameters
    ----------
    d_y, d_u : int
        The output and input dimensions.
    horizon : int
        H.
    lags : int
        p.

    Returns
    -------
    int
        p d_y + H d_u + H + p.

    Examples
    --------
    >>> from msbook.models.lags import minimum_lagged_length
    >>> minimum_lagged_length(1, 0, 5), minimum_lagged_length(1, 0, 5, 3)
    (7, 11)
    """
    return lags * d_y + horizon * d_u + horizon + lags


def check_lags(lags: object) -> int:
    """The lag order p as an int in 1..:data:`MAX_LAGS`; ValueError (one line) otherwise.

    Parameters
    ----------
    lags : object
        The lag order asked for.

    Returns
    -------
    int
        p.

    Raises
    ------
    ValueError
        If p is not an integer from 1 to :data:`MAX_LAGS`.

    Examples
    --------
    >>> from msbook.models.lags import check_lags
    >>> check_lags(3)
    3
    """
    if isinstance(lags, bool) or not isinstance(lags, (int, np.integer, float)):
        raise ValueError(f"the lag order p must be an integer from 1 to {MAX_LAGS}, got {lags!r}")
    if int(lags) != lags or not 1 <= lags <= MAX_LAGS:
        raise ValueError(f"the lag order p must be an integer from 1 to {MAX_LAGS}, got {lags}")
    return int(lags)
