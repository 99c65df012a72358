"""Closed forms of Section III: the reducible errors v_X = lim N E[L(Ĝ_N) - L(G*)] of SS, I, MS.

In the well-specified setting B(X) = L(G*) for every X, so these are the reducible errors v_X
of :attr:`msbook.theory.finite_sample.FiniteSampleConstants.reducible_error`, which
:func:`msbook.theory.finite_sample.finite_sample_constants` returns for such a system.

Notation (paper symbols). The single-step parameter is theta = vec([G_y, G_u]) (column-major,
dimension p = d_x (d_x + d_u)), S = B_w B_w^T, P = F Sigma_z F^T, and

    K = L^T (F Sigma_z F^T kron Gamma^T Gamma) L = sum_{i,j} P_ij kron (Gamma^T Gamma)_ij,

so that a perturbation Δ of (A, B) raises the loss by vec(Δ)^T K vec(Δ) to second order.
For an estimator with lim N Var(vec Δ) = V, the reducible error is tr(V K).

* SS (Prop III.2): V = Sigma_{x,u}^{-1} kron S.
* I (Prop III.3): V = J^{-1} Sigma J^{-1} with J = 2 K (the expected Hessian of the per-time
  multi-step loss m_t at the truth) and Sigma the long-run covariance of its gradient.
  At the truth the multi-step residual is Gamma_w W_t with W_t = w_{t:t+H-1} independent of
  z_t, so by Isserlis' theorem only the pairing (z_t, z_{t+tau})(W_t, W_{t+tau}) survives and
  only lags abs(tau) < H contribute:

      Sigma = 4 sum_{abs(tau)<H} sum_{i,j} [F R_z(tau) F^T]_ij
                                        kron [Gamma^T Gamma_w C_tau Gamma_w^T Gamma]_ij,

  with R_z(tau) = E[z_t z_{t+tau}^T] and C_tau = E[W_t W_{t+tau}^T] (a shifted identity).
* MS (Prop III.1): tr(Gamma_w ((M_MS + H d_u I_H) kron I) Gamma_w^T).

Every closed form has a second route here (the paper's formula and a direct one) so the
tests and the chapter can check one against the other. For I the second route works in
G-space instead of through the kron sums: with D = d vec G(theta) / d theta at the truth
(automatic differentiation of the rollout), J = 2 D^T (Sigma_z kron I) D and
Sigma = 4 D^T Omega D, Omega the long-run covariance of vec(Gamma_w W_t z_t^T) that also
gives V_MS.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from msbook.models.moments import (
    regressor_covariance,
    regressor_cross_covariance,
    state_input_covariance,
    stationary_state_covariance,
)
from msbook.models.predictors import ESTIMATORS
from msbook.models.rollout import (
    noise_response,
    noise_transfer,
    predicted_state_map,
    rollout_derivatives,
)
from msbook.models.systems import LinearSystem, check_horizon

__all__ = [
    "efficiency_gap_matrix",
    "intermediate_gradient_covariance",
    "intermediate_hessian",
    "intermediate_parameter_covariance",
    "intermediate_parameter_covariance_jacobian",
    "intermediate_reducible_error",
    "intermediate_reducible_error_jacobian",
    "loss_curvature",
    "loss_curvature_paper",
    "multi_step_efficiency_gap",
    "multi_step_matrix",
    "multi_step_reducible_error",
    "multi_step_reducible_error_sandwich",
    "multi_step_score_covariance",
    "noise_floor",
    "reducible_errors",
    "reducible_errors_by_horizon",
    "rollout_jacobian",
    "scalar_gap_slope",
    "selection_matrix",
    "single_step_matrix",
    "single_step_parameter_covariance",
    "single_step_reducible_error",
    "single_step_reducible_error_paper",
]


def _blocks(matrix: np.ndarray, horizon: int) -> np.ndarray:
    """Split a (H a, H b) matrix into an (H, H, a, b) array of blocks."""
    rows, cols = matrix.shape[0] // horizon, matrix.shape[1] // horizon
    return matrix.reshape(horizon, rows, horizon, cols).transpose(0, 2, 1, 3)


def _block_kron_sum(left: np.ndarray, right: np.ndarray, horizon: int) -> np.ndarray:
    """sum_{i,j} left_ij kron right_ij for two H x H block matrices."""
    left_blocks, right_blocks = _blocks(left, horizon), _blocks(right, horizon)
    summed = np.einsum("ijab,ijcd->acbd", left_blocks, right_blocks)
    rows, cols = summed.shape[0] * summed.shape[1], summed.shape[2] * summed.shape[3]
    return summed.reshape(rows, cols)


def _noise_lag_covariance(noise_dim: int, horizon: int, lag: int) -> np.ndarray:
    """C_tau = E[W_t W_{t+tau}^T] for W_t = [w_t; ...; w_{t+H-1}], w i.i.d. N(0, I)."""
    return np.kron(np.eye(horizon, k=-lag), np.eye(noise_dim))


def noise_floor(system: LinearSystem, horizon: int) -> float:
    """||Gamma_w||_F^2, the loss of G* (the noise the best predictor cannot remove).

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1); only A and B_w enter.
    horizon : int
        H >= 1.

    Returns
    -------
    float
        ||Gamma_w||_F^2, B(X) of every estimator of a well-specified system.
    """
    check_horizon(horizon)
    return float(np.sum(noise_response(system.A, system.Bw, horizon) ** 2))


def selection_matrix(system: LinearSystem, horizon: int) -> np.ndarray:
    """The paper's selection matrix L, with vec(I_H kron Δ) = L vec(Δ).

    L = sum_i e_i kron I_{d_x+d_u} kron e_i kron I_{d_x}, e_i the i-th column of I_H.

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (H^2 d_x (d_x + d_u), d_x (d_x + d_u))
        L.
    """
    d_x, d_u = system.state_dim, system.input_dim
    terms = (
        np.kron(
            np.kron(np.kron(np.eye(horizon)[:, [i]], np.eye(d_x + d_u)), np.eye(horizon)[:, [i]]),
            np.eye(d_x),
        )
        for i in range(horizon)
    )
    return cast(np.ndarray, sum(terms))  # H >= 1 terms: an array, not sum's start 0


def loss_curvature(system: LinearSystem, horizon: int) -> np.ndarray:
    """K = sum_ij (F Sigma_z F^T)_ij kron (Gamma^T Gamma)_ij, shape (p, p).

    vec(Δ)^T K vec(Δ) is the second-order excess loss of the rolled-out (A, B) + Δ.

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (p, p)
        K, with p = d_x (d_x + d_u).

    Examples
    --------
    For x_{t+1} = 0.5 x_t + w_t at H = 3 (p = 1):

    >>> import msbook as ms
    >>> ms.loss_curvature(ms.scalar_system(0.5), 3).round(6)
    array([[3.416667]])
    >>> ms.loss_curvature(ms.well_specified_system(0.5), 2).shape
    (6, 6)
    """
    check_horizon(horizon)
    F = predicted_state_map(system.A, system.B, horizon)
    gamma = noise_transfer(system.A, horizon)
    predicted_covariance = F @ regressor_covariance(system, horizon) @ F.T
    return _block_kron_sum(predicted_covariance, gamma.T @ gamma, horizon)


def loss_curvature_paper(system: LinearSystem, horizon: int) -> np.ndarray:
    """K by the paper's route, L^T (F Sigma_z F^T kron Gamma^T Gamma) L.

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (p, p)
        K, with p = d_x (d_x + d_u).

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.well_specified_system(0.5)
    >>> bool(np.allclose(ms.loss_curvature_paper(system, 2), ms.loss_curvature(system, 2)))
    True
    """
    check_horizon(horizon)
    F = predicted_state_map(system.A, system.B, horizon)
    gamma = noise_transfer(system.A, horizon)
    L = selection_matrix(system, horizon)
    predicted_covariance = F @ regressor_covariance(system, horizon) @ F.T
    return L.T @ np.kron(predicted_covariance, gamma.T @ gamma) @ L


def single_step_parameter_covariance(system: LinearSystem) -> np.ndarray:
    """Lim N Var(vec[Ĝ_y - A, Ĝ_u - B]) = Sigma_{x,u}^{-1} kron B_w B_w^T (Lemma A.2).

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).

    Returns
    -------
    numpy.ndarray, shape (p, p)
        V_SS, with p = d_x (d_x + d_u) (column-major vec).
    """
    return np.kron(np.linalg.inv(state_input_covariance(system)), system.Bw @ system.Bw.T)


def intermediate_hessian(system: LinearSystem, horizon: int) -> np.ndarray:
    """J = E[nabla^2_theta m_t(A, B)] = 2 K (the residual term vanishes at the truth).

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (p, p)
        J = 2 K (:func:`loss_curvature`), p = d_x (d_x + d_u).
    """
    return 2 * loss_curvature(system, horizon)


def intermediate_gradient_covariance(system: LinearSystem, horizon: int) -> np.ndarray:
    """Sigma = sum_tau E[nabla m_t (nabla m_{t+tau})^T], the long-run gradient covariance.

    Only lags abs(tau) < H contribute (see the module docstring for the derivation).

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (p, p)
        Sigma, p = d_x (d_x + d_u).
    """
    check_horizon(horizon)
    F = predicted_state_map(system.A, system.B, horizon)
    gamma = noise_transfer(system.A, horizon)
    gamma_w = noise_response(system.A, system.Bw, horizon)
    total: np.ndarray | int = 0
    for lag in range(-(horizon - 1), horizon):
        regressor_part = F @ regressor_cross_covariance(system, horizon, lag) @ F.T
        noise_cov = _noise_lag_covariance(system.noise_dim, horizon, lag)
        noise_part = gamma.T @ gamma_w @ noise_cov @ gamma_w.T @ gamma
        total = total + _block_kron_sum(regressor_part, noise_part, horizon)
    return cast(np.ndarray, 4 * total)  # H >= 1 lags: an array


def intermediate_parameter_covariance(system: LinearSystem, horizon: int) -> np.ndarray:
    """Lim N Var(vec[Ĝ^I_y - A, Ĝ^I_u - B]) = J^{-1} Sigma J^{-1} (Lemma A.3).

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (p, p)
        V_I, p = d_x (d_x + d_u) (column-major vec).
    """
    hessian = intermediate_hessian(system, horizon)
    sandwich = np.linalg.solve(hessian, intermediate_gradient_covariance(system, horizon))
    return np.linalg.solve(hessian, sandwich.T).T


def single_step_reducible_error(system: LinearSystem, horizon: int) -> float:
    """Prop III.2: lim N E||(Ĝ^SS_N - G*) Sigma_z^{1/2}||_F^2 = tr(V_SS K).

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    float
        The SS constant tr(V_SS K).

    Examples
    --------
    >>> import msbook as ms
    >>> round(ms.single_step_reducible_error(ms.scalar_system(0.5), 3), 6)
    2.5625
    """
    return float(
        np.trace(single_step_parameter_covariance(system) @ loss_curvature(system, horizon))
    )


def intermediate_reducible_error(system: LinearSystem, horizon: int) -> float:
    """Prop III.3: lim N E||(Ĝ^I_N - G*) Sigma_z^{1/2}||_F^2 = tr(J^{-1} Sigma J^{-1} K).

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    float
        The I constant tr(J^{-1} Sigma J^{-1} K).

    Examples
    --------
    >>> import msbook as ms
    >>> round(ms.intermediate_reducible_error(ms.scalar_system(0.5), 3), 6)
    3.623476
    """
    covariance = intermediate_parameter_covariance(system, horizon)
    return float(np.trace(covariance @ loss_curvature(system, horizon)))


def rollout_jacobian(system: LinearSystem, horizon: int) -> np.ndarray:
    """D = d vec G(G_y, G_u) / d theta at theta* = vec[A, B] (column-major vec).

    Shape (H d_x (d_x + H d_u), d_x (d_x + d_u)); from the exact derivatives of
    :func:`msbook.models.rollout.rollout_derivatives` (whose theta is the row-major vec).

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (H d_x (d_x + H d_u), d_x (d_x + d_u))
        D.
    """
    check_horizon(horizon)
    d_x, d_u = system.state_dim, system.input_dim
    model = np.concatenate([system.A, system.B], axis=1)
    _, dG, _ = rollout_derivatives(model, horizon)
    # dG[i (d_x + d_u) + j] = dG/d[A, B]_ij; column-major: column j d_x + i holds vec(dG_ij)
    by_entry = dG.reshape(d_x, d_x + d_u, *dG.shape[1:])
    return by_entry.transpose(1, 0, 3, 2).reshape(d_x * (d_x + d_u), -1).T


def multi_step_score_covariance(system: LinearSystem, horizon: int) -> np.ndarray:
    """Omega = lim N Cov(vec sum_t Gamma_w W_t z_t^T / sqrt N), the MS score covariance.

    Omega = sum_{abs(tau)<H} R_z(tau) kron Gamma_w C_tau Gamma_w^T (Isserlis, as in the
    module docstring). The middle of the MS sandwich (Prop III.1) and, pulled back by D,
    of I's (Lemma A.3).

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (H d_x d_z, H d_x d_z)
        Omega, with d_z = d_x + H d_u.
    """
    check_horizon(horizon)
    gamma_w = noise_response(system.A, system.Bw, horizon)
    terms = (
        np.kron(
            regressor_cross_covariance(system, horizon, lag),
            gamma_w @ _noise_lag_covariance(system.noise_dim, horizon, lag) @ gamma_w.T,
        )
        for lag in range(-(horizon - 1), horizon)
    )
    return cast(np.ndarray, sum(terms))  # H >= 1 lags: an array, not sum's start 0


def intermediate_parameter_covariance_jacobian(system: LinearSystem, horizon: int) -> np.ndarray:
    """Lemma A.3 by the G-space route: V_I = J^{-1} Sigma J^{-1}.

    J = 2 D^T (Sigma_z kron I) D and Sigma = 4 D^T Omega D (:func:`rollout_jacobian`,
    :func:`multi_step_score_covariance`). The gradient of
    m_t(theta) = ||Y_t - G(theta) z_t||^2 is -2 D^T vec(e_t z_t^T), with e_t = Gamma_w W_t
    at the truth; independent of the kron-sum route of
    :func:`intermediate_parameter_covariance`.

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (p, p)
        V_I, p = d_x (d_x + d_u), equal to :func:`intermediate_parameter_covariance` up to
        rounding.
    """
    D = rollout_jacobian(system, horizon)
    hessian = 2 * D.T @ _vec_loss_weight(system, horizon) @ D
    score = 4 * D.T @ multi_step_score_covariance(system, horizon) @ D
    sandwich = np.linalg.solve(hessian, score)
    return np.linalg.solve(hessian, sandwich.T).T


def intermediate_reducible_error_jacobian(system: LinearSystem, horizon: int) -> float:
    """Prop III.3 by the G-space route: tr(V_I D^T (Sigma_z kron I) D).

    V_I from :func:`intermediate_parameter_covariance_jacobian`.

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    float
        The I constant, equal to :func:`intermediate_reducible_error` up to rounding.
    """
    D = rollout_jacobian(system, horizon)
    covariance = intermediate_parameter_covariance_jacobian(system, horizon)
    return float(np.trace(covariance @ D.T @ _vec_loss_weight(system, horizon) @ D))


def _vec_loss_weight(system: LinearSystem, horizon: int) -> np.ndarray:
    """Sigma_z kron I_{H d_x}: tr(Δ Sigma_z Δ^T) = vec(Δ)^T (Sigma_z kron I) vec(Δ)."""
    return np.kron(regressor_covariance(system, horizon), np.eye(horizon * system.state_dim))


def multi_step_matrix(system: LinearSystem, horizon: int) -> np.ndarray:
    """M_MS, the H x H matrix with entries tr(A^{abs(i-j)}) (Prop III.1).

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1); only A enters.
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (H, H)
        M_MS.

    Examples
    --------
    >>> import msbook as ms
    >>> ms.multi_step_matrix(ms.scalar_system(0.5), 3)
    array([[1.  , 0.5 , 0.25],
           [0.5 , 1.  , 0.5 ],
           [0.25, 0.5 , 1.  ]])
    """
    check_horizon(horizon)
    traces = [np.trace(np.linalg.matrix_power(system.A, k)) for k in range(horizon)]
    index = np.arange(horizon)
    return np.array(traces)[np.abs(index[:, None] - index[None, :])]


def single_step_matrix(system: LinearSystem, horizon: int) -> np.ndarray:
    """M_SS of Prop III.2, the H x H matrix with entries

    tr((I - Sigma_x^{-1} sum_{l=0}^{min(i,j)-2} A^l S (A^l)^T) (A^{abs(j-i)})^T),  S = B_w B_w^T.

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (H, H)
        M_SS.

    Examples
    --------
    >>> import msbook as ms
    >>> ms.single_step_matrix(ms.scalar_system(0.5), 3).round(6)
    array([[1.    , 0.5   , 0.25  ],
           [0.5   , 0.25  , 0.125 ],
           [0.25  , 0.125 , 0.0625]])
    """
    check_horizon(horizon)
    A, S = system.A, system.Bw @ system.Bw.T
    sigma_x_inv = np.linalg.inv(stationary_state_covariance(system))
    removed_noise = [np.zeros_like(A)]
    for ell in range(horizon):
        power = np.linalg.matrix_power(A, ell)
        removed_noise.append(removed_noise[-1] + power @ S @ power.T)
    matrix = np.zeros((horizon, horizon))
    for i in range(1, horizon + 1):
        for j in range(1, horizon + 1):
            kept = np.eye(A.shape[0]) - sigma_x_inv @ removed_noise[min(i, j) - 1]
            matrix[i - 1, j - 1] = np.trace(kept @ np.linalg.matrix_power(A, abs(j - i)).T)
    return matrix


def _noise_weighted_trace(system: LinearSystem, horizon: int, middle: np.ndarray) -> float:
    """tr(Gamma_w (middle kron I_{d_w}) Gamma_w^T)."""
    gamma_w = noise_response(system.A, system.Bw, horizon)
    return float(np.trace(gamma_w @ np.kron(middle, np.eye(system.noise_dim)) @ gamma_w.T))


def multi_step_reducible_error(system: LinearSystem, horizon: int) -> float:
    """Prop III.1: tr(Gamma_w ((M_MS + H d_u I_H) kron I) Gamma_w^T).

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    float
        The MS constant.

    Examples
    --------
    >>> import msbook as ms
    >>> round(ms.multi_step_reducible_error(ms.scalar_system(0.5), 3), 6)
    4.8125
    """
    middle = multi_step_matrix(system, horizon) + horizon * system.input_dim * np.eye(horizon)
    return _noise_weighted_trace(system, horizon, middle)


def multi_step_reducible_error_sandwich(system: LinearSystem, horizon: int) -> float:
    """Prop III.1 by the direct route: tr(V_MS (Sigma_z kron I)) with the sandwich V_MS.

    V_MS = (Sigma_z^{-1} kron I) Omega (Sigma_z^{-1} kron I) and
    Omega = sum_{abs(tau)<H} R_z(tau) kron Gamma_w C_tau Gamma_w^T, so the reducible error is
    sum_tau tr(Sigma_z^{-1} R_z(tau)) tr(Gamma_w C_tau Gamma_w^T).

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    float
        The MS constant, equal to :func:`multi_step_reducible_error` up to rounding.

    Examples
    --------
    >>> import msbook as ms
    >>> round(ms.multi_step_reducible_error_sandwich(ms.scalar_system(0.5), 3), 6)
    4.8125
    """
    check_horizon(horizon)
    sigma_z_inv = np.linalg.inv(regressor_covariance(system, horizon))
    gamma_w = noise_response(system.A, system.Bw, horizon)
    total = 0.0
    for lag in range(-(horizon - 1), horizon):
        noise_cov = _noise_lag_covariance(system.noise_dim, horizon, lag)
        regressor_trace = np.trace(sigma_z_inv @ regressor_cross_covariance(system, horizon, lag))
        total += regressor_trace * np.trace(gamma_w @ noise_cov @ gamma_w.T)
    return float(total)


def single_step_reducible_error_paper(system: LinearSystem, horizon: int) -> float:
    """Prop III.2 as the paper writes it: tr(Gamma_w ((M_SS + d_u I_H) kron I) Gamma_w^T).

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    float
        The SS constant, equal to :func:`single_step_reducible_error` up to rounding.

    Examples
    --------
    >>> import msbook as ms
    >>> round(ms.single_step_reducible_error_paper(ms.scalar_system(0.5), 3), 6)
    2.5625
    """
    middle = single_step_matrix(system, horizon) + system.input_dim * np.eye(horizon)
    return _noise_weighted_trace(system, horizon, middle)


def efficiency_gap_matrix(system: LinearSystem, horizon: int) -> np.ndarray:
    """M_MS - M_SS by the paper's entry formula (Section III-C), not as a difference.

    Entry (i, j) is tr(Sigma_x^{-1} sum_{l=0}^{min(i,j)-2} A^l B_w B_w^T (A^l)^T (A^{abs(j-i)})^T):
    the variance of the noise that the single-step rollout's noise-free forecast discards.

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (H, H)
        M_MS - M_SS.
    """
    check_horizon(horizon)
    A, noise = system.A, system.Bw @ system.Bw.T
    sigma_x_inv = np.linalg.inv(stationary_state_covariance(system))
    powers = [np.linalg.matrix_power(A, k) for k in range(horizon)]
    removed = [np.zeros_like(A)]  # removed[k] = sum_{l<k} A^l B_w B_w^T (A^l)^T
    for power in powers:
        removed.append(removed[-1] + power @ noise @ power.T)
    kept_noise = sigma_x_inv @ np.stack(removed[:horizon])  # k = min(i, j) - 1
    # traces[k, m] = tr(kept_noise[k] (A^m)^T), the sum of their entrywise product
    traces = np.einsum("kab,mab->km", kept_noise, np.stack(powers))
    steps = np.arange(horizon)
    return traces[np.minimum.outer(steps, steps), np.abs(np.subtract.outer(steps, steps))]


def multi_step_efficiency_gap(system: LinearSystem, horizon: int) -> float:
    """The paper's gap between Props III.1 and III.2 (Section III-C).

    tr(Gamma_w ((M_MS - M_SS + (H - 1) d_u I_H) kron I) Gamma_w^T), with M_MS - M_SS from
    `efficiency_gap_matrix`; it must equal the difference of the two reducible errors.

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    float
        The MS constant less the SS constant.

    Examples
    --------
    v_MS - v_SS = 4.8125 - 2.5625 for the scalar system at H = 3:

    >>> import msbook as ms
    >>> round(ms.multi_step_efficiency_gap(ms.scalar_system(0.5), 3), 6)
    2.25
    """
    middle = efficiency_gap_matrix(system, horizon)
    middle = middle + (horizon - 1) * system.input_dim * np.eye(horizon)
    return _noise_weighted_trace(system, horizon, middle)


def scalar_gap_slope(a: float) -> float:
    """lim_H (gap at H+1 - gap at H) for x_{t+1} = a x_t + w_t: (1 + a^2) / (1 - a^2)^2.

    For the scalar system (M_MS - M_SS)_{ij} = a^{abs(i-j)} (1 - a^{2(min(i,j)-1)}) and
    (Gamma_w^T Gamma_w)_{ij} = a^{abs(i-j)} (1 - a^{2(H - max(i,j) + 1)}) / (1 - a^2); each
    added step contributes sum_m a^{2 abs(m)} / (1 - a^2) in the limit, so the gap grows
    linearly in H with this slope, while the SS constant stays bounded.

    Parameters
    ----------
    a : float
        The coefficient a of the scalar system, with abs(a) < 1.

    Returns
    -------
    float
        (1 + a^2) / (1 - a^2)^2.

    Raises
    ------
    ValueError
        If abs(a) >= 1.

    Examples
    --------
    >>> import msbook as ms
    >>> round(ms.scalar_gap_slope(0.5), 6)
    2.222222
    """
    if not abs(a) < 1:
        raise ValueError(f"a: the gap slope needs a stable system, abs(a) < 1, got {a}")
    return (1 + a**2) / (1 - a**2) ** 2


def reducible_errors(system: LinearSystem, horizon: int) -> dict[str, float]:
    """The reducible errors v_X {"SS", "I", "MS"} of Props III.2, III.3 and III.1.

    The book's one entry point for v_X is
    :func:`msbook.theory.finite_sample.finite_sample_constants`, which returns these for a
    well-specified system.

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    horizon : int
        H >= 1.

    Returns
    -------
    dict of str to float
        v_X = lim N E[L(Ĝ_N) - L(G*)] for each estimator, keyed "SS", "I" and "MS".

    Raises
    ------
    ValueError
        If ``system`` is not well specified.

    Examples
    --------
    >>> import msbook as ms
    >>> errors = ms.reducible_errors(ms.scalar_system(0.5), 3)
    >>> {name: round(value, 6) for name, value in errors.items()}
    {'SS': 2.5625, 'I': 3.623476, 'MS': 4.8125}
    """
    if not system.is_well_specified:
        raise ValueError(
            "system: the reducible-error closed forms of Section III need C = I and D_v = 0"
        )
    return {
        "SS": single_step_reducible_error(system, horizon),
        "I": intermediate_reducible_error(system, horizon),
        "MS": multi_step_reducible_error(system, horizon),
    }


def reducible_errors_by_horizon(system: LinearSystem, max_horizon: int) -> dict[str, np.ndarray]:
    """The reducible errors v_X for every H = 1..max_horizon, as arrays keyed "SS", "I", "MS".

    Parameters
    ----------
    system : LinearSystem
        The fully observed system of Section III (C = I, D_v = 0).
    max_horizon : int
        The largest H, >= 1.

    Returns
    -------
    dict of str to numpy.ndarray
        :func:`reducible_errors` against H, each of shape (max_horizon,).
    """
    check_horizon(max_horizon)
    rows = [reducible_errors(system, horizon) for horizon in range(1, max_horizon + 1)]
    return {name: np.array([row[name] for row in rows]) for name in ESTIMATORS}
