"""Certainty-equivalent MPC from an H-step predictor, its closed loop and its cost (Section V).

Given Ĝ = [P | Q] (P acting on y_t, Q on u_{t:t+H-1}), the MPC input sequence minimises

    sum_{i=1}^H ||ŷ_{t+i}||^2 + ||u_{t+i-1}||^2   s.t.   ŷ_{t+1:t+H} = P y_t + Q u_{t:t+H-1},

i.e. ||P y + Q U||^2 + ||U||^2, whose minimiser is U = K_H(Ĝ) y_t with
K_H(Ĝ) = -(Q^T Q + I)^{-1} Q^T P. Only the first input is applied: u_t = K(Ĝ) y_t with K(Ĝ)
the first d_u rows of K_H(Ĝ).

Cost normalisation: the paper writes J = limsup_T E sum_{t<=T} (y^T y + u^T u), which diverges
for any noisy system. The book uses the **average** cost J = lim_t E[y_t^T y_t + u_t^T u_t]
under the stationary closed loop, computed exactly from a discrete Lyapunov equation, and
J = inf when the closed loop is unstable. The clipped cost is the soft minimum
J̃ = -log(exp(-J) + exp(-M)) = min(J, M) - log(1 + exp(-abs(J - M))), between min(J, M) - log 2 and
min(J, M): at most M for every gain, so that its mean over datasets is finite where the mean of
J (on the stable event too) is not.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple, overload

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from msbook.models.systems import LinearSystem
from msbook.theory.limits import PopulationLimits, system_limits

__all__ = [
    "CLIP_LEVEL",
    "ClosedLoop",
    "clipped",
    "closed_loop",
    "closed_loop_cost",
    "feedback_gain",
    "lqr",
    "mpc_gain",
    "population_gains",
    "rolled_out_feedback_gain",
]

CLIP_LEVEL = 1000.0
"""M of the clipped cost J̃; unstable loops score J̃ = M (far above the stable costs of the
well-specified loops; a marginally stable loop of the misspecified system can cost more)."""


@overload
def mpc_gain(G: jax.Array, output_dim: int, input_dim: int) -> jax.Array: ...


@overload
def mpc_gain(G: np.ndarray, output_dim: int, input_dim: int) -> np.ndarray: ...


def mpc_gain(G: jax.Array | np.ndarray, output_dim: int, input_dim: int) -> jax.Array | np.ndarray:
    """K_H(Ĝ) = -(Theta_U^T Theta_U + I)^{-1} Theta_U^T Theta_y, batched over leading axes.

    Parameters
    ----------
    G : array, shape (..., H d_y, d_y + H d_u)
        The H-step predictor [Theta_y | Theta_U].
    output_dim, input_dim : int
        d_y and d_u.

    Returns
    -------
    jax.Array or numpy.ndarray, shape (..., H d_u, d_y)
        A NumPy array for a NumPy ``G`` (closed forms: no JAX compilation per H), a JAX array
        otherwise (batched fits, automatic differentiation).
    """
    return _gain(G, output_dim, input_dim, rows=None)


def _gain(G, output_dim: int, input_dim: int, rows: int | None):
    """K_H(G), or its first ``rows`` rows.

    By NumPy for a NumPy ``G``, else by one jitted program (outside ``jax.jit``, its array
    operations would each compile a program of their own).
    """
    if isinstance(G, np.ndarray):
        return _gain_from(G, output_dim, input_dim, rows, np)
    return _jitted_gain(jnp.asarray(G), output_dim, input_dim, rows)


def _gain_from(G, output_dim: int, input_dim: int, rows: int | None, xp):
    """K_H(G) (its first ``rows`` rows if given) with the array module ``xp``."""
    theta_y, theta_u = G[..., :output_dim], G[..., output_dim:]
    if theta_u.shape[-1] == 0 or input_dim == 0:
        raise ValueError("B: MPC needs a system with inputs (d_u >= 1)")
    normal = xp.swapaxes(theta_u, -1, -2) @ theta_u + xp.eye(theta_u.shape[-1])
    gain = -xp.linalg.solve(normal, xp.swapaxes(theta_u, -1, -2) @ theta_y)
    return gain if rows is None else gain[..., :rows, :]


@partial(jax.jit, static_argnames=("output_dim", "input_dim", "rows"))
def _jitted_gain(G: jax.Array, output_dim: int, input_dim: int, rows: int | None) -> jax.Array:
    """K_H(G) by jax.numpy, one program per shape."""
    return _gain_from(G, output_dim, input_dim, rows, jnp)


@overload
def feedback_gain(G: jax.Array, output_dim: int, input_dim: int) -> jax.Array: ...


@overload
def feedback_gain(G: np.ndarray, output_dim: int, input_dim: int) -> np.ndarray: ...


def feedback_gain(
    G: jax.Array | np.ndarray, output_dim: int, input_dim: int
) -> jax.Array | np.ndarray:
    """K(Ĝ), the first d_u rows of K_H(Ĝ): the applied gain u_t = K(Ĝ) y_t.

    Parameters
    ----------
    G : jax.Array or numpy.ndarray, shape (..., H d_y, d_y + H d_u)
        The H-step predictor Ĝ = [P | Q].
    output_dim : int
        d_y.
    input_dim : int
        d_u >= 1.

    Returns
    -------
    jax.Array or numpy.ndarray, shape (..., d_u, d_y)
        K(Ĝ), a NumPy array for a NumPy ``G`` and a JAX array otherwise.

    Examples
    --------
    MPC with the true predictor G* of the fully observed system at H = 2:

    >>> import msbook as ms
    >>> system = ms.well_specified_system(0.5)
    >>> G_star = ms.true_predictor(system.A, system.B, 2)
    >>> ms.feedback_gain(G_star, system.output_dim, system.input_dim).round(6)
    array([[-0.07619, -0.67381]])
    """
    return _gain(G, output_dim, input_dim, rows=input_dim)


@partial(jax.jit, static_argnames="horizon")
def rolled_out_feedback_gain(G_y: jax.Array, G_u: jax.Array, horizon: int) -> jax.Array:
    """K(G(G_y, G_u)) by the finite-horizon Riccati recursion, batched over leading axes.

    For a rolled-out predictor (SS, I) the MPC problem is the H-step LQR of the model
    ŷ_{k+1} = G_y ŷ_k + G_u u_k with cost sum_k ||ŷ_{k+1}||^2 + ||u_k||^2. Backwards from
    P_H = 0, with M = I + P_{k+1}: K_k = -(G_u^T M G_u + I)^{-1} G_u^T M G_y and
    P_k = (G_y + G_u K_k)^T M (G_y + G_u K_k) + K_k^T K_k; the applied gain is K_0, the same
    as :func:`feedback_gain` of G(G_y, G_u) to rounding, at O(H d^3) instead of O((H d_u)^3)
    and without forming G.

    Parameters
    ----------
    G_y : jax.Array, shape (..., d_y, d_y)
        The single-step model's state matrix.
    G_u : jax.Array, shape (..., d_y, d_u)
        Its input matrix, d_u >= 1.
    horizon : int
        H >= 1.

    Returns
    -------
    jax.Array, shape (..., d_u, d_y)
        K(G(G_y, G_u)), the applied gain K_0.
    """
    d_y, d_u = G_u.shape[-2:]
    if d_u == 0:
        raise ValueError("B: MPC needs a system with inputs (d_u >= 1)")
    transpose = lambda a: jnp.swapaxes(a, -1, -2)  # noqa: E731

    def step(P, _):
        M = P + jnp.eye(d_y)
        weighted = transpose(G_u) @ M
        gain = -jnp.linalg.solve(weighted @ G_u + jnp.eye(d_u), weighted @ G_y)
        closed = G_y + G_u @ gain
        return transpose(closed) @ M @ closed + transpose(gain) @ gain, gain

    _, gains = jax.lax.scan(step, jnp.zeros(G_y.shape), None, length=horizon)
    return gains[-1]


class ClosedLoop(NamedTuple):
    """Closed loop of u_t = K y_t on the true system.

    Parameters
    ----------
    spectral_radius : numpy.ndarray
        rho(A + B K C).
    cost : numpy.ndarray
        The average cost lim E[y^T y + u^T u] (inf when unstable).
    clipped_cost : numpy.ndarray
        J̃ = -log(exp(-J) + exp(-M)) (:func:`clipped`).
    """

    spectral_radius: np.ndarray
    cost: np.ndarray
    clipped_cost: np.ndarray


def clipped(cost: np.ndarray, clip_level: float = CLIP_LEVEL) -> np.ndarray:
    """The clipped cost J̃ = -log(exp(-J) + exp(-M)), a soft minimum of J and M.

    J̃ = min(J, M) - log(1 + exp(-abs(J - M))), so min(J, M) - log 2 <= J̃ <= min(J, M): min(J, M)
    to rounding unless J is near M, and exactly M for J = inf (without warnings).

    Parameters
    ----------
    cost : numpy.ndarray
        J, inf where the loop is unstable.
    clip_level : float
        M.

    Returns
    -------
    numpy.ndarray
        J̃, of the shape of ``cost``.
    """
    return -np.logaddexp(-np.asarray(cost, dtype=float), -clip_level)


@jax.jit
def _closed_loop(A, B, Bw, C, Dv, K):
    closed = A + B @ K @ C
    drive = Bw @ Bw.T + B @ K @ Dv @ Dv.T @ jnp.swapaxes(K, -1, -2) @ B.T
    n = A.shape[0]
    kron = jnp.einsum("...ij,...kl->...ikjl", closed, closed).reshape(
        *closed.shape[:-2], n * n, n * n
    )
    flat_drive = drive.reshape(*drive.shape[:-2], n * n, 1)
    covariance = jnp.linalg.solve(jnp.eye(n * n) - kron, flat_drive)
    covariance = covariance.reshape(*closed.shape[:-2], n, n)
    output = C @ covariance @ C.T + Dv @ Dv.T
    weight = jnp.eye(C.shape[0]) + jnp.swapaxes(K, -1, -2) @ K
    cost = jnp.einsum("...ij,...ji->...", weight, output)
    return closed, cost


def closed_loop_cost(matrices: tuple[jax.Array, ...], K: jax.Array) -> jax.Array:
    """J(K) of one gain for the system matrices (A, B, B_w, C, D_v), differentiable in JAX.

    No stability check: use it where rho(A + B K C) < 1, e.g. for derivatives at a
    stabilising gain (:func:`closed_loop` reports unstable loops).

    Parameters
    ----------
    matrices : tuple of jax.Array
        (A, B, B_w, C, D_v) of the true system.
    K : jax.Array, shape (d_u, d_y)
        The output-feedback gain of u_t = K y_t.

    Returns
    -------
    jax.Array, shape ()
        J(K) = tr((I + K^T K)(C Sigma C^T + D_v D_v^T)).
    """
    return _closed_loop(*matrices, K)[1]


def closed_loop(system: LinearSystem, K: np.ndarray, clip_level: float = CLIP_LEVEL) -> ClosedLoop:
    """Spectral radius and average cost of u_t = K y_t, batched over leading axes of ``K``.

    With y = C x + D_v v, the loop is x_{t+1} = (A + B K C) x_t + B K D_v v_t + B_w w_t;
    its stationary covariance solves
    Sigma = A_cl Sigma A_cl^T + B_w B_w^T + B K D_v D_v^T K^T B^T, and
    J = tr((I + K^T K)(C Sigma C^T + D_v D_v^T)). Unstable loops get J = inf.

    Parameters
    ----------
    system : LinearSystem
        The true system of eq. (1).
    K : numpy.ndarray, shape (..., d_u, d_y)
        Output-feedback gains.
    clip_level : float
        M of the clipped cost J̃.

    Returns
    -------
    ClosedLoop
        rho(A + B K C), J and J̃ for each gain, arrays of shape (...).

    Examples
    --------
    The LQR gain, and a gain that destabilises the loop (J = inf, J̃ = M):

    >>> import msbook as ms
    >>> system = ms.well_specified_system(0.5)
    >>> K, cost = ms.lqr(system)
    >>> loop = ms.closed_loop(system, K)
    >>> round(float(loop.spectral_radius), 6), round(float(loop.cost), 6)
    (0.311837, 4.152471)
    >>> unstable = ms.closed_loop(system, np.array([[0.0, 5.0]]))
    >>> float(unstable.cost), float(unstable.clipped_cost)
    (inf, 1000.0)
    """
    K = np.asarray(K, dtype=float)
    matrices = (jnp.asarray(getattr(system, name)) for name in ("A", "B", "Bw", "C", "Dv"))
    closed, cost = (np.asarray(v) for v in _closed_loop(*matrices, jnp.asarray(K)))
    # Eigenvalues on the host: JAX's batched CPU eigvals (LAPACK geev from XLA's worker
    # threads) stalled on batches of 50,000 loops at paper scale.
    radius = np.max(np.abs(np.linalg.eigvals(closed)), axis=-1)
    stable = radius < 1
    cost = np.where(stable & np.isfinite(cost) & (cost >= 0), cost, np.inf)
    return ClosedLoop(radius, cost, clipped(cost, clip_level))


def population_gains(
    system: LinearSystem, horizon: int, limits: PopulationLimits | None = None
) -> dict[str, np.ndarray]:
    """K(G) of the population limits (N -> infinity) of SS, I and MS, keyed by name.

    The limits are those of :func:`msbook.theory.limits.system_limits` (pass ``limits`` if they are
    already computed): the single-step least-squares model rolled out, the minimiser of the
    multi-step loss over the rolled-out class, and the unconstrained multi-step least-squares
    predictor.

    Parameters
    ----------
    system : LinearSystem
        The true system of eq. (1), with inputs (d_u >= 1).
    horizon : int
        H.
    limits : PopulationLimits, optional
        The population limits of ``system`` at ``horizon``; computed when None.

    Returns
    -------
    dict of str to numpy.ndarray
        K(G) of shape (d_u, d_y) for each limit, keyed "SS", "I" and "MS".

    Examples
    --------
    On the system of Section V-B, C B = 0: the single-step model sees no effect of the input
    and its gain is zero.

    >>> import msbook as ms
    >>> gains = ms.population_gains(ms.misspecified_controlled_system(0.5), 2)
    >>> round(float(gains["I"][0, 0]), 4), round(float(gains["MS"][0, 0]), 4)
    (-0.3542, -0.3348)
    >>> bool(np.all(np.abs(gains["SS"]) < 1e-9))
    True
    """
    limits = system_limits(system, horizon) if limits is None else limits
    predictors = limits.predictors
    d_y, d_u = system.output_dim, system.input_dim
    return {name: np.asarray(feedback_gain(G, d_y, d_u)) for name, G in predictors.items()}


def lqr(system: LinearSystem) -> tuple[np.ndarray, float]:
    """The optimal state-feedback gain and its average cost (scipy's Riccati solver).

    For the fully observed system, minimising lim E[x^T x + u^T u] gives
    K = -(I + B^T P B)^{-1} B^T P A with P = DARE(A, B, I, I), and J = tr(P B_w B_w^T).

    Parameters
    ----------
    system : LinearSystem
        A fully observed system (C = I, D_v = 0) with inputs.

    Returns
    -------
    K : numpy.ndarray, shape (d_u, d_x)
        The optimal gain of u_t = K x_t.
    cost : float
        Its average cost J = tr(P B_w B_w^T).

    Raises
    ------
    ValueError
        If ``system`` is not fully observed.

    Examples
    --------
    >>> import msbook as ms
    >>> K, cost = ms.lqr(ms.well_specified_system(0.5))
    >>> K.round(6), round(cost, 6)
    (array([[-0.085062, -0.725639]]), 4.152471)
    """
    if not system.is_well_specified:
        raise ValueError("system: the LQR reference is for the fully observed system")
    A, B = system.A, system.B
    P = scipy.linalg.solve_discrete_are(A, B, np.eye(A.shape[0]), np.eye(B.shape[1]))
    K = -np.linalg.solve(np.eye(B.shape[1]) + B.T @ P @ B, B.T @ P @ A)
    return K, float(np.trace(P @ system.Bw @ system.Bw.T))
