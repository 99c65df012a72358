"""Stationary second moments of the state and of the H-step regressor (fully observed case).

With u_t, w_t i.i.d. standard normal and rho(A) < 1, the state has the stationary covariance
Sigma_x solving the discrete Lyapunov equation Sigma_x = A Sigma_x A^T + B B^T + B_w B_w^T.
The regressor z_t = [x_t; u_t; ...; u_{t+H-1}] has covariance Sigma_z = diag(Sigma_x, I),
since future inputs are independent of the current state.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from msbook.systems import LinearSystem


def stationary_state_covariance(system: LinearSystem) -> np.ndarray:
    """Sigma_x, the solution of Sigma_x = A Sigma_x A^T + B B^T + B_w B_w^T."""
    drive = system.B @ system.B.T + system.Bw @ system.Bw.T
    covariance = scipy.linalg.solve_discrete_lyapunov(system.A, drive)
    return (covariance + covariance.T) / 2


def state_input_covariance(system: LinearSystem) -> np.ndarray:
    """Sigma_{x,u} = diag(Sigma_x, I_{d_u}), the covariance of the single-step regressor."""
    return scipy.linalg.block_diag(stationary_state_covariance(system), np.eye(system.input_dim))


def regressor_covariance(system: LinearSystem, horizon: int) -> np.ndarray:
    """Sigma_z = diag(Sigma_x, I_{H d_u}), the covariance of z_t = [x_t; u_{t:t+H-1}]."""
    return scipy.linalg.block_diag(
        stationary_state_covariance(system), np.eye(horizon * system.input_dim)
    )


def regressor_cross_covariance(system: LinearSystem, horizon: int, lag: int) -> np.ndarray:
    """R_z(tau) = E[z_t z_{t+tau}^T] under the stationary distribution.

    For tau >= 0 its blocks are E[x_t x_{t+tau}^T] = Sigma_x (A^tau)^T,
    E[u_{t+i} x_{t+tau}^T] = (A^{tau-1-i} B)^T for i < tau, E[u_{t+i} u_{t+tau+j}^T] = I for
    i = tau + j, and zero otherwise; R_z(-tau) = R_z(tau)^T.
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
