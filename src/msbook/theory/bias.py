"""The biases B(·) = lim_N E L(Ĝ_N) of Section IV (misspecified setting).

Each estimator converges to the minimiser of its own population criterion, so its bias is the
population loss L of that limit:

* MS (Prop IV.1): the unconstrained population least-squares G_MS = E[Y z^T] E[z z^T]^{-1},
  B(MS) = min_G L(G).
* SS (Prop IV.2): the population single-step model G_y = E[y_{t+1} y_t^T] Sigma_y^{-1}
  (with inputs, the joint regression on [y_t; u_t]) rolled out; B(SS) = L(G(G_y, G_u)).
* I (Prop IV.3): B(I) = min over the rolled-out class of L, a non-convex problem solved here
  by multi-start Levenberg-Marquardt (a grid of starts for scalar outputs).

Every quantity is computed by the direct route (stationary second moments, any B) and, where
the paper gives a formula (B = 0), also by the paper's formula as written, so the two can be
compared.
"""

from __future__ import annotations

import numpy as np

from msbook.models.kalman import innovations_form, innovations_matrices
from msbook.models.loss import innovations_loss, population_loss
from msbook.models.moments import population_grams, stationary_state_covariance
from msbook.models.rollout import rollout_predictor_numpy
from msbook.models.systems import LinearSystem, check_horizon, spectral_radius
from msbook.theory.limits import (
    ESTIMATORS,
    IntermediateLimit,
    least_squares_limit,
    system_limits,
)


def output_covariance(system: LinearSystem) -> np.ndarray:
    """Sigma_y = C Sigma_x C^T + D_v D_v^T, the stationary covariance of y_t."""
    sigma_x = stationary_state_covariance(system)
    return system.C @ sigma_x @ system.C.T + system.Dv @ system.Dv.T


def multi_step_limit(system: LinearSystem, horizon: int) -> np.ndarray:
    """G_MS = lim Ĝ^MS_N = E[Y_t z_t^T] E[z_t z_t^T]^{-1}."""
    check_horizon(horizon)
    return least_squares_limit(population_grams(system, horizon))


def single_step_limit(system: LinearSystem) -> tuple[np.ndarray, np.ndarray]:
    """(G_y, G_u) = lim of the single-step least-squares model (eq. (single-step LS)).

    Without inputs, G_y = E[y_{t+1} y_t^T] Sigma_y^{-1} = C A Sigma_x C^T Sigma_y^{-1}.
    """
    coefficient = least_squares_limit(population_grams(system, 1))
    d_y = system.output_dim
    return coefficient[:, :d_y], coefficient[:, d_y:]


def single_step_spectral_radius(system: LinearSystem) -> float:
    """Spectral radius of the population single-step coefficient G_y (Lemma B.1: <= 1).

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1), partially observed or not.

    Returns
    -------
    float
        rho(G_y).
    """
    return spectral_radius(single_step_limit(system)[0])


def multi_step_bias(system: LinearSystem, horizon: int) -> float:
    """B(MS) = L(G_MS) = min_G L(G), by the direct route.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1), partially observed or not.
    horizon : int
        H >= 1.

    Returns
    -------
    float
        B(MS).
    """
    return float(population_loss(multi_step_limit(system, horizon), system, horizon))


def single_step_bias(system: LinearSystem, horizon: int) -> float:
    """B(SS) = L(G(G_y, G_u)) at the single-step limit, by the direct route.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1), partially observed or not.
    horizon : int
        H >= 1.

    Returns
    -------
    float
        B(SS).
    """
    G_y, G_u = single_step_limit(system)
    return float(population_loss(rollout_predictor_numpy(G_y, G_u, horizon), system, horizon))


def intermediate_limit(
    system: LinearSystem, horizon: int, n_random_starts: int | None = None, seed: int = 0
) -> IntermediateLimit:
    """B(I) = min over the rolled-out class of L (Prop IV.3), solved robustly.

    The I part of :func:`msbook.theory.limits.system_limits` (multi-start Levenberg-Marquardt and a
    Newton polish; for scalar outputs the test suite checks the result against a dense grid).
    """
    return system_limits(system, horizon, n_random_starts, seed).intermediate


def biases(system: LinearSystem, horizon: int) -> dict[str, float]:
    """{"SS": B(SS), "I": B(I), "MS": B(MS)}, each lim_N E L(Ĝ_N) (direct route).

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1), partially observed or not.
    horizon : int
        H >= 1.

    Returns
    -------
    dict of str to float
        B(SS), B(I) and B(MS), keyed "SS", "I" and "MS".
    """
    return system_limits(system, horizon).losses


def paper_single_step_coefficient(system: LinearSystem) -> np.ndarray:
    """C A Sigma_x̂ C^T Sigma_y^{-1}, Prop IV.2's single-step limit *as the paper writes it*.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1), with B = 0 and D_v D_v^T positive definite.

    Returns
    -------
    numpy.ndarray, shape (d_y, d_y)
        M = C A Sigma_x̂ C^T Sigma_y^{-1}.
    """
    form = innovations_form(system)
    sigma_y = output_covariance(system)
    return system.C @ system.A @ form.predictor_covariance @ system.C.T @ np.linalg.inv(sigma_y)


def multi_step_bias_paper(system: LinearSystem, horizon: int) -> float:
    """Prop IV.1 as written.

    tr(Phi (Sigma_x̂ - Sigma_x̂ C^T Sigma_y^{-1} C Sigma_x̂) Phi^T) + ||Gamma_e||_F^2.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1), with B = 0 and D_v D_v^T positive definite.
    horizon : int
        H >= 1.

    Returns
    -------
    float
        B(MS), equal to :func:`multi_step_bias` up to rounding.
    """
    check_horizon(horizon)
    phi, _, gamma_e = innovations_matrices(system, horizon)
    sigma = innovations_form(system).predictor_covariance
    sigma_y_inv = np.linalg.inv(output_covariance(system))
    conditional = sigma - sigma @ system.C.T @ sigma_y_inv @ system.C @ sigma
    return float(np.trace(phi @ conditional @ phi.T) + np.sum(gamma_e**2))


def single_step_bias_paper(system: LinearSystem, horizon: int) -> float:
    """Prop IV.2 as written, with G̃ = [M; M^2; ...; M^H], M = C A Sigma_x̂ C^T Sigma_y^{-1}.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1), with B = 0 and D_v D_v^T positive definite.
    horizon : int
        H >= 1.

    Returns
    -------
    float
        B(SS) as the paper writes it; it differs from :func:`single_step_bias`, the loss of
        the actual single-step limit, since Sigma_x̂ stands where Sigma_x belongs.
    """
    check_horizon(horizon)
    coefficient = paper_single_step_coefficient(system)
    powers = [np.linalg.matrix_power(coefficient, k) for k in range(1, horizon + 1)]
    return innovations_loss(np.vstack(powers), system, horizon)


def biases_by_horizon(
    system: LinearSystem, max_horizon: int, include_paper: bool = False
) -> dict[str, np.ndarray]:
    """B(SS), B(I), B(MS) for every H = 1..max_horizon, as arrays.

    With ``include_paper`` (B = 0 only) also "SS (paper)", Prop IV.2 as written.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1), partially observed or not.
    max_horizon : int
        The largest H.
    include_paper : bool
        Whether to add Prop IV.2 as written (needs B = 0).

    Returns
    -------
    dict of str to numpy.ndarray
        Arrays of shape (max_horizon,), entry H - 1 at horizon H, keyed "SS", "I", "MS" and,
        with ``include_paper``, "SS (paper)".
    """
    check_horizon(max_horizon)
    horizons = range(1, max_horizon + 1)
    rows = [biases(system, horizon) for horizon in horizons]
    table = {name: np.array([row[name] for row in rows]) for name in ESTIMATORS}
    if include_paper:
        table["SS (paper)"] = np.array([single_step_bias_paper(system, h) for h in horizons])
    return table
