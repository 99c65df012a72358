"""Monte Carlo checks of the finite-N theory (:mod:`msbook.theory.finite_sample`).

The excess losses of SS, I and MS over a grid of N with the first-order control variates
<∇h_X, Σ̂ - E Σ̂> (exactly mean zero), the constants v_X extrapolated from them, the Monte
Carlo crossovers N* by the delta method, and ``msbook advise --monte-carlo``'s answer.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import numpy as np

from msbook.experiments.montecarlo import (
    checked_lengths,
    length_grid,
    mean_and_standard_error,
    over_chunks,
    scaled_limit,
    trajectory_losses,
)
from msbook.fit.estimators import ESTIMATORS
from msbook.models.grams import regression_grams
from msbook.models.simulation import Trajectories, dataset_keys, simulate_from_keys
from msbook.models.systems import LinearSystem, minimum_length
from msbook.theory.advice import finite_or_none, pair_key, reliable_length
from msbook.theory.asymptotics import noise_floor
from msbook.theory.finite_sample import (
    FiniteSampleConstants,
    cheap_expansions,
    finite_sample_constants,
    start_deficit,
)
from msbook.theory.limits import PopulationLimits, system_limits

__all__ = [
    "CLEAR_MARGIN",
    "CROSSOVER_SPAN",
    "MonteCarloCheck",
    "MonteCarloCurves",
    "control_variates",
    "crossover_grid",
    "losses_and_controls",
    "monte_carlo_advice",
    "monte_carlo_crossover",
    "monte_carlo_crossovers",
    "monte_carlo_excess_curves",
    "monte_carlo_expected_losses",
    "monte_carlo_scaled_excess",
]


def _limits_and_constants(
    system: LinearSystem,
    horizon: int,
    stationary_start: bool,
    constants: FiniteSampleConstants | None,
) -> tuple[PopulationLimits, FiniteSampleConstants]:
    """The population limits, and the constants (computed, or checked to match H and start)."""
    limits = system_limits(system, horizon)
    if constants is None:
        constants = finite_sample_constants(system, horizon, stationary_start, limits)
    if constants.stationary_start != stationary_start or constants.horizon != horizon:
        raise ValueError("constants: computed for another horizon or start than asked for")
    return limits, constants


class MonteCarloCheck(NamedTuple):
    """Monte Carlo estimate of N (E L(Ĝ^X_N) - B(X)) at one N, with its standard error.

    Attributes
    ----------
    estimate, standard_error : float
        With the first-order control variate <∇h_X, Σ̂ - E Σ̂> (exactly mean zero, E Σ̂ at
        this N in closed form) subtracted per dataset: unbiased, and far less noisy for SS,
        whose loss has an O(N^{-1/2}) fluctuation.
    raw_estimate, raw_standard_error : float
        Without the control variate.
    unconverged : int
        Fits of I that did not meet the gradient tolerance.
    """

    estimate: float
    standard_error: float
    raw_estimate: float
    raw_standard_error: float
    unconverged: int


def monte_carlo_scaled_excess(
    system: LinearSystem,
    horizon: int,
    length: int,
    n_datasets: int,
    seed: int,
    stationary_start: bool = False,
    constants: FiniteSampleConstants | None = None,
    chunk_size: int = 250,
) -> dict[str, MonteCarloCheck]:
    """N (E L(Ĝ^X_N) - B(X)) at one N by the book's Monte Carlo.

    :func:`monte_carlo_excess_curves` at the one N: the datasets of
    :func:`msbook.experiments.montecarlo.loss_curves` (``jax.random.key(seed)``, dataset i from
    the i-th split key), each one's sample second moments giving the control variate of
    :class:`MonteCarloCheck`. Well-specified systems: the losses are excess losses L - L(G*), and
    B(X) = L(G*) for every X.

    Returns
    -------
    dict of str to MonteCarloCheck
    """
    curves = monte_carlo_excess_curves(
        system,
        horizon,
        np.array([length]),
        n_datasets,
        seed,
        stationary_start=stationary_start,
        constants=constants,
        chunk_size=chunk_size,
    )
    unconverged = int(curves.unconverged[0])
    checks = {}
    for name in ESTIMATORS:
        excess = curves.losses[name][:, 0] - curves.bias[name]
        checks[name] = MonteCarloCheck(
            *_mean_and_error(length * (excess - curves.controls[name][:, 0])),
            *_mean_and_error(length * excess),
            unconverged,
        )
    return checks


def _mean_and_error(values: np.ndarray) -> tuple[float, float]:
    mean, error = mean_and_standard_error(np.ravel(values))
    return float(mean), float(error)


class MonteCarloCurves(NamedTuple):
    """Monte Carlo losses at several N, with the first-order control variates of each dataset.

    Attributes
    ----------
    lengths : numpy.ndarray, shape (G,)
        The dataset lengths N.
    losses : dict of str to numpy.ndarray, shape (n_datasets, G)
        L(Ĝ^X_N) of each dataset's fit (the excess loss L - L(G*) when well specified).
    controls : dict of str to numpy.ndarray, shape (n_datasets, G)
        <∇h_X, Σ̂ - E Σ̂> on the same dataset at the same N: exactly mean zero (E Σ̂ in
        closed form at each N), zero for MS.
    bias : dict of str to float
        B(X) (zero for every X when well specified: the losses are excess losses).
    unconverged : numpy.ndarray, shape (G,)
        Fits of I that did not meet the gradient tolerance, per N.
    """

    lengths: np.ndarray
    losses: dict[str, np.ndarray]
    controls: dict[str, np.ndarray]
    bias: dict[str, float]
    unconverged: np.ndarray

    def scaled_excess(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """N (E L(Ĝ^X_N) - B(X)) at each N, with the control variate: (estimate, SE)."""
        return mean_and_standard_error(
            self.lengths * (self.losses[name] - self.bias[name] - self.controls[name])
        )

    def extrapolated_constant(self, name: str, min_length: int) -> tuple[float, float]:
        """v_X by a per-dataset fit N (L - B - control) = v + w / N over N >= ``min_length``.

        :func:`msbook.experiments.montecarlo.scaled_limit`: the O(1/N^2) remainder of the expansion
        is fitted away instead of being read as a discrepancy. Returns (estimate, SE).
        """
        values = self.losses[name] - self.bias[name] - self.controls[name]
        return scaled_limit(self.lengths, values, min_length)

    def paired_difference(self, first: str, second: str) -> np.ndarray:
        """L(Ĝ^first_N) - L(Ĝ^second_N) per dataset and N, both control variates subtracted.

        Shape (n_datasets, G); its mean estimates E L(Ĝ^first_N) - E L(Ĝ^second_N).
        """
        return (self.losses[first] - self.controls[first]) - (
            self.losses[second] - self.controls[second]
        )


def monte_carlo_excess_curves(
    system: LinearSystem,
    horizon: int,
    lengths: np.ndarray,
    n_datasets: int,
    seed: int,
    stationary_start: bool = False,
    constants: FiniteSampleConstants | None = None,
    chunk_size: int = 250,
) -> MonteCarloCurves:
    """:func:`monte_carlo_scaled_excess` at every N of ``lengths`` (one dataset per seed key).

    Each dataset is one rollout of length max(lengths) fitted on its first N samples, as in
    :func:`msbook.experiments.montecarlo.loss_curves` (the same datasets and fits), so the curves
    of one dataset are correlated across N; paired differences between estimators share the
    dataset. Each chunk of datasets is simulated once for its losses and its control variates
    (:func:`losses_and_controls`).
    """
    lengths = checked_lengths(system, horizon, lengths, n_datasets, chunk_size)
    limits, constants = _limits_and_constants(system, horizon, stationary_start, constants)
    keys = dataset_keys(jax.random.key(seed), n_datasets)
    losses, controls, converged = over_chunks(
        keys,
        chunk_size,
        lambda chunk: losses_and_controls(
            system, chunk, lengths, horizon, stationary_start, limits
        ),
    )
    return MonteCarloCurves(
        lengths,
        losses,
        controls,
        _curve_bias(constants, system.is_well_specified),
        np.sum(~converged, axis=0),
    )


def losses_and_controls(
    system: LinearSystem,
    keys: jax.Array,
    lengths: np.ndarray,
    horizon: int,
    stationary_start: bool,
    limits: PopulationLimits,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray]:
    """One chunk's losses, control variates and I's convergence, from one rollout per key.

    Parameters
    ----------
    system : LinearSystem
        The system.
    keys : jax.Array, shape (n,)
        One key per dataset (:func:`msbook.models.simulation.dataset_keys`).
    lengths : numpy.ndarray of int, shape (G,)
        Dataset lengths N; each dataset is a rollout of length max(lengths).
    horizon : int
        H.
    stationary_start : bool
        Start each rollout from the stationary distribution instead of x_0 = 0.
    limits : PopulationLimits
        The population limits of ``system`` at H (the control variates' expansion point).

    Returns
    -------
    (losses, controls, converged)
        :func:`msbook.experiments.montecarlo.trajectory_losses`'s values and convergence flags,
        and :func:`control_variates` on the same rollouts, each of shape (n, G).
    """
    trajectories = simulate_from_keys(system, keys, int(lengths.max()), stationary_start)
    losses, converged, _ = trajectory_losses(system, trajectories, lengths, horizon)
    controls = control_variates(system, horizon, lengths, trajectories, stationary_start, limits)
    return losses, controls, converged


def _curve_bias(constants: FiniteSampleConstants, well_specified: bool) -> dict[str, float]:
    """B(X) as the curves subtract it: zero when the losses are excess losses."""
    return dict.fromkeys(ESTIMATORS, 0.0) if well_specified else dict(constants.bias)


def control_variates(
    system: LinearSystem,
    horizon: int,
    lengths: np.ndarray,
    data: Trajectories,
    stationary_start: bool,
    limits: PopulationLimits,
) -> dict[str, np.ndarray]:
    """<∇h_X, Σ̂ - E Σ̂> of each rollout of ``data`` at each N (zero for MS), shape (n, G).

    E Σ̂ at each N in closed form (:func:`start_deficit`, for rollouts of ``system`` started
    as ``stationary_start`` says), so each control is exactly mean zero; it removes the
    O(N^{-1/2}) fluctuation of the loss of SS and of I.
    """
    controls = {"MS": np.zeros((data.outputs.shape[0], lengths.size))}
    for name, expansion in cheap_expansions(system, horizon, limits).items():
        gram_horizon = expansion.horizon
        grams = regression_grams(data.outputs, data.inputs, gram_horizon, lengths)
        counts = (lengths - gram_horizon).astype(float)[:, None, None]
        zz, Yz, YY = (np.asarray(g) / counts for g in grams[:3])
        sample = np.block([[zz, np.swapaxes(Yz, -1, -2)], [Yz, YY]])
        expected = np.stack(
            [
                expansion.moments
                - start_deficit(system, gram_horizon, int(count), stationary_start) / count
                for count in lengths - gram_horizon
            ]
        )
        controls[name] = np.einsum("ab,igab->ig", expansion.gradient, sample - expected)
    return controls


def monte_carlo_crossover(
    differences: np.ndarray, lengths: np.ndarray, window: float = 1.6
) -> tuple[float, float]:
    """The N at which E[d(N)] changes sign, from per-dataset paired differences d_i(N).

    The sign change of the mean curve (the last one on the grid) is bracketed by two
    lengths; over the lengths within a factor ``window`` of that bracket each dataset's
    curve is fitted by b_i + c_i / N (the form of the expansion), and the root
    N̂ = -mean(c) / mean(b) gets its standard error by the delta method from the
    covariance of (b_i, c_i) over the independent datasets.

    Parameters
    ----------
    differences : numpy.ndarray, shape (n_datasets, G)
        L(Ĝ^X_N) - L(Ĝ^Y_N) per dataset (e.g.
        :meth:`msbook.theory.finite_sample.MonteCarloCurves.paired_difference`).
    lengths : numpy.ndarray, shape (G,)
        The lengths N, increasing.
    window : float
        The fit uses the lengths within this factor of the bracketing pair.

    Returns
    -------
    (estimate, standard_error)
        NaN, NaN if the mean curve does not change sign on the grid.
    """
    lengths = np.asarray(lengths, dtype=float)
    mean = differences.mean(axis=0)
    changes = np.flatnonzero(np.sign(mean[:-1]) != np.sign(mean[1:]))
    if changes.size == 0:
        return math.nan, math.nan
    low, high = lengths[changes[-1]], lengths[changes[-1] + 1]
    use = (lengths >= low / window) & (lengths <= high * window)
    if use.sum() < 3:
        raise ValueError("need at least 3 lengths near the sign change; refine the grid")
    design = np.column_stack([np.ones(use.sum()), 1.0 / lengths[use]])
    coefficients = differences[:, use] @ np.linalg.pinv(design).T  # (n, 2): b_i, c_i
    b, c = coefficients.mean(axis=0)
    covariance = np.cov(coefficients, rowvar=False) / coefficients.shape[0]
    root = -c / b
    gradient = np.array([c / b**2, -1.0 / b])
    return float(root), float(np.sqrt(gradient @ covariance @ gradient))


def monte_carlo_crossovers(
    curves: MonteCarloCurves, constants: FiniteSampleConstants, window: float = 1.6
) -> dict[str, tuple[float, float, float]]:
    """{pair_key(X, Y): (N* of the theory, Monte Carlo root, its SE)} for each crossing pair.

    The roots come from :func:`monte_carlo_crossover` on the controlled paired differences
    (:meth:`msbook.theory.finite_sample.MonteCarloCurves.paired_difference`).
    """
    return {
        pair_key(first, second): (
            float(star),
            *monte_carlo_crossover(curves.paired_difference(first, second), curves.lengths, window),
        )
        for (first, second), star in constants.crossovers().items()
    }


CROSSOVER_SPAN = (0.6, 2.2)
"""The lengths of a crossover Monte Carlo run from this fraction of the smallest theory N* to
this multiple of the largest: the 1/N theory's roots come early (by a factor for I -> MS
below the reliable length), and :func:`monte_carlo_crossover` fits the lengths within a
factor 1.6 of the bracketing pair. The grid also reaches twice the reliable length, so that
the run measures the expansion from the reliable length on."""


def crossover_grid(
    system: LinearSystem, horizon: int, constants: FiniteSampleConstants, points: int
) -> np.ndarray:
    """About ``points`` geometric lengths around the theory's N* of ``constants``.

    The grid reaches at least twice :func:`reliable_length`.
    """
    stars = list(constants.crossovers().values())
    if not stars:
        raise ValueError("no pair of predictors crosses: nothing to measure")
    low = max(minimum_length(system, horizon), int(CROSSOVER_SPAN[0] * min(stars)))
    high = max(int(math.ceil(CROSSOVER_SPAN[1] * max(stars))), 2 * reliable_length(system, horizon))
    return length_grid(low, high, points)


CLEAR_MARGIN = 3.0
"""A Monte Carlo winner is "clear" when it is ahead of each other predictor by more than this
many standard errors of the paired difference."""


def monte_carlo_expected_losses(
    curves, system: LinearSystem, horizon: int
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """E L(Ĝ^X_N) at every N of ``curves`` with its standard error: {X: (means, SEs)}.

    The loss itself, not the excess: each dataset's loss less its first-order control variate
    (:class:`msbook.theory.finite_sample.MonteCarloCurves`), plus the noise floor when well
    specified (where the curves hold excess losses).
    """
    floor = noise_floor(system, horizon) if system.is_well_specified else 0.0
    expected: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name in ESTIMATORS:
        mean, error = mean_and_standard_error(curves.losses[name] - curves.controls[name] + floor)
        expected[name] = (np.asarray(mean), np.asarray(error))
    return expected


def monte_carlo_advice(
    system: LinearSystem,
    horizon: int,
    length: int,
    n_datasets: int,
    seed: int = 0,
    stationary_start: bool = False,
    points: int = 24,
) -> dict:
    """The finite-N answer by simulation: E L at N and the crossovers, with standard errors.

    The book's engine (:func:`msbook.theory.finite_sample.monte_carlo_excess_curves`: SS, I and MS
    fitted on ``n_datasets`` simulated rollouts, each scored with its exact loss, the
    first-order control variates subtracted) at the user's N and on the grid
    :func:`crossover_grid` around each theory N*; each crossover by
    :func:`monte_carlo_crossover`. The 1/N theory's crossovers come early, so this is the
    answer to trust where a crossover matters; the theory stays the fast first answer.

    Returns
    -------
    dict
        JSON-ready: "datasets", "seed", "expected_loss" {X: {"mean", "standard_error"}} at N
        (the loss itself, not the excess), "best", "best_is_clear" (ahead of each other
        predictor by more than ``CLEAR_MARGIN`` paired standard errors), "crossover_N"
        {pair: {"theory", "monte_carlo", "standard_error"}} (null where the Monte Carlo
        finds no sign change on the grid) and "unconverged_I_fits".
    """
    if n_datasets < 2:
        raise ValueError(f"--monte-carlo needs at least 2 datasets, got {n_datasets}")
    smallest = minimum_length(system, horizon)
    if length < smallest:
        raise ValueError(f"N must be an integer >= {smallest} for H = {horizon}, got {length}")
    constants = finite_sample_constants(system, horizon, stationary_start)
    lengths = np.array([length])
    if constants.crossovers():
        lengths = np.union1d(crossover_grid(system, horizon, constants, points), lengths)
    curves = monte_carlo_excess_curves(
        system, horizon, lengths, n_datasets, seed, stationary_start, constants
    )
    at = int(np.flatnonzero(curves.lengths == length)[0])
    expected = {
        name: {"mean": float(means[at]), "standard_error": float(errors[at])}
        for name, (means, errors) in monte_carlo_expected_losses(curves, system, horizon).items()
    }
    best = min(ESTIMATORS, key=lambda name: expected[name]["mean"])
    clear = True
    for other in ESTIMATORS:
        if other != best:
            mean, error = mean_and_standard_error(curves.paired_difference(best, other)[:, at])
            clear = clear and bool(mean < -CLEAR_MARGIN * error)
    crossovers = {}
    for (first, second), star in constants.crossovers().items():
        try:
            estimate, error = monte_carlo_crossover(
                curves.paired_difference(first, second), curves.lengths
            )
        except ValueError:  # too few lengths near the sign change on this grid
            estimate = error = math.nan
        crossovers[pair_key(first, second)] = {
            "theory": float(star),
            "monte_carlo": finite_or_none(estimate),
            "standard_error": finite_or_none(error),
        }
    return {
        "datasets": n_datasets,
        "seed": seed,
        "expected_loss": expected,
        "best": best,
        "best_is_clear": clear,
        "crossover_N": crossovers,
        "unconverged_I_fits": int(np.sum(curves.unconverged)),
    }
