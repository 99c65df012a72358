"""Population limits (N -> infinity) of the three estimators, from stationary Gram matrices.

Each estimator converges to the minimiser of its own population criterion:

* SS: the population single-step least-squares model (G_y, G_u) = E[y_{t+1} z_t^T] E[z_t z_t^T]^{-1}
  (z_t = [y_t; u_t]), rolled out to H steps;
* MS: the population H-step least-squares predictor G_MS = E[Y_t z_t^T] E[z_t z_t^T]^{-1};
* I: the minimiser of the population multi-step loss over the rolled-out class
  {G(G_y, G_u)}, a small non-convex problem solved by the I fit's own solver
  (:mod:`msbook.models.damped_newton`, here in NumPy): Levenberg-Marquardt from many starts,
  then damped Newton steps with the exact Hessian from the best (:func:`rolled_out_minimum`).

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

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import numpy as np

from msbook.models import damped_newton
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
    "POPULATION_DESCENT_TOLERANCE",
    "POPULATION_GRADIENT_TOLERANCE",
    "POPULATION_MAX_STEPS",
    "PopulationLimits",
    "biases_by_horizon",
    "least_squares_limit",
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

    Parameters
    ----------
    grams : RegressionGrams
        Gram matrices of the regression Y_t ≈ G z_t: S_zz of shape (d_z, d_z) and S_Yz of
        shape (d_Y, d_z) (sums or per-sample means: the count cancels).

    Returns
    -------
    numpy.ndarray, shape (d_Y, d_z)
        G = S_Yz S_zz^{-1}; of the population H-step Grams, G_MS.
    """
    return np.linalg.solve(np.asarray(grams.zz), np.asarray(grams.Yz).T).T


class IntermediateLimit(NamedTuple):
    """The population intermediate predictor: argmin of L over the rolled-out class.

    Each parameter is a field of the same name.

    Parameters
    ----------
    G_y : numpy.ndarray, shape (d_y, d_y)
        The output block of the minimising single-step model.
    G_u : numpy.ndarray, shape (d_y, d_u)
        Its input block.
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
    single_step : tuple of numpy.ndarray
        (G_y, G_u), shapes (d_y, d_y) and (d_y, d_u): the population single-step model.
    multi_step : numpy.ndarray, shape (H d_y, d_y + H d_u)
        The population multi-step predictor G_MS.
    n_random : int
        Number of random starts (drawn with ``seed``).
    seed : int
        Seed of the random starts (through :func:`msbook.models.seeds.random_generator`, so
        that ``MSBOOK_SEED_SHIFT`` shifts it).

    Returns
    -------
    starts_y : numpy.ndarray, shape (n_starts, d_y, d_y)
        The G_y of every start.
    starts_u : numpy.ndarray, shape (n_starts, d_y, d_u)
        The G_u of every start.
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

    L(G) = tr((G - G_MS) Sigma_z (G - G_MS)^T) + L(G_MS), so this is the I fit's problem
    f(theta) = tr((G(theta) - T) S (G(theta) - T)^T) with T = G_MS and S = Sigma_z, solved
    by the same iteration (:mod:`msbook.models.damped_newton`, Levenberg-Marquardt-damped
    steps), in NumPy, with the exact derivatives of the rollout
    (:func:`msbook.models.rollout.rollout_derivatives`), in two stages:

    1. every start at once, with the Gauss-Newton Hessian 2 J^T Sigma_z J (positive
       semidefinite, so robust far from a minimum, and first-order derivatives only), until
       ||grad L|| <= ``POPULATION_DESCENT_TOLERANCE`` max(1, L);
    2. the best of them, with the exact Hessian (the fit's steps: quadratic convergence, as
       the residual G - G_MS does not vanish at the minimum), until ||grad L|| <=
       ``POPULATION_GRADIENT_TOLERANCE`` max(1, L) / 10.

    Both only ever lower L, so the result is no worse than the best start (in particular
    than SS, when SS is among the starts).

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
        ``converged``: whether the best end point has ||grad L|| <=
        ``POPULATION_GRADIENT_TOLERANCE`` max(1, L).
    """
    d_y, d_u = starts_u.shape[1:]
    blocks = per_sample(grams)
    target = least_squares_limit(grams)
    second = np.asarray(blocks.zz)
    floor = float(np.trace(blocks.YY) - np.sum(target * blocks.Yz))
    thetas = np.concatenate([starts_y, starts_u], axis=2).reshape(starts_y.shape[0], -1)

    def models(thetas):  # thetas (S, p): row-major vecs of [G_y, G_u]
        return thetas.reshape(-1, d_y, d_y + d_u)

    def evaluate(thetas, exact):  # L - L(G_MS), its gradient, exact or Gauss-Newton Hessian
        G, dG, *ddG = rollout_derivatives(models(thetas), horizon, order=2 if exact else 1)
        weighted = (G - target) @ second
        gradient = 2 * np.einsum("sab,sjab->sj", weighted, dG)
        hessian = 2 * np.einsum("siac,sjac->sij", dG @ second, dG)
        if exact:
            hessian = hessian + 2 * np.einsum("sab,sijab->sij", weighted, ddG[0])
        return np.sum(weighted * (G - target), axis=(1, 2)), gradient, hessian

    def stopping_norm(gradient, value):  # ||grad L|| / max(1, L)
        return np.linalg.norm(gradient, axis=-1) / np.maximum(1.0, floor + value)

    descent = damped_newton.minimise(
        partial(evaluate, exact=False),
        thetas,
        POPULATION_MAX_STEPS,
        POPULATION_DESCENT_TOLERANCE,
        stopping_norm,
    )
    values = np.where(np.isfinite(descent.value), descent.value, np.inf)
    if not np.isfinite(values).any():
        raise ValueError("no start gives a finite multi-step loss")
    best = int(np.argmin(values))
    minimum = damped_newton.minimise(
        partial(evaluate, exact=True),
        descent.theta[best : best + 1],
        POPULATION_MAX_STEPS,
        POPULATION_GRADIENT_TOLERANCE / 10,
        stopping_norm,
    )
    model = models(minimum.theta)[0]
    converged = bool(minimum.stopping_norm[0] <= POPULATION_GRADIENT_TOLERANCE)
    return IntermediateLimit(
        model[:, :d_y], model[:, d_y:], floor + float(minimum.value[0]), converged, len(thetas)
    )


POPULATION_MAX_STEPS = 200
"""Attempted steps per start and stage, at most: from the starts of :func:`starting_points` a
few dozen suffice; a start that stalls ends earlier, by ``MAX_REJECTIONS_IN_A_ROW``
(:mod:`msbook.models.damped_newton`)."""
POPULATION_DESCENT_TOLERANCE = 1e-6
"""The Gauss-Newton descent of every start stops at ||grad L|| <= this times max(1, L): each
start is then in its basin, its loss above the basin's minimum by a term quadratic in the
gradient, so the best start marks the best basin; the exact-Hessian steps from it converge
quadratically."""
POPULATION_GRADIENT_TOLERANCE = 1e-9
"""A population minimum counts as converged when ||grad L|| <= this times max(1, L): the
gradient's rounding floor is about 1e-16 L times the conditioning of the rollout (< 1e6 here).
The descent goes on to a tenth of it, where Newton's steps have converged quadratically."""


def multi_start_levenberg_marquardt(
    residuals: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    thetas: np.ndarray,
    max_iterations: int = POPULATION_MAX_STEPS,
) -> tuple[np.ndarray, np.ndarray]:
    """Deprecated: :func:`msbook.models.damped_newton.minimise_sum_of_squares`.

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
    warnings.warn(
        "msbook.theory.limits.multi_start_levenberg_marquardt is deprecated: use "
        "msbook.models.damped_newton.minimise_sum_of_squares",
        DeprecationWarning,
        stacklevel=2,
    )
    minimum = damped_newton.minimise_sum_of_squares(residuals, thetas, max_iterations)
    return minimum.theta, np.where(np.isfinite(minimum.value), minimum.value, np.inf)


@dataclass(frozen=True)
class PopulationLimits:
    """The N -> infinity limits of SS, I and MS for one system and horizon.

    Each parameter is a field of the same name. The properties ``predictors``, ``losses``
    (the biases B(SS), B(I), B(MS)) and ``converged`` are keyed "SS", "I" and "MS".

    Parameters
    ----------
    horizon : int
        H.
    single_step : tuple of numpy.ndarray
        (G_y, G_u), shapes (d_y, d_y) and (d_y, d_u): the population single-step model.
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
    random ones drawn with ``seed``) by :func:`rolled_out_minimum`.

    Parameters
    ----------
    single_grams : RegressionGrams
        Population Gram matrices of the single-step regression y_{t+1} ≈ G z_t.
    multi_grams : RegressionGrams
        Population Gram matrices of the H-step regression Y_t ≈ G z_t.
    horizon : int
        H >= 1.
    n_random_starts : int, optional
        Number of random starts for I (default 0 for d_y = 1 and 12 otherwise).
    seed : int
        Seed of the random starts.

    Returns
    -------
    PopulationLimits
        The limits of SS, I and MS at H, and their losses B(X) on ``multi_grams``.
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

    Examples
    --------
    The biases B(X) of the partially observed system of Section IV-B at H = 3, in the order
    of Prop. IV.4, B(MS) <= B(I) <= B(SS) (I is a numerical minimum: 4 digits):

    >>> import msbook as ms
    >>> limits = ms.system_limits(ms.misspecified_system(0.5), 3)
    >>> {name: round(bias, 4) for name, bias in limits.losses.items()}
    {'SS': 16.8147, 'I': 16.7802, 'MS': 16.7736}
    >>> limits.converged["I"], limits.multi_step.shape
    (True, (3, 1))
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
    """Sigma_y = C Sigma_x C^T + D_v D_v^T, the stationary covariance of y_t.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).

    Returns
    -------
    numpy.ndarray, shape (d_y, d_y)
        Sigma_y.
    """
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

    Examples
    --------
    Fully observed, G_y is A itself; partially observed, rho(G_y) stays below 1:

    >>> import msbook as ms
    >>> round(ms.single_step_spectral_radius(ms.scalar_system(0.9)), 6)
    0.9
    >>> round(ms.single_step_spectral_radius(ms.misspecified_system(0.5)), 6)
    0.748156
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

    Examples
    --------
    With Sigma_x̂ where Sigma_x belongs, M is not the population G_y (rho(G_y) = 0.748156):

    >>> import msbook as ms
    >>> M = ms.paper_single_step_coefficient(ms.misspecified_system(0.5))
    >>> M.shape, round(float(M[0, 0]), 6)
    ((1, 1), 0.452608)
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

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.misspecified_system(0.5)
    >>> round(ms.multi_step_bias_paper(system, 3), 6)
    16.773604
    >>> limits = ms.system_limits(system, 3)
    >>> bool(np.isclose(ms.multi_step_bias_paper(system, 3), limits.losses["MS"]))
    True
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

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.misspecified_system(0.5)
    >>> round(ms.single_step_bias_paper(system, 3), 6)
    20.283423
    >>> round(ms.system_limits(system, 3).losses["SS"], 6)
    16.814684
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

    Examples
    --------
    At H = 1 the three predictors coincide; from H = 2 on B(MS) < B(I) < B(SS):

    >>> import msbook as ms
    >>> biases = ms.biases_by_horizon(ms.misspecified_system(0.5), 3, include_paper=True)
    >>> {name: np.round(bias, 4).tolist() for name, bias in biases.items()}
    {'SS': [3.9791, 9.7611, 16.8147], 'I': [3.9791, 9.75, 16.7802],
     'MS': [3.9791, 9.7452, 16.7736], 'SS (paper)': [4.7686, 11.9579, 20.2834]}
    >>> later = {name: bias[1:] for name, bias in biases.items()}
    >>> bool(np.all(later["MS"] < later["I"]) and np.all(later["I"] < later["SS"]))
    True
    """
    check_horizon(max_horizon)
    horizons = range(1, max_horizon + 1)
    rows = [system_limits(system, horizon).losses for horizon in horizons]
    table = {name: np.array([row[name] for row in rows]) for name in ESTIMATORS}
    if include_paper:
        table["SS (paper)"] = np.array([single_step_bias_paper(system, h) for h in horizons])
    return table
