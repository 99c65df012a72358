"""Population limits (N -> infinity) of the three estimators, from stationary Gram matrices.

Each estimator converges to the minimiser of its own population criterion:

* SS: the population single-step least-squares model (G_y, G_u) = E[y_{t+1} z_t^T] E[z_t z_t^T]^{-1}
  (z_t = [y_t; u_t]), rolled out to H steps;
* MS: the population H-step least-squares predictor G_MS = E[Y_t z_t^T] E[z_t z_t^T]^{-1};
* I: the minimiser of the population multi-step loss over the rolled-out class
  {G(G_y, G_u)}, a small non-convex problem solved by multi-start Levenberg-Marquardt and a
  Newton polish with the exact Hessian (:func:`rolled_out_minimum`).

Everything here needs only the Gram matrices of the two regressions (H = 1 and H), so the
same code serves the linear systems of Sections III-V (``moments.population_grams``) and the
Koopman-lifted system of Section VI (``koopman.population_grams``). The population loss of a
predictor is then :func:`msbook.models.loss.loss_from_grams`, and the losses of the three
limits are the biases B(X) of Section IV (``PopulationLimits.losses``).

Where the paper gives a formula for a bias (Props IV.1-IV.2, B = 0), this module also computes
it as the paper writes it (``multi_step_bias_paper``, ``single_step_bias_paper``), so that the
two routes can be compared.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from msbook.models.grams import RegressionGrams, per_sample
from msbook.models.kalman import innovations_form, innovations_matrices
from msbook.models.loss import innovations_loss, loss_from_grams
from msbook.models.moments import population_grams, stationary_state_covariance
from msbook.models.predictors import ESTIMATORS
from msbook.models.rollout import rollout_derivatives, rollout_predictor_numpy
from msbook.models.seeds import random_generator
from msbook.models.systems import LinearSystem, check_horizon, spectral_radius

__all__ = [
    "ESTIMATORS",
    "IntermediateLimit",
    "PopulationLimits",
    "biases_by_horizon",
    "least_squares_limit",
    "multi_start_levenberg_marquardt",
    "multi_step_bias_paper",
    "output_covariance",
    "paper_single_step_coefficient",
    "population_limits",
    "rolled_out_minimum",
    "single_step_bias_paper",
    "single_step_limit",
    "single_step_spectral_radius",
    "starting_points",
    "system_limits",
]


def least_squares_limit(grams: RegressionGrams) -> np.ndarray:
    """S_Yz S_zz^{-1} (NumPy): the least-squares predictor of the regression the Grams describe.

    The one least-squares solve of the closed forms; ``estimators.least_squares`` is its
    batched JAX twin for the fits.
    """
    return np.linalg.solve(np.asarray(grams.zz), np.asarray(grams.Yz).T).T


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
        Seed of the random starts (through :func:`msbook.models.seeds.random_generator`, so
        that ``MSBOOK_SEED_SHIFT`` shifts it).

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
    rng = random_generator(seed)
    scale = 0.8 / np.sqrt(d_y)
    for _ in range(n_random):
        starts.append((scale * rng.standard_normal((d_y, d_y)), ss_u))
    return np.stack([s[0] for s in starts]), np.stack([s[1] for s in starts])


def rolled_out_minimum(
    grams: RegressionGrams, horizon: int, starts_y: np.ndarray, starts_u: np.ndarray
) -> IntermediateLimit:
    """The minimum over (G_y, G_u) of L(G(G_y, G_u)), L given by its Gram matrices.

    L(G) = ||(G - G_MS) Sigma_z^{1/2}||_F^2 + L(G_MS), so this is a small nonlinear
    least-squares problem. Every start is descended by Levenberg-Marquardt, all at once, with
    the exact Jacobian (:func:`multi_start_levenberg_marquardt`); the best end point is
    polished by Newton's method (:func:`_newton_polish`) and returned, so the result is no
    worse than the best start (in particular than SS, when SS is among the starts).

    Parameters
    ----------
    grams : RegressionGrams
        Gram matrices of the H-step regression (population ones have count = 1); the loss is
        per sample, (tr S_YY - 2 tr(G S_zY) + tr(G S_zz G^T)) / count.
    horizon : int
        H.
    starts_y, starts_u : numpy.ndarray
        Starting single-step models, shapes (n_starts, d_y, d_y) and (n_starts, d_y, d_u).

    Returns
    -------
    IntermediateLimit
    """
    d_y, d_u = starts_u.shape[1:]
    blocks = per_sample(grams)
    target = least_squares_limit(grams)
    factor = np.linalg.cholesky(blocks.zz)
    floor = float(np.trace(blocks.YY) - np.sum(target * blocks.Yz))
    thetas = np.concatenate([starts_y, starts_u], axis=2).reshape(starts_y.shape[0], -1)

    def residuals(thetas):  # thetas (S, p): row-major vecs of [G_y, G_u]
        G, dG = rollout_derivatives(thetas.reshape(-1, d_y, d_y + d_u), horizon, order=1)
        r = ((G - target) @ factor).reshape(thetas.shape[0], -1)
        return r, np.swapaxes((dG @ factor).reshape(*thetas.shape, -1), 1, 2)

    thetas, costs = multi_start_levenberg_marquardt(residuals, thetas)
    values = floor + 2 * costs
    if not np.isfinite(values).any():
        raise ValueError("no start gives a finite multi-step loss")
    best = int(np.argmin(values))
    theta, value, gradient_norm = _newton_polish(thetas[best], blocks, target, horizon, d_y, d_u)
    model = theta.reshape(d_y, d_y + d_u)
    G_y, G_u = model[:, :d_y], model[:, d_y:]
    converged = bool(gradient_norm <= POPULATION_GRADIENT_TOLERANCE * max(1.0, value))
    return IntermediateLimit(G_y, G_u, float(value), converged, starts_y.shape[0])


LM_MAX_ITERATIONS = 200
"""Levenberg-Marquardt iterations per start, at most: the starts land in their basins within a
few dozen; :func:`_newton_polish` then converges quadratically from the best of them."""
LM_INITIAL_DAMPING = 1e-3
"""Initial damping relative to the largest diagonal entry of J^T J (Marquardt's usual 1e-3)."""
LM_RELATIVE_DECREASE = 1e-14
"""A start stops once its step lowers its cost, or would by the linear model, by less than this
fraction of it: about a hundred times the rounding of the cost, so further steps could only move
it by rounding."""


def multi_start_levenberg_marquardt(
    residuals: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    thetas: np.ndarray,
    max_iterations: int = LM_MAX_ITERATIONS,
) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-Marquardt on every start at once: min over theta of ||r(theta)||^2 / 2.

    Each start has its own damping lambda: the step solves (J^T J + lambda I) delta = -J^T r,
    is accepted (lambda / 3) when it lowers the cost and rejected (lambda * 4) otherwise,
    including when it gives a non-finite residual. A start stops when its step lowers the cost,
    or would by the linear model J delta + r, by less than ``LM_RELATIVE_DECREASE`` of it, or
    when lambda exceeds 1e16 times its initial value (no step lowers the cost).

    Parameters
    ----------
    residuals : callable
        thetas (S, p) -> (r, J): residuals (S, m) and their Jacobians (S, m, p).
    thetas : numpy.ndarray, shape (S, p)
        The starts.
    max_iterations : int
        Steps per start, at most.

    Returns
    -------
    (thetas, costs), shapes (S, p) and (S,): each start's end point and ||r||^2 / 2 there
    (inf where the start itself gives a non-finite residual).
    """
    thetas = np.array(thetas, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        r, J = residuals(thetas)
        costs = 0.5 * np.sum(r**2, axis=1)
        finite = np.isfinite(costs)
        costs = np.where(finite, costs, np.inf)
        normal = np.einsum("smp,smq->spq", J, J)
        scale = np.max(np.diagonal(normal, axis1=1, axis2=2), axis=1)
        scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
        damping = LM_INITIAL_DAMPING * scale
        active = finite.copy()
        identity = np.eye(thetas.shape[1])
        for _ in range(max_iterations):
            if not active.any():
                break
            # the residuals are evaluated at the active starts only: each start's step is its
            # own, so the starts that stopped cost nothing
            moving = np.flatnonzero(active)
            gradient = np.einsum("smp,sm->sp", J[moving], r[moving])
            system = normal[moving] + damping[moving, None, None] * identity
            step = -np.linalg.solve(system, gradient[..., None])[..., 0]
            candidates = thetas[moving] + step
            r_new, J_new = residuals(candidates)
            new_costs = 0.5 * np.sum(r_new**2, axis=1)
            old_costs = costs[moving]
            better = np.isfinite(new_costs) & (new_costs < old_costs)
            # the decrease the linear model predicts; below rounding, no step can do better
            predicted = -np.einsum("sp,sp->s", gradient, step) - 0.5 * np.einsum(
                "sp,spq,sq->s", step, normal[moving], step
            )
            small = (better & (old_costs - new_costs <= LM_RELATIVE_DECREASE * old_costs)) | (
                predicted <= LM_RELATIVE_DECREASE * old_costs
            )
            taken = moving[better]
            thetas[taken], costs[taken] = candidates[better], new_costs[better]
            r[taken], J[taken] = r_new[better], J_new[better]
            normal[taken] = np.einsum("smp,smq->spq", J[taken], J[taken])
            accepted = np.zeros_like(active)
            accepted[taken] = True
            damping = np.where(accepted, damping / 3, np.where(active, damping * 4, damping))
            active[moving[small]] = False
            active &= damping <= 1e16 * LM_INITIAL_DAMPING * scale
    return thetas, costs


POPULATION_GRADIENT_TOLERANCE = 1e-9
"""A population minimum counts as converged when ||grad L|| <= this times max(1, L): the
gradient's rounding floor is about 1e-16 L times the conditioning of the rollout (< 1e6 here)."""


def _newton_polish(theta, blocks, target, horizon, d_y, d_u, max_iterations=30):
    """Newton's method with the exact Hessian on L(G(theta)), from a Levenberg-Marquardt point.

    L = tr S_YY - 2 tr(G S_zY) + tr(G S_zz G^T) = L(G_MS) + tr((G - G_MS) S_zz (G - G_MS)^T).
    Gradient, Gauss-Newton part and second-order part from the exact first and second
    derivatives of the rollout (:func:`msbook.models.rollout.rollout_derivatives`, theta the
    row-major vec of [G_y, G_u]). Steps are halved until
    the loss does not increase beyond rounding.

    Returns
    -------
    (theta, L(theta), ||grad L(theta)||)
    """
    second = blocks.zz
    floor = float(np.trace(blocks.YY) - np.sum(target * blocks.Yz))

    def evaluate(theta):
        G, dG, ddG = rollout_derivatives(theta.reshape(d_y, d_y + d_u), horizon)
        weighted = (G - target) @ second
        value = floor + float(np.sum(weighted * (G - target)))
        gradient = 2 * np.einsum("ab,jab->j", weighted, dG)
        return value, gradient, dG, ddG, weighted

    value, gradient, dG, ddG, weighted = evaluate(theta)
    for _ in range(max_iterations):
        if np.linalg.norm(gradient) <= 0.1 * POPULATION_GRADIENT_TOLERANCE * max(1.0, value):
            break
        gauss_newton = 2 * np.einsum("iab,bc,jac->ij", dG, second, dG)
        hessian = gauss_newton + 2 * np.einsum("ab,ijab->ij", weighted, ddG)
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
        value, gradient, dG, ddG, weighted = candidate
    return theta, value, float(np.linalg.norm(gradient))


@dataclass(frozen=True)
class PopulationLimits:
    """The N -> infinity limits of SS, I and MS for one system and horizon.

    Attributes
    ----------
    horizon : int
        H.
    single_step : (numpy.ndarray, numpy.ndarray)
        (G_y, G_u), the population single-step model.
    intermediate : IntermediateLimit
        The population minimiser over the rolled-out class, with its convergence flag.
    multi_step : numpy.ndarray
        G_MS, shape (H d_y, d_y + H d_u).
    multi_grams : RegressionGrams
        The H-step Gram matrices the limits were computed from (count = 1: per sample).
    """

    horizon: int
    single_step: tuple[np.ndarray, np.ndarray]
    intermediate: IntermediateLimit
    multi_step: np.ndarray
    multi_grams: RegressionGrams

    @property
    def predictors(self) -> dict[str, np.ndarray]:
        """The H-step predictors {"SS", "I", "MS"}: G(G_y, G_u), G(I), G_MS."""
        return {
            "SS": rollout_predictor_numpy(*self.single_step, self.horizon),
            "I": rollout_predictor_numpy(
                self.intermediate.G_y, self.intermediate.G_u, self.horizon
            ),
            "MS": self.multi_step,
        }

    @property
    def converged(self) -> dict[str, bool]:
        """SS and MS are closed forms; I converged when its gradient met the tolerance."""
        return {"SS": True, "I": self.intermediate.converged, "MS": True}

    @property
    def losses(self) -> dict[str, float]:
        """The population loss L of each predictor: B(SS), B(I), B(MS) (Section IV)."""
        return {
            name: float(loss_from_grams(G, self.multi_grams)) for name, G in self.predictors.items()
        }


def population_limits(
    single_grams: RegressionGrams,
    multi_grams: RegressionGrams,
    horizon: int,
    n_random_starts: int | None = None,
    seed: int = 0,
) -> PopulationLimits:
    """The limits of SS, I and MS from the population Grams of the 1-step and H-step regressions.

    I is polished from every start of :func:`starting_points` (the SS limit, the first block
    row of the MS limit, zero, a grid of 13 values when d_y = 1, and ``n_random_starts``
    random ones drawn with ``seed``: by default 0 for d_y = 1 and 12 otherwise).
    """
    check_horizon(horizon)
    coefficient = least_squares_limit(single_grams)
    d_y = coefficient.shape[0]
    single_step = (coefficient[:, :d_y], coefficient[:, d_y:])
    multi_step = least_squares_limit(multi_grams)
    if n_random_starts is None:
        n_random_starts = 0 if d_y == 1 else 12
    starts = starting_points(single_step, multi_step, n_random_starts, seed)
    intermediate = rolled_out_minimum(multi_grams, horizon, *starts)
    return PopulationLimits(horizon, single_step, intermediate, multi_step, multi_grams)


def system_limits(
    system: LinearSystem, horizon: int, n_random_starts: int | None = None, seed: int = 0
) -> PopulationLimits:
    """:func:`population_limits` of a linear system, from its stationary second moments.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H >= 1.
    n_random_starts : int, optional
        Number of random starts for I (default 0 for d_y = 1 and 12 otherwise).
    seed : int
        Seed of the random starts.

    Returns
    -------
    PopulationLimits
        The limits of SS, I and MS at H.
    """
    check_horizon(horizon)
    return population_limits(
        population_grams(system, 1),
        population_grams(system, horizon),
        horizon,
        n_random_starts,
        seed,
    )


# --- Section IV: the biases as the paper prints them, and by horizon ---------------------------


def output_covariance(system: LinearSystem) -> np.ndarray:
    """Sigma_y = C Sigma_x C^T + D_v D_v^T, the stationary covariance of y_t."""
    sigma_x = stationary_state_covariance(system)
    return system.C @ sigma_x @ system.C.T + system.Dv @ system.Dv.T


def single_step_limit(system: LinearSystem) -> tuple[np.ndarray, np.ndarray]:
    """(G_y, G_u) = lim of the single-step least-squares model (eq. (single-step LS)).

    Without inputs, G_y = E[y_{t+1} y_t^T] Sigma_y^{-1} = C A Sigma_x C^T Sigma_y^{-1}; the
    ``single_step`` of :func:`system_limits`, without the fit of I.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        G_y, shape (d_y, d_y), and G_u, shape (d_y, d_u).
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
        B(MS), equal to ``system_limits(system, horizon).losses["MS"]`` up to rounding.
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
        B(SS) as the paper writes it; it differs from the loss of the actual single-step
        limit (``system_limits(system, horizon).losses["SS"]``), since Sigma_x̂ stands where
        Sigma_x belongs.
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
    rows = [system_limits(system, horizon).losses for horizon in horizons]
    table = {name: np.array([row[name] for row in rows]) for name in ESTIMATORS}
    if include_paper:
        table["SS (paper)"] = np.array([single_step_bias_paper(system, h) for h in horizons])
    return table
