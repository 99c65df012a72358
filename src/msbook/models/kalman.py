"""The steady-state Kalman filter and the innovations form of Section IV.

With S the stabilising solution of the filter Riccati equation
S = A S A^T - A S C^T (C S C^T + R)^{-1} C S A^T + B_w B_w^T (R = D_v D_v^T), the predictor
x̂_{t+1} = A x̂_t + B u_t + K (y_t - C x̂_t) with K = A S C^T (C S C^T + R)^{-1} gives

    x̂_{t+1} = A x̂_t + B u_t + K D_e e_t,    y_t = C x̂_t + D_e e_t,

where e_t are i.i.d. standard normal innovations and D_e = (C S C^T + R)^{1/2}.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from msbook.models.systems import LinearSystem

__all__ = [
    "InnovationsForm",
    "innovations_form",
    "innovations_matrices",
    "symmetric_sqrt",
]


def symmetric_sqrt(matrix: np.ndarray) -> np.ndarray:
    """The symmetric positive square root M^{1/2} of a symmetric positive semidefinite M.

    Parameters
    ----------
    matrix : numpy.ndarray, shape (n, n)
        M (symmetrised first; eigenvalues below zero, from rounding, count as zero).

    Returns
    -------
    numpy.ndarray, shape (n, n)
        M^{1/2}, symmetric, with M^{1/2} M^{1/2} = M.
    """
    eigenvalues, eigenvectors = np.linalg.eigh((matrix + matrix.T) / 2)
    return (eigenvectors * np.sqrt(np.clip(eigenvalues, 0, None))) @ eigenvectors.T


@dataclass(frozen=True)
class InnovationsForm:
    """Steady-state Kalman predictor of a system, in the paper's notation.

    Each parameter is an attribute of the same name.

    Parameters
    ----------
    gain : numpy.ndarray, shape (d_x, d_y)
        K = A S C^T (C S C^T + R)^{-1}.
    error_covariance : numpy.ndarray, shape (d_x, d_x)
        S, the one-step prediction error covariance (the Riccati solution).
    innovation_factor : numpy.ndarray, shape (d_y, d_y)
        D_e = (C S C^T + R)^{1/2}.
    predictor_covariance : numpy.ndarray, shape (d_x, d_x)
        Sigma_x̂, the stationary covariance of x̂_t.
    """

    gain: np.ndarray
    error_covariance: np.ndarray
    innovation_factor: np.ndarray
    predictor_covariance: np.ndarray


def innovations_form(system: LinearSystem) -> InnovationsForm:
    """The steady-state Kalman filter of ``system`` (scipy's discrete Riccati solver).

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1), with D_v D_v^T positive definite.

    Returns
    -------
    InnovationsForm
        K, S, D_e and Sigma_x̂ of the steady-state predictor.

    Raises
    ------
    ValueError
        If D_v D_v^T is singular (the paper assumes D_v D_v^T > 0 in Section IV).

    Examples
    --------
    For x_{t+1} = a x_t + w_t, y_t = x_t + v_t, S solves S^2 - a^2 S - 1 = 0 and
    K = a S / (S + 1):

    >>> import msbook as ms
    >>> system = ms.LinearSystem(A=[[0.5]], B=[], Bw=[[1.0]], C=[[1.0]], Dv=[[1.0]])
    >>> form = ms.innovations_form(system)
    >>> round(float(form.error_covariance[0, 0]), 6), round(float(0.25 + np.sqrt(4.0625)) / 2, 6)
    (1.132782, 1.132782)
    >>> round(float(form.gain[0, 0]), 6), round(float(form.innovation_factor[0, 0]), 6)
    (0.265564, 1.460405)
    """
    A, C = system.A, system.C
    sensor = system.Dv @ system.Dv.T
    if np.linalg.matrix_rank(sensor) < system.output_dim:
        raise ValueError("Dv: the innovations form needs D_v D_v^T positive definite")
    error = scipy.linalg.solve_discrete_are(A.T, C.T, system.Bw @ system.Bw.T, sensor)
    error = (error + error.T) / 2
    innovation = C @ error @ C.T + sensor
    gain = A @ error @ C.T @ np.linalg.inv(innovation)
    drive = gain @ innovation @ gain.T + system.B @ system.B.T
    predictor = scipy.linalg.solve_discrete_lyapunov(A, drive)
    return InnovationsForm(
        gain=gain,
        error_covariance=error,
        innovation_factor=symmetric_sqrt(innovation),
        predictor_covariance=(predictor + predictor.T) / 2,
    )


def innovations_matrices(
    system: LinearSystem, horizon: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Phi, G* and Gamma_e of Section IV: y_{t+1:t+H} = Phi x̂_t + G* y_t + Gamma_e e_{t+1:t+H}.

    Phi has block rows C A^{k-1} (A - K C), G* has C A^{k-1} K, and Gamma_e is block lower
    triangular with D_e on the diagonal and C A^{i-j-1} K D_e below it. Section IV sets B = 0.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1), with B = 0 and D_v D_v^T positive definite.
    horizon : int
        H.

    Returns
    -------
    phi : numpy.ndarray, shape (H d_y, d_x)
        Phi.
    g_star : numpy.ndarray, shape (H d_y, d_y)
        G*, the Bayes-optimal predictor of y_{t+1:t+H} from y_t and x̂_t.
    gamma_e : numpy.ndarray, shape (H d_y, H d_y)
        Gamma_e.

    Raises
    ------
    ValueError
        If the system has inputs (B != 0).
    """
    if system.input_dim and np.any(system.B):
        raise ValueError("B: the innovations decomposition of Section IV assumes B = 0")
    form = innovations_form(system)
    A, C, K, D_e = system.A, system.C, form.gain, form.innovation_factor
    d_y = system.output_dim
    powers = [np.linalg.matrix_power(A, k) for k in range(horizon)]
    phi = np.vstack([C @ powers[k] @ (A - K @ C) for k in range(horizon)])
    g_star = np.vstack([C @ powers[k] @ K for k in range(horizon)])
    gamma_e = np.zeros((horizon * d_y, horizon * d_y))
    for i in range(horizon):
        for j in range(i + 1):
            block = D_e if i == j else C @ powers[i - j - 1] @ K @ D_e
            gamma_e[i * d_y : (i + 1) * d_y, j * d_y : (j + 1) * d_y] = block
    return phi, g_star, gamma_e
