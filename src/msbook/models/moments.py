"""Stationary second moments of the state and of the H-step regressor (fully observed case).

With u_t, w_t i.i.d. standard normal and rho(A) < 1, the state has the stationary covariance
Sigma_x solving the discrete Lyapunov equation Sigma_x = A Sigma_x A^T + B B^T + B_w B_w^T.
The regressor z_t = [x_t; u_t; ...; u_{t+H-1}] has covariance Sigma_z = diag(Sigma_x, I),
since future inputs are independent of the current state.

The window [y_t; ...; y_{t+H}; u_t; ...; u_{t+H-1}] has stationary second moments for any
such system, and the Gram matrices of the H-step regression follow from them
(:func:`population_grams`); the lifted system of Section VI
(:mod:`msbook.models.koopman`) registers its own window with the same function.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from msbook.models.grams import RegressionGrams
from msbook.models.systems import LinearSystem

if TYPE_CHECKING:
    from msbook.models.koopman import KoopmanSystem

__all__ = [
    "output_input_window_covariance",
    "population_grams",
    "regressor_covariance",
    "regressor_cross_covariance",
    "state_input_covariance",
    "stationary_state_covariance",
    "window_grams",
]


def stationary_state_covariance(system: LinearSystem) -> np.ndarray:
    """Sigma_x, the solution of Sigma_x = A Sigma_x A^T + B B^T + B_w B_w^T.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1).

    Returns
    -------
    numpy.ndarray, shape (d_x, d_x)
        Sigma_x, symmetrised.

    Examples
    --------
    For x_{t+1} = a x_t + w_t, Sigma_x = 1 / (1 - a^2):

    >>> import msbook as ms
    >>> np.round(ms.stationary_state_covariance(ms.scalar_system(0.5)), 6).tolist()
    [[1.333333]]
    """
    drive = system.B @ system.B.T + system.Bw @ system.Bw.T
    covariance = scipy.linalg.solve_discrete_lyapunov(system.A, drive)
    return (covariance + covariance.T) / 2


def state_input_covariance(system: LinearSystem) -> np.ndarray:
    """Sigma_{x,u} = diag(Sigma_x, I_{d_u}), the covariance of the single-step regressor.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1).

    Returns
    -------
    numpy.ndarray, shape (d_x + d_u, d_x + d_u)
        Sigma_{x,u}, the covariance of [x_t; u_t].
    """
    return scipy.linalg.block_diag(stationary_state_covariance(system), np.eye(system.input_dim))


def regressor_covariance(system: LinearSystem, horizon: int) -> np.ndarray:
    """Sigma_z = diag(Sigma_x, I_{H d_u}), the covariance of z_t = [x_t; u_{t:t+H-1}].

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1).
    horizon : int
        H.

    Returns
    -------
    numpy.ndarray, shape (d_x + H d_u, d_x + H d_u)
        Sigma_z.

    Examples
    --------
    For x_{t+1} = 0.5 x_t + u_t + w_t, Sigma_x = 2 / (1 - 0.25), and the H = 2 inputs are
    white:

    >>> import msbook as ms
    >>> system = ms.LinearSystem(A=[[0.5]], B=[[1.0]], Bw=[[1.0]], C=[[1.0]], Dv=[[0.0]])
    >>> np.round(ms.regressor_covariance(system, 2), 6).tolist()
    [[2.666667, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    return scipy.linalg.block_diag(
        stationary_state_covariance(system), np.eye(horizon * system.input_dim)
    )


def regressor_cross_covariance(system: LinearSystem, horizon: int, lag: int) -> np.ndarray:
    """R_z(tau) = E[z_t z_{t+tau}^T] under the stationary distribution.

    For tau >= 0 its blocks are E[x_t x_{t+tau}^T] = Sigma_x (A^tau)^T,
    E[u_{t+i} x_{t+tau}^T] = (A^{tau-1-i} B)^T for i < tau, E[u_{t+i} u_{t+tau+j}^T] = I for
    i = tau + j, and zero otherwise; R_z(-tau) = R_z(tau)^T.

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of eq. (1).
    horizon : int
        H (z_t = [x_t; u_t; ...; u_{t+H-1}]).
    lag : int
        tau, of either sign.

    Returns
    -------
    numpy.ndarray, shape (d_x + H d_u, d_x + H d_u)
        R_z(tau).
    """
    if lag < 0:
        return regressor_cross_covariance(system, horizon, -lag).T
    A, B = system.A, system.B
    d_x, d_u = system.state_dim, system.input_dim
    sigma_x = stationary_state_covariance(system)
    size = d_x + horizon * d_u
    cross = np.zeros((size, size))
    cross[:d_x, :d_x] = sigma_x @ np.linalg.matrix_power(A, lag).T
    for i in range(horizon):
        rows = slice(d_x + i * d_u, d_x + (i + 1) * d_u)
        if i < lag:
            cross[rows, :d_x] = (np.linalg.matrix_power(A, lag - 1 - i) @ B).T
        j = i - lag
        if 0 <= j < horizon:
            cross[rows, d_x + j * d_u : d_x + (j + 1) * d_u] = np.eye(d_u)
    return cross


def output_input_window_covariance(system: LinearSystem, horizon: int) -> np.ndarray:
    """Stationary covariance of the window [y_t; ...; y_{t+H}; u_t; ...; u_{t+H-1}].

    Valid for any system (partially observed, with or without inputs):
    E[y_{t+i} y_{t+j}^T] = C A^{i-j} Sigma_x C^T for i > j and C Sigma_x C^T + D_v D_v^T for
    i = j; E[y_{t+i} u_{t+j}^T] = C A^{i-1-j} B for j < i and 0 otherwise; E[u u^T] = I on
    equal times. Here Sigma_x is the stationary covariance of the true state.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1).
    horizon : int
        H.

    Returns
    -------
    numpy.ndarray, shape ((H + 1) d_y + H d_u, (H + 1) d_y + H d_u)
        The window's covariance, outputs first.
    """
    A, B, C = system.A, system.B, system.C
    d_y, d_u = system.output_dim, system.input_dim
    sigma_x = stationary_state_covariance(system)
    powers = [np.linalg.matrix_power(A, k) for k in range(horizon + 1)]
    # the blocks depend on i - j only: C A^k Sigma_x C^T for k <= H, C A^k B for k < H
    output_blocks = [C @ power @ sigma_x @ C.T for power in powers]
    input_blocks = [C @ power @ B for power in powers[:horizon]]
    n_y = (horizon + 1) * d_y
    window = np.zeros((n_y + horizon * d_u, n_y + horizon * d_u))
    for i in range(horizon + 1):
        rows = slice(i * d_y, (i + 1) * d_y)
        for j in range(i + 1):
            block = output_blocks[i - j]
            if i == j:
                block = block + system.Dv @ system.Dv.T
            window[rows, j * d_y : (j + 1) * d_y] = block
            window[j * d_y : (j + 1) * d_y, rows] = block.T
        for j in range(min(i, horizon)):
            cols = slice(n_y + j * d_u, n_y + (j + 1) * d_u)
            window[rows, cols] = input_blocks[i - 1 - j]
            window[cols, rows] = window[rows, cols].T
    window[n_y:, n_y:] = np.eye(horizon * d_u)
    return window


def window_grams(
    window: np.ndarray, output_dim: int, input_dim: int, horizon: int
) -> RegressionGrams:
    """The Gram matrices of Y_t ≈ G z_t read off the window's second moments (count = 1).

    Parameters
    ----------
    window : numpy.ndarray, shape ((H + 1) d_y + H d_u, (H + 1) d_y + H d_u)
        E[w w^T] of w_t = [y_t; ...; y_{t+H}; u_t; ...; u_{t+H-1}] (as
        :func:`output_input_window_covariance`).
    output_dim, input_dim : int
        d_y and d_u.
    horizon : int
        H.

    Returns
    -------
    RegressionGrams
        zz = E[z z^T], Yz = E[Y z^T], YY = E[Y Y^T] with z_t = [y_t; u_t; ...; u_{t+H-1}],
        Y_t = [y_{t+1}; ...; y_{t+H}], and count = 1.
    """
    n_y = (horizon + 1) * output_dim
    z_index = np.r_[np.arange(output_dim), n_y + np.arange(horizon * input_dim)]
    Y_index = np.arange(output_dim, n_y)
    return RegressionGrams(
        zz=window[np.ix_(z_index, z_index)],
        Yz=window[np.ix_(Y_index, z_index)],
        YY=window[np.ix_(Y_index, Y_index)],
        count=np.asarray(1.0),
    )


@functools.singledispatch
def population_grams(system: LinearSystem | KoopmanSystem, horizon: int) -> RegressionGrams:
    """Per-sample stationary Gram matrices of the H-step regression Y_t ≈ G z_t (count = 1).

    With z_t = [y_t; u_t; ...; u_{t+H-1}] and Y_t = [y_{t+1}; ...; y_{t+H}]: zz = E[z z^T],
    Yz = E[Y z^T], YY = E[Y Y^T], the limits of S / n as n grows. Fed to any Gram-based
    function they give its population (N -> infinity) version: ``loss.empirical_loss`` and
    ``loss.loss_from_grams`` the population loss L(G), ``limits.least_squares_limit`` the
    population least-squares limit, and so on.

    The systems of eq. (1) (:class:`~msbook.models.systems.LinearSystem`) and the lifted
    system of Section VI (:class:`~msbook.models.koopman.KoopmanSystem`, z_t = y_t) both have
    theirs (registered for each type): each reads :func:`window_grams` off its window's second
    moments.

    Parameters
    ----------
    system : LinearSystem or KoopmanSystem
        The system and its observation model.
    horizon : int
        H >= 1.

    Returns
    -------
    RegressionGrams
        zz of shape (d_z, d_z), Yz of shape (H d_y, d_z), YY of shape (H d_y, H d_y) and
        count = 1.

    Raises
    ------
    TypeError
        For a system of another type.

    Examples
    --------
    For x_{t+1} = 0.5 x_t + w_t at H = 2: E[y_t^2] = 4/3 and E[y_{t+k} y_t] = 0.5^k 4/3.

    >>> import msbook as ms
    >>> grams = ms.population_grams(ms.scalar_system(0.5), 2)
    >>> np.round(grams.zz, 6).tolist(), np.round(grams.Yz, 6).tolist(), float(grams.count)
    ([[1.333333]], [[0.666667], [0.333333]], 1.0)

    The lifted system of Section VI has its own (z_t = y_t, here d_y = 1):

    >>> ms.population_grams(ms.misspecified_koopman(), 3).Yz.shape
    (3, 1)
    """
    raise TypeError(f"no population Gram matrices for a {type(system).__name__}")


@population_grams.register(LinearSystem)
def _linear_population_grams(system: LinearSystem, horizon: int) -> RegressionGrams:
    """:func:`population_grams` of eq. (1), from :func:`output_input_window_covariance`."""
    window = output_input_window_covariance(system, horizon)
    return window_grams(window, system.output_dim, system.input_dim, horizon)
