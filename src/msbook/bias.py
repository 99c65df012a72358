"""Irreducible errors B(·) = lim_N E L(Ĝ_N) of Section IV (misspecified setting).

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

from typing import NamedTuple

import numpy as np
import scipy.optimize

from msbook.estimators import ESTIMATORS
from msbook.kalman import innovations_form, innovations_matrices
from msbook.loss import innovations_loss, population_loss
from msbook.moments import population_gram_blocks, stationary_state_covariance
from msbook.rollout import rollout_predictor_numpy
from msbook.systems import LinearSystem, spectral_radius


def _check_horizon(horizon: int) -> None:
    if not isinstance(horizon, (int, np.integer)) or isinstance(horizon, bool) or horizon < 1:
        raise ValueError(f"H must be an integer >= 1, got {horizon!r}")


def output_covariance(system: LinearSystem) -> np.ndarray:
    """Sigma_y = C Sigma_x C^T + D_v D_v^T, the stationary covariance of y_t."""
    sigma_x = stationary_state_covariance(system)
    return system.C @ sigma_x @ system.C.T + system.Dv @ system.Dv.T


def multi_step_limit(system: LinearSystem, horizon: int) -> np.ndarray:
    """G_MS = lim Ĝ^MS_N = E[Y_t z_t^T] E[z_t z_t^T]^{-1}."""
    _check_horizon(horizon)
    return _population_least_squares(system, horizon)


def _population_least_squares(system: LinearSystem, horizon: int) -> np.ndarray:
    """E[Y z^T] E[z z^T]^{-1} for the H-step regression."""
    blocks = population_gram_blocks(system, horizon)
    return np.linalg.solve(blocks["zz"], blocks["Yz"].T).T


def single_step_limit(system: LinearSystem) -> tuple[np.ndarray, np.ndarray]:
    """(G_y, G_u) = lim of the single-step least-squares model (eq. (single-step LS)).

    Without inputs, G_y = E[y_{t+1} y_t^T] Sigma_y^{-1} = C A Sigma_x C^T Sigma_y^{-1}.
    """
    coefficient = _population_least_squares(system, 1)
    d_y = system.output_dim
    return coefficient[:, :d_y], coefficient[:, d_y:]


def single_step_spectral_radius(system: LinearSystem) -> float:
    """Spectral radius of the population single-step coefficient G_y (Lemma B.1: <= 1)."""
    return spectral_radius(single_step_limit(system)[0])


def multi_step_bias(system: LinearSystem, horizon: int) -> float:
    """B(MS) = L(G_MS) = min_G L(G), by the direct route."""
    return float(population_loss(multi_step_limit(system, horizon), system, horizon))


def single_step_bias(system: LinearSystem, horizon: int) -> float:
    """B(SS) = L(G(G_y, G_u)) at the single-step limit, by the direct route."""
    G_y, G_u = single_step_limit(system)
    return float(population_loss(rollout_predictor_numpy(G_y, G_u, horizon), system, horizon))


class IntermediateLimit(NamedTuple):
    """The population intermediate predictor: argmin of L over the rolled-out class.

    Attributes
    ----------
    G_y, G_u : numpy.ndarray
        The minimising single-step model.
    bias : float
        B(I) = L(G(G_y, G_u)).
    converged : bool
        Whether the best start met the gradient tolerance.
    n_starts : int
        Number of starts tried.
    """

    G_y: np.ndarray
    G_u: np.ndarray
    bias: float
    converged: bool
    n_starts: int


def starting_points(
    single_step: tuple[np.ndarray, np.ndarray],
    multi_step: np.ndarray,
    n_random: int,
    seed: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Starts for the non-convex B(I): SS, MS's first block row, zero, a grid and random.

    Parameters
    ----------
    single_step : (G_y, G_u)
        The population single-step model.
    multi_step : numpy.ndarray
        The population multi-step predictor G_MS.
    n_random : int
        Number of random starts (drawn with ``seed``).
    seed : int
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    (starts_y, starts_u), shapes (n_starts, d_y, d_y) and (n_starts, d_y, d_u)
    """
    ss_y, ss_u = single_step
    d_y, d_u = ss_u.shape
    ms_start = (multi_step[:d_y, :d_y], multi_step[:d_y, d_y : d_y + d_u])
    starts = [(ss_y, ss_u), ms_start, (np.zeros((d_y, d_y)), ss_u)]
    if d_y == 1:
        starts += [(np.array([[g]]), ss_u) for g in np.linspace(-1.2, 1.2, 13)]
    rng = np.random.default_rng(seed)
    scale = 0.8 / np.sqrt(d_y)
    for _ in range(n_random):
        starts.append((scale * rng.standard_normal((d_y, d_y)), ss_u))
    return np.stack([s[0] for s in starts]), np.stack([s[1] for s in starts])


def intermediate_limit(
    system: LinearSystem, horizon: int, n_random_starts: int | None = None, seed: int = 0
) -> IntermediateLimit:
    """B(I) = min over the rolled-out class S of L (Prop IV.3), solved robustly.

    Every start (the SS limit, the first block row of the MS limit, zero, a grid of 13 values
    when d_y = 1, and ``n_random_starts`` random ones drawn with ``seed``, by default 0 for
    d_y = 1 and 12 otherwise) is polished by :func:`rolled_out_minimum`. For scalar outputs the
    test suite checks the result against a dense grid.
    """
    _check_horizon(horizon)
    if n_random_starts is None:
        n_random_starts = 0 if system.output_dim == 1 else 12
    starts = starting_points(
        single_step_limit(system), multi_step_limit(system, horizon), n_random_starts, seed
    )
    return rolled_out_minimum(population_gram_blocks(system, horizon), horizon, *starts)


def rolled_out_minimum(
    blocks: dict[str, np.ndarray], horizon: int, starts_y: np.ndarray, starts_u: np.ndarray
) -> IntermediateLimit:
    """The minimum over (G_y, G_u) of L(G(G_y, G_u)), L given by its Gram blocks.

    L(G) = ||(G - G_MS) Sigma_z^{1/2}||_F^2 + L(G_MS), so this is a small nonlinear
    least-squares problem; each start is polished by Levenberg-Marquardt
    (``scipy.optimize.least_squares``) and the best is returned, so the result is no worse
    than the best start (in particular than SS, when SS is among the starts).

    Parameters
    ----------
    blocks : dict with "zz", "Yz", "YY"
        Stationary per-sample Gram blocks of the H-step regression.
    horizon : int
        H.
    starts_y, starts_u : numpy.ndarray
        Starting single-step models, shapes (n_starts, d_y, d_y) and (n_starts, d_y, d_u).

    Returns
    -------
    IntermediateLimit
    """
    d_y, d_u = starts_u.shape[1:]
    target = np.linalg.solve(blocks["zz"], blocks["Yz"].T).T
    factor = np.linalg.cholesky(blocks["zz"])
    floor = float(np.trace(blocks["YY"]) - np.sum(target * blocks["Yz"]))

    def unpack(theta):
        return theta[: d_y * d_y].reshape(d_y, d_y), theta[d_y * d_y :].reshape(d_y, d_u)

    def residual(theta):
        G = rollout_predictor_numpy(*unpack(theta), horizon)
        return ((G - target) @ factor).ravel()

    best = None
    for G_y0, G_u0 in zip(starts_y, starts_u, strict=True):
        theta0 = np.concatenate([G_y0.ravel(), G_u0.ravel()])
        with np.errstate(over="ignore", invalid="ignore"):
            result = scipy.optimize.least_squares(residual, theta0, method="lm", xtol=1e-14)
        value = floor + 2 * result.cost
        if np.isfinite(value) and (best is None or value < best[0]):
            best = (value, result)
    theta, value, gradient_norm = _newton_polish(best[1].x, blocks, target, horizon, d_y, d_u)
    G_y, G_u = unpack(theta)
    converged = bool(gradient_norm <= POPULATION_GRADIENT_TOLERANCE * max(1.0, value))
    return IntermediateLimit(G_y, G_u, float(value), converged, starts_y.shape[0])


POPULATION_GRADIENT_TOLERANCE = 1e-9
"""A population minimum counts as converged when ||grad L|| <= this times max(1, L): the
gradient's rounding floor is about 1e-16 L times the conditioning of the rollout (< 1e6 here)."""


def _rollout_derivatives(theta, horizon, d_y, d_u):
    """G(theta) and d G / d theta_j for every j, exact to rounding by the complex step."""
    step = 1e-30
    p = theta.size
    directions = theta[None, :] + 1j * step * np.eye(p)
    G = None
    derivatives = []
    for direction in directions:
        G_y, G_u = (
            direction[: d_y * d_y].reshape(d_y, d_y),
            direction[d_y * d_y :].reshape(d_y, d_u),
        )
        rolled = rollout_predictor_numpy(G_y, G_u, horizon)
        G = rolled.real
        derivatives.append(rolled.imag / step)
    return G, np.stack(derivatives)


def _newton_polish(theta, blocks, target, horizon, d_y, d_u, max_iterations=30):
    """Newton's method with the exact Hessian on L(G(theta)), from a Levenberg-Marquardt point.

    L = tr S_YY - 2 tr(G S_zY) + tr(G S_zz G^T) = L(G_MS) + tr((G - G_MS) S_zz (G - G_MS)^T).
    Gradient and Gauss-Newton part from complex-step derivatives of the rollout; the
    second-order part from central differences of those derivatives. Steps are halved until
    the loss does not increase beyond rounding.

    Returns
    -------
    (theta, L(theta), ||grad L(theta)||)
    """
    second = blocks["zz"]
    floor = float(np.trace(blocks["YY"]) - np.sum(target * blocks["Yz"]))

    def evaluate(theta):
        G, dG = _rollout_derivatives(theta, horizon, d_y, d_u)
        weighted = (G - target) @ second
        value = floor + float(np.sum(weighted * (G - target)))
        gradient = 2 * np.einsum("ab,jab->j", weighted, dG)
        return value, gradient, G, dG, weighted

    value, gradient, G, dG, weighted = evaluate(theta)
    for _ in range(max_iterations):
        if np.linalg.norm(gradient) <= 0.1 * POPULATION_GRADIENT_TOLERANCE * max(1.0, value):
            break
        gauss_newton = 2 * np.einsum("iab,bc,jac->ij", dG, second, dG)
        curvature = np.zeros_like(gauss_newton)
        for i in range(theta.size):
            h = 1e-5 * max(1.0, abs(theta[i]))
            up, down = theta.copy(), theta.copy()
            up[i] += h
            down[i] -= h
            d2 = (
                _rollout_derivatives(up, horizon, d_y, d_u)[1]
                - _rollout_derivatives(down, horizon, d_y, d_u)[1]
            ) / (2 * h)
            curvature[i] = 2 * np.einsum("ab,jab->j", weighted, d2)
        hessian = gauss_newton + (curvature + curvature.T) / 2
        try:
            step = -np.linalg.solve(hessian, gradient)
        except np.linalg.LinAlgError:
            break
        for _ in range(30):
            candidate = evaluate(theta + step)
            if candidate[0] <= value + 1e-14 * abs(value):
                break
            step = step / 2
        else:
            break
        theta = theta + step
        value, gradient, G, dG, weighted = candidate
    return theta, value, float(np.linalg.norm(gradient))


def irreducible_errors(system: LinearSystem, horizon: int) -> dict[str, float]:
    """{"SS": B(SS), "I": B(I), "MS": B(MS)}, each lim_N E L(Ĝ_N) (direct route)."""
    return {
        "SS": single_step_bias(system, horizon),
        "I": intermediate_limit(system, horizon).bias,
        "MS": multi_step_bias(system, horizon),
    }


def paper_single_step_coefficient(system: LinearSystem) -> np.ndarray:
    """C A Sigma_x̂ C^T Sigma_y^{-1}, Prop IV.2's single-step limit *as the paper writes it*."""
    form = innovations_form(system)
    sigma_y = output_covariance(system)
    return system.C @ system.A @ form.predictor_covariance @ system.C.T @ np.linalg.inv(sigma_y)


def multi_step_bias_paper(system: LinearSystem, horizon: int) -> float:
    """Prop IV.1 as written.

    tr(Phi (Sigma_x̂ - Sigma_x̂ C^T Sigma_y^{-1} C Sigma_x̂) Phi^T) + ||Gamma_e||_F^2.
    """
    _check_horizon(horizon)
    phi, _, gamma_e = innovations_matrices(system, horizon)
    sigma = innovations_form(system).predictor_covariance
    sigma_y_inv = np.linalg.inv(output_covariance(system))
    conditional = sigma - sigma @ system.C.T @ sigma_y_inv @ system.C @ sigma
    return float(np.trace(phi @ conditional @ phi.T) + np.sum(gamma_e**2))


def single_step_bias_paper(system: LinearSystem, horizon: int) -> float:
    """Prop IV.2 as written, with G̃ = [M; M^2; ...; M^H], M = C A Sigma_x̂ C^T Sigma_y^{-1}."""
    _check_horizon(horizon)
    coefficient = paper_single_step_coefficient(system)
    powers = [np.linalg.matrix_power(coefficient, k) for k in range(1, horizon + 1)]
    return innovations_loss(np.vstack(powers), system, horizon)


def irreducible_errors_by_horizon(
    system: LinearSystem, max_horizon: int, include_paper: bool = False
) -> dict[str, np.ndarray]:
    """B(SS), B(I), B(MS) for every H = 1..max_horizon, as arrays.

    With ``include_paper`` (B = 0 only) also "SS (paper)", Prop IV.2 as written.
    """
    _check_horizon(max_horizon)
    horizons = range(1, max_horizon + 1)
    rows = [irreducible_errors(system, horizon) for horizon in horizons]
    table = {name: np.array([row[name] for row in rows]) for name in ESTIMATORS}
    if include_paper:
        table["SS (paper)"] = np.array([single_step_bias_paper(system, h) for h in horizons])
    return table
