"""The estimated mean: what centring each window by its own mean adds to E L(Ĝ^X_N).

On data every fit estimates the mean. The window y_1..y_N, u_1..u_N is centred by its own
means ȳ and ū before SS, I and MS are fitted by least squares on the centred Grams, and the
forecast is m_Y + Ĝ (z - m_z), with m_z = [ȳ; 1_H ⊗ ū] and m_Y = 1_H ⊗ ȳ in the layout of
w = [z; Y] (:func:`msbook.models.grams.regression_vectors`): m_w = [m_z; m_Y] = J [ȳ; ū]
(:func:`mean_loading`).

**The test loss.** For a test pair (z, Y) drawn from the stationary process independently of the
window (mean zero),

    E_test ‖Y - m_Y - Ĝ (z - m_z)‖² = L(Ĝ) + ‖m_Y - Ĝ m_z‖² = L(Ĝ) + m_w^T Q(Ĝ) m_w

exactly, Q(G) = [-G, I]^T [-G, I]. Since m_w = O_p(N^{-1/2}) and Ĝ - G_X = O_p(N^{-1/2}),
E[m_w^T Q(Ĝ) m_w] = tr(Q(G_X) S_w) / N + o(1/N), with

    S_w = lim N E[m_w m_w^T] = J S J^T,

S = sum_{τ in Z} E[x_t x_{t+τ}^T] the long-run covariance of x_t = [y_t; u_t] (2π times its
spectral density at frequency 0, :func:`long_run_covariance`): with R = (I - A)^{-1} and
u_t i.i.d. N(0, I),

    S_yy = C R (B B^T + B_w B_w^T) R^T C^T + D_v D_v^T,   S_yu = C R B,   S_uu = I.

From x_0 = 0 the start-up transient changes E[m_w m_w^T] by O(1/N^2) only (its deficits are
summable), so S_w serves both starts.

**The fit.** With Σ̂ the uncentred sample second moment of w_t over t = 1..n (n = N - H) and
w̄ its sample mean, the centred moment is Σ̂_c = Σ̂ - w̄ m_w^T - m_w w̄^T + m_w m_w^T. The
entries of w̄ average x over o + 1..o + n (o in 0..H, an offset of the layout), those of m_w
over 1..N, so w̄ - m_w = O_p(1/N) (H boundary terms) and Σ̂_c = Σ̂ - m_w m_w^T + O_p(N^{-3/2});
E[(w̄ - m_w) m_w^T] = O(1/N^2). So lim N E[Σ̂_c - Σ] = -(D + S_w) with D the start-up
deficit (:func:`msbook.theory.finite_sample.start_deficit`), the long-run covariance Ω of Σ̂_c
is that of Σ̂ (the shift is O_p(1/N)), and the second-order term of the expansion is
unchanged. The first-order term <∇h_X, lim N E δ> gains -<∇h_X, S_w^{(X)}>, S_w^{(X)} in the
Gram layout X uses (single-step for SS, H-step for I and MS); ∇h_I = ∇h_MS = 0, so only SS
has it, and only when misspecified.

Together (:meth:`msbook.theory.finite_sample.FiniteSampleConstants.mean_term`):

    v_X(estimated mean) = v_X(known mean) + tr(Q(G_X) S_w^{(H)}) - <∇h_X, S_w^{(X)}>.
"""

from __future__ import annotations

import numpy as np

from msbook.models.systems import LinearSystem, check_horizon

__all__ = [
    "MEANS",
    "check_mean",
    "long_run_covariance",
    "mean_loading",
    "offset_term",
    "window_mean_covariance",
]

MEANS = ("known", "estimated")
"""The two treatments of the mean: known (zero, the paper's) or estimated (window centring)."""


def check_mean(mean: object) -> str:
    """``mean`` if it is "known" or "estimated"; otherwise a ValueError.

    Parameters
    ----------
    mean : object
        The treatment of the mean asked for.

    Returns
    -------
    str
        ``mean``.
    """
    if mean not in MEANS:
        raise ValueError(f"mean must be 'known' or 'estimated', got {mean!r}")
    return str(mean)


def long_run_covariance(system: LinearSystem) -> np.ndarray:
    """S = sum_{τ in Z} E[x_t x_{t+τ}^T] of the stationary x_t = [y_t; u_t], in closed form.

    S_yy = C R (B B^T + B_w B_w^T) R^T C^T + D_v D_v^T, S_yu = C R B, S_uu = I, with
    R = (I - A)^{-1}: lim N Cov([ȳ; ū]) for window means over N samples.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1) (inputs i.i.d. N(0, I)).

    Returns
    -------
    numpy.ndarray, shape (d_y + d_u, d_y + d_u)
    """
    A, B, Bw, C, Dv = system.A, system.B, system.Bw, system.C, system.Dv
    gain = C @ np.linalg.inv(np.eye(system.state_dim) - A)
    yy = gain @ (B @ B.T + Bw @ Bw.T) @ gain.T + Dv @ Dv.T
    yu = gain @ B
    covariance = np.block([[yy, yu], [yu.T, np.eye(system.input_dim)]])
    return (covariance + covariance.T) / 2


def mean_loading(system: LinearSystem, horizon: int) -> np.ndarray:
    """J with m_w = J [ȳ; ū]: m_w = [ȳ; 1_H ⊗ ū; 1_H ⊗ ȳ] in the layout of w = [z; Y].

    Parameters
    ----------
    system : LinearSystem
        The system (for d_y and d_u).
    horizon : int
        H of the Gram layout (1 for the single-step regression [y_t; u_t; y_{t+1}]).

    Returns
    -------
    numpy.ndarray, shape (d_y + H d_u + H d_y, d_y + d_u)
    """
    check_horizon(horizon)
    d_y, d_u = system.output_dim, system.input_dim
    outputs = np.hstack([np.eye(d_y), np.zeros((d_y, d_u))])
    inputs = np.hstack([np.zeros((d_u, d_y)), np.eye(d_u)])
    return np.vstack([outputs] + [inputs] * horizon + [outputs] * horizon)


def window_mean_covariance(system: LinearSystem, horizon: int) -> np.ndarray:
    """S_w = lim N E[m_w m_w^T] = J S J^T (:func:`mean_loading`, :func:`long_run_covariance`).

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H of the Gram layout (1 for the single-step regression).

    Returns
    -------
    numpy.ndarray, shape (d, d)
        d = d_y + H d_u + H d_y.
    """
    loading = mean_loading(system, horizon)
    return loading @ long_run_covariance(system) @ loading.T


def offset_term(predictor: np.ndarray, covariance: np.ndarray) -> float:
    """tr(Q(G) S_w), Q(G) = [-G, I]^T [-G, I]: lim N E ‖m_Y - G m_z‖² at a fixed G.

    Parameters
    ----------
    predictor : numpy.ndarray, shape (H d_y, d_z)
        G.
    covariance : numpy.ndarray, shape (d_z + H d_y, d_z + H d_y)
        S_w (:func:`window_mean_covariance` at H).

    Returns
    -------
    float
    """
    residual_map = np.hstack([-predictor, np.eye(predictor.shape[0])])
    return float(np.trace(residual_map @ covariance @ residual_map.T))
