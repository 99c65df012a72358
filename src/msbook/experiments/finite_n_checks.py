"""Monte Carlo checks of the finite-N theory (:mod:`msbook.theory.finite_sample`).

The excess losses of SS, I and MS over a grid of N with the first-order control variates
<∇h_X, Σ̂ - E Σ̂> (exactly mean zero), the constants v_X extrapolated from them, the Monte
Carlo crossovers N* by the delta method with their accuracy measured on simulated curves of
known root, and ``msbook advise --monte-carlo``'s answer.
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
from msbook.models.grams import regression_grams
from msbook.models.predictors import ESTIMATORS
from msbook.models.seeds import random_generator
from msbook.models.simulation import Trajectories, dataset_keys, simulate_from_keys
from msbook.models.systems import LinearSystem, minimum_length, misspecified_system
from msbook.theory.advice import finite_or_none, pair_key, reliable_length
from msbook.theory.asymptotics import noise_floor
from msbook.theory.estimated_mean import check_mean
from msbook.theory.finite_sample import (
    FiniteSampleConstants,
    cheap_expansions,
    finite_sample_constants,
    start_deficit,
)
from msbook.theory.limits import PopulationLimits, system_limits

__all__ = [
    "CLEAR_MARGIN",
    "CORRELATION_EXPONENT",
    "CROSSOVER_DEGREE",
    "CROSSOVER_SPAN",
    "KnownRootCurve",
    "MonteCarloCheck",
    "MonteCarloCurves",
    "SimulatedRoots",
    "control_variates",
    "crossover_grid",
    "is_clear",
    "known_root_curves",
    "losses_and_controls",
    "monte_carlo_advice",
    "monte_carlo_crossover",
    "monte_carlo_crossovers",
    "monte_carlo_excess_curves",
    "monte_carlo_expected_losses",
    "monte_carlo_scaled_excess",
    "simulated_crossover_check",
]


def _limits_and_constants(
    system: LinearSystem,
    horizon: int,
    stationary_start: bool,
    constants: FiniteSampleConstants | None,
    mean: str = "known",
) -> tuple[PopulationLimits, FiniteSampleConstants]:
    """The population limits, and the constants (computed, or checked to match H, start, mean)."""
    limits = system_limits(system, horizon)
    if constants is None:
        constants = finite_sample_constants(system, horizon, stationary_start, limits, mean)
    if (
        constants.stationary_start != stationary_start
        or constants.horizon != horizon
        or constants.mean != mean
    ):
        raise ValueError("constants: computed for another horizon, start or mean than asked for")
    return limits, constants


class MonteCarloCheck(NamedTuple):
    """Monte Carlo estimate of N (E L(Ĝ^X_N) - B(X)) at one N, with its standard error.

    Parameters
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
    mean: str = "known",
) -> dict[str, MonteCarloCheck]:
    """N (E L(Ĝ^X_N) - B(X)) at one N by the book's Monte Carlo.

    :func:`monte_carlo_excess_curves` at the one N: the datasets of
    :func:`msbook.experiments.montecarlo.loss_curves` (``jax.random.key(seed)``, dataset i from
    the i-th split key), each one's sample second moments giving the control variate of
    :class:`MonteCarloCheck`. Well-specified systems: the losses are excess losses L - L(G*), and
    B(X) = L(G*) for every X.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1).
    horizon : int
        H.
    length : int
        N.
    n_datasets : int
        Number of simulated rollouts.
    seed : int
        Seed of ``jax.random.key``.
    stationary_start : bool
        Rollouts from the stationary distribution instead of x_0 = 0.
    constants : FiniteSampleConstants, optional
        The theory's constants, if already computed.
    chunk_size : int
        Datasets per compiled call.
    mean : {"known", "estimated"}
        As :func:`monte_carlo_excess_curves`.

    Returns
    -------
    dict of str to MonteCarloCheck
        N (E L(Ĝ^X_N) - B(X)) with and without the control variate, keyed "SS", "I", "MS".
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
        mean=mean,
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

    Parameters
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
    mean : str
        "known" or "estimated" (each window centred by its own means; the losses then include
        the forecast's offset term, :func:`msbook.experiments.montecarlo.trajectory_losses`).
    """

    lengths: np.ndarray
    losses: dict[str, np.ndarray]
    controls: dict[str, np.ndarray]
    bias: dict[str, float]
    unconverged: np.ndarray
    mean: str = "known"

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
    mean: str = "known",
    progress: bool = False,
) -> MonteCarloCurves:
    """:func:`monte_carlo_scaled_excess` at every N of ``lengths`` (one dataset per seed key).

    Each dataset is one rollout of length max(lengths) fitted on its first N samples, as in
    :func:`msbook.experiments.montecarlo.loss_curves` (the same datasets and fits), so the curves
    of one dataset are correlated across N; paired differences between estimators share the
    dataset. Each chunk of datasets is simulated once for its losses and its control variates
    (:func:`losses_and_controls`).

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1).
    horizon : int
        H.
    lengths : numpy.ndarray
        The dataset lengths N, increasing.
    n_datasets : int
        Number of simulated rollouts.
    seed : int
        Seed of ``jax.random.key`` (dataset i from its i-th split key, at any ``chunk_size``).
    stationary_start : bool
        Rollouts from the stationary distribution instead of x_0 = 0.
    constants : FiniteSampleConstants, optional
        The theory's constants, if already computed.
    chunk_size : int
        Datasets per compiled call.
    mean : {"known", "estimated"}
        "estimated": each window is centred by its own means before the fits and each loss
        includes the forecast's exact offset term (the control variates are unchanged, still
        exactly mean zero); ``constants`` must then be of the estimated mean too.
    progress : bool
        A progress bar over the chunks (on stderr).

    Returns
    -------
    MonteCarloCurves
        Per dataset and N the losses of SS, I and MS and their first-order control variates.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.well_specified_system(0.5)
    >>> curves = ms.monte_carlo_excess_curves(system, 2, np.array([20, 30, 40]), 5, seed=0)
    >>> curves.losses["SS"].shape, curves.unconverged.tolist()
    ((5, 3), [0, 0, 0])
    >>> scaled, error = curves.scaled_excess("SS")  # N (E L - B) at each N, and its SE
    >>> scaled.shape
    (3,)
    """
    lengths = checked_lengths(system, horizon, lengths, n_datasets, chunk_size)
    mean = check_mean(mean)
    limits, constants = _limits_and_constants(system, horizon, stationary_start, constants, mean)
    keys = dataset_keys(jax.random.key(seed), n_datasets)
    losses, controls, converged = over_chunks(
        keys,
        chunk_size,
        lambda chunk: losses_and_controls(
            system, chunk, lengths, horizon, stationary_start, limits, mean
        ),
        desc="simulation",
        progress=progress,
    )
    return MonteCarloCurves(
        lengths,
        losses,
        controls,
        _curve_bias(constants, system.is_well_specified),
        np.sum(~converged, axis=0),
        mean,
    )


def losses_and_controls(
    system: LinearSystem,
    keys: jax.Array,
    lengths: np.ndarray,
    horizon: int,
    stationary_start: bool,
    limits: PopulationLimits,
    mean: str = "known",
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
    mean : {"known", "estimated"}
        Passed to :func:`msbook.experiments.montecarlo.trajectory_losses` (the controls do not
        depend on it).

    Returns
    -------
    (losses, controls, converged)
        :func:`msbook.experiments.montecarlo.trajectory_losses`'s values and convergence flags,
        and :func:`control_variates` on the same rollouts, each of shape (n, G).
    """
    trajectories = simulate_from_keys(system, keys, int(lengths.max()), stationary_start)
    losses, converged, _ = trajectory_losses(
        system, trajectories, lengths, horizon, "levenberg-marquardt", mean
    )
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

    E Σ̂ at each N in closed form (:func:`msbook.theory.finite_sample.start_deficit`, for
    rollouts of ``system`` started as ``stationary_start`` says), so each control is exactly
    mean zero; it removes the O(N^{-1/2}) fluctuation of the loss of SS and of I.

    Parameters
    ----------
    system : LinearSystem
        The system that generated ``data``.
    horizon : int
        H.
    lengths : numpy.ndarray of int, shape (G,)
        Dataset lengths N.
    data : Trajectories
        The rollouts, each at least max(lengths) long.
    stationary_start : bool
        Whether the rollouts start from the stationary distribution (else x_0 = 0).
    limits : PopulationLimits
        The population limits of ``system`` at H (the expansion point).

    Returns
    -------
    dict of str to numpy.ndarray, shape (n, G)
        The control variate of "SS", "I" and "MS" per rollout and N.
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


CROSSOVER_DEGREE = 2
"""The degree in 1/N of the polynomial that :func:`monte_carlo_crossover` fits near a sign
change: b + c/N + d/N^2, the expansion with its O(1/N^2) remainder. The remainder curves the
paired differences over the fit's window: on the paper-scale crossover run's curves, at its
size, a straight line in 1/N (degree 1) puts N*(I, MS) at a = 0.75 and 0.9 late by more than
3 of its standard errors, degree 2 every root by less than half of one
(:func:`simulated_crossover_check`)."""


def monte_carlo_crossover(
    differences: np.ndarray,
    lengths: np.ndarray,
    window: float = 1.6,
    degree: int = CROSSOVER_DEGREE,
) -> tuple[float, float]:
    """The N at which E[d(N)] changes sign, from per-dataset paired differences d_i(N).

    The sign change of the mean curve (the last one on the grid) is bracketed by two lengths
    N_lo < N_hi; over the lengths within a factor ``window`` of that bracket each dataset's
    curve is fitted by the polynomial sum_k θ_{ik} x^k in x = N_c / N (N_c = sqrt(N_lo N_hi);
    degree 2: b_i + c_i / N + d_i / N^2, the expansion with its O(1/N^2) remainder), and the
    root N̂ = N_c / x̂ solves sum_k mean(θ_k) x̂^k = 0 (the real root nearest the bracket).
    Its standard error is the delta method's, from the covariance of θ_i over the
    independent datasets: ∂N̂/∂θ_k = N_c x̂^{k-2} / f'(x̂), f the fitted mean polynomial.

    Parameters
    ----------
    differences : numpy.ndarray, shape (n_datasets, G)
        L(Ĝ^X_N) - L(Ĝ^Y_N) per dataset (e.g.
        :meth:`msbook.theory.finite_sample.MonteCarloCurves.paired_difference`).
    lengths : numpy.ndarray, shape (G,)
        The lengths N, increasing.
    window : float
        The fit uses the lengths within this factor of the bracketing pair.
    degree : int
        The degree of the polynomial in 1/N (1: b + c/N).

    Returns
    -------
    (estimate, standard_error)
        NaN, NaN if the mean curve does not change sign on the grid, or if the fitted
        polynomial has no positive real root.

    Raises
    ------
    ValueError
        If fewer than ``degree + 2`` lengths lie in the window.
    """
    lengths = np.asarray(lengths, dtype=float)
    mean = differences.mean(axis=0)
    changes = np.flatnonzero(np.sign(mean[:-1]) != np.sign(mean[1:]))
    if changes.size == 0:
        return math.nan, math.nan
    low, high = lengths[changes[-1]], lengths[changes[-1] + 1]
    use = (lengths >= low / window) & (lengths <= high * window)
    if use.sum() < degree + 2:
        raise ValueError(
            f"need at least {degree + 2} lengths near the sign change; refine the grid"
        )
    centre = math.sqrt(low * high)
    design = np.vander(centre / lengths[use], degree + 1, increasing=True)
    coefficients = differences[:, use] @ np.linalg.pinv(design).T  # (n, degree + 1): θ_i
    theta = coefficients.mean(axis=0)
    roots = np.roots(theta[::-1])
    roots = roots[(np.abs(roots.imag) <= 1e-12 * np.abs(roots)) & (roots.real > 0)].real
    if roots.size == 0:
        return math.nan, math.nan
    root = roots[np.argmin(np.abs(np.log(roots)))]  # x = 1 is the bracket's centre
    powers = np.arange(degree + 1)
    slope = np.sum(powers[1:] * theta[1:] * root ** (powers[1:] - 1))
    gradient = centre * root ** (powers - 2.0) / slope
    covariance = np.cov(coefficients, rowvar=False) / coefficients.shape[0]
    return float(centre / root), float(np.sqrt(gradient @ covariance @ gradient))


def monte_carlo_crossovers(
    curves: MonteCarloCurves, constants: FiniteSampleConstants, window: float = 1.6
) -> dict[str, tuple[float, float, float]]:
    """{pair_key(X, Y): (N* of the theory, Monte Carlo root, its SE)} for each crossing pair.

    The roots come from :func:`monte_carlo_crossover` on the controlled paired differences
    (:meth:`MonteCarloCurves.paired_difference`).

    Parameters
    ----------
    curves : MonteCarloCurves
        The Monte Carlo, on a grid around the crossovers.
    constants : FiniteSampleConstants
        The theory of the same system at the same H, which names the crossing pairs.
    window : float
        As :func:`monte_carlo_crossover`.

    Returns
    -------
    dict of str to (float, float, float)
        Per pair key ("I->MS", ...): the theory's N*, the Monte Carlo root and its standard
        error.
    """
    return {
        pair_key(first, second): (
            float(star),
            *monte_carlo_crossover(curves.paired_difference(first, second), curves.lengths, window),
        )
        for (first, second), star in constants.crossovers().items()
    }


CORRELATION_EXPONENT = 1.2
"""One dataset's paired difference at N and at N' > N has correlation about (N / N')^1.2
across the datasets: 1.1 to 1.25 over the nine pairs of the reduced-scale crossover run (its
per-dataset arrays), near the exponent 1 of a quadratic form in the mean of a random walk."""


class KnownRootCurve(NamedTuple):
    """A paired-difference curve with a known root, and the noise of a run's datasets.

    Parameters
    ----------
    lengths : numpy.ndarray, shape (G,)
        The run's lengths N.
    truth : numpy.ndarray, shape (G,)
        E[d(N)]: a quartic in 1/N.
    root : float
        Its root on the grid (the N* a root estimator should find).
    chi2 : float
        χ² of the run's mean curve against the quartic, with the run's covariance Σ / n
        (G - 5 degrees of freedom when the quartic describes it to within its noise).
    deviation : numpy.ndarray, shape (G,)
        The standard deviation s(N) of one dataset's d(N).
    correlation : numpy.ndarray, shape (G, G)
        The correlation of one dataset's d(N) across N, (N / N')^CORRELATION_EXPONENT.
    n_datasets : int
        The run's datasets n.
    """

    lengths: np.ndarray
    truth: np.ndarray
    root: float
    chi2: float
    deviation: np.ndarray
    correlation: np.ndarray
    n_datasets: int


def known_root_curves(
    crossover_summary: dict, finite_n_summary: dict
) -> dict[tuple[str, str], KnownRootCurve]:
    """The crossovers of a crossover run as curves with known roots, with the run's noise.

    Per system a and crossing pair X -> Y of the ``msbook reproduce crossovers`` summary, on
    its lengths: the run's mean paired difference
    B(X) - B(Y) + (r_X v_X - r_Y v_Y) / N (r: the summary's ratios N (E L - B) / v_X; B and
    v of this code's theory), fitted by a quartic in 1/N by generalised least squares; the
    quartic is the truth and its root the known N*. The noise: each dataset's s(N) from the
    paired standard errors of the ``finite_n`` summary (times the square root of its
    datasets, interpolated in log N: the same systems at the same H), correlated across N
    as :data:`CORRELATION_EXPONENT` says; the run's mean has covariance Σ / n.

    Parameters
    ----------
    crossover_summary, finite_n_summary : dict
        The summaries of ``msbook reproduce crossovers`` and ``msbook reproduce finite_n``.

    Returns
    -------
    dict of (str, str) to KnownRootCurve
        Keyed (a, pair key), e.g. ("0.75", "I->MS").

    Raises
    ------
    ValueError
        If the two runs have different H, or a quartic has no single root on its grid.

    Examples
    --------
    Hand-made summaries of a = 0.5 at H = 2, whose ratios are all 1 (the 1/N expansion
    exact): the known root is the theory's N*(I, MS).

    >>> import msbook as ms
    >>> lengths = [40, 60, 80, 120, 160, 240]
    >>> ratios = {x: {"lengths": lengths, "ratio": [1.0] * 6} for x in ("I", "MS")}
    >>> crossovers = {
    ...     "config": {"H": 2, "n_datasets": 100},
    ...     "crossovers": {"0.5": {"I->MS": {}}},
    ...     "scaled_excess_ratio": {"0.5": ratios},
    ... }
    >>> errors = {"I->MS": {"standard_error": [1e-4] * 6}}
    >>> finite_n = {
    ...     "config": {"H": 2, "lengths": lengths, "n_datasets": 100},
    ...     "systems": {"a = 0.5": {"paired_difference": errors}},
    ... }
    >>> curves = ms.known_root_curves(crossovers, finite_n)
    >>> list(curves), round(curves["0.5", "I->MS"].root, 2)
    ([('0.5', 'I->MS')], 98.02)
    """
    horizon = crossover_summary["config"]["H"]
    if finite_n_summary["config"]["H"] != horizon:
        raise ValueError("the crossover and finite_n runs must be at the same H")
    n_datasets = int(crossover_summary["config"]["n_datasets"])
    finite_n_lengths = np.asarray(finite_n_summary["config"]["lengths"], dtype=float)
    finite_n_datasets = finite_n_summary["config"]["n_datasets"]
    curves = {}
    for a, pairs in crossover_summary["crossovers"].items():
        constants = finite_sample_constants(misspecified_system(float(a)), horizon)
        ratios = crossover_summary["scaled_excess_ratio"][a]
        paired = finite_n_summary["systems"][f"a = {a}"]["paired_difference"]
        for key in pairs:
            first, second = key.split("->")
            lengths = np.asarray(ratios[first]["lengths"], dtype=float)
            scaled = {
                name: np.asarray(ratios[name]["ratio"]) * constants.reducible_error[name]
                for name in (first, second)
            }
            mean = constants.bias[first] - constants.bias[second]
            mean = mean + (scaled[first] - scaled[second]) / lengths
            spread = np.asarray(paired[key]["standard_error"]) * math.sqrt(finite_n_datasets)
            deviation = np.exp(np.interp(np.log(lengths), np.log(finite_n_lengths), np.log(spread)))
            ratio = np.minimum.outer(lengths, lengths) / np.maximum.outer(lengths, lengths)
            correlation = ratio**CORRELATION_EXPONENT
            precision = np.linalg.inv(np.outer(deviation, deviation) * correlation / n_datasets)
            design = np.vander(1.0 / lengths, 5, increasing=True)
            quartic = np.linalg.solve(design.T @ precision @ design, design.T @ precision @ mean)
            residual = mean - design @ quartic
            roots = np.roots(quartic[::-1])
            roots = 1.0 / roots[np.isreal(roots)].real
            roots = roots[(roots > lengths[0]) & (roots < lengths[-1])]
            if roots.size != 1:
                raise ValueError(f"a = {a}, {key}: the quartic has roots {roots} on the grid")
            curves[a, key] = KnownRootCurve(
                lengths,
                design @ quartic,
                float(roots[0]),
                float(residual @ precision @ residual),
                deviation,
                correlation,
                n_datasets,
            )
    return curves


class SimulatedRoots(NamedTuple):
    """How :func:`monte_carlo_crossover` does on simulated runs of a :class:`KnownRootCurve`.

    Parameters
    ----------
    root : float
        The known root.
    bias : float
        The mean estimate less the root (its own standard error: ``spread / sqrt(repeats)``).
    standard_error : float
        The root-mean-square of the standard errors that the estimator states.
    spread : float
        The standard deviation of the estimates.
    repeats : int
        The simulated runs.
    """

    root: float
    bias: float
    standard_error: float
    spread: float
    repeats: int


def simulated_crossover_check(
    curves: dict[tuple[str, str], KnownRootCurve],
    degree: int = CROSSOVER_DEGREE,
    repeats: int = 400,
    datasets: int = 100,
    seed: int = 0,
) -> dict[tuple[str, str], SimulatedRoots]:
    """The bias and the stated standard error of :func:`monte_carlo_crossover` at ``degree``.

    Each of ``repeats`` simulated runs of a curve has ``datasets`` per-dataset curves, the
    truth plus Gaussian noise of standard deviation s(N) sqrt(datasets / n) with the curve's
    correlation across N, so that its mean has the covariance Σ / n of the run with n
    datasets: the accuracy and the precision of the roots at that run's size.

    Parameters
    ----------
    curves : dict of (str, str) to KnownRootCurve
        As :func:`known_root_curves` gives them.
    degree : int
        The degree in 1/N of the root's fit.
    repeats : int
        Simulated runs per curve.
    datasets : int
        Datasets per simulated run.
    seed : int
        Seed of the noise (through :func:`msbook.models.seeds.random_generator`).

    Returns
    -------
    dict of (str, str) to SimulatedRoots
        The root's bias, stated and actual spread, keyed as ``curves``.

    Examples
    --------
    A hand-made curve with a root at N = 100 (its truth 1 - 100 / N), 20 runs of 10 datasets:

    >>> import msbook as ms
    >>> from msbook.experiments.finite_n_checks import KnownRootCurve
    >>> lengths = np.array([40.0, 60, 80, 120, 160, 240])
    >>> ratio = np.minimum.outer(lengths, lengths) / np.maximum.outer(lengths, lengths)
    >>> curve = KnownRootCurve(
    ...     lengths, 1 - 100 / lengths, 100.0, 0.0, np.full(6, 0.01), ratio**1.2, 100
    ... )
    >>> roots = ms.simulated_crossover_check({("0.5", "I->MS"): curve}, repeats=20, datasets=10)
    >>> check = roots["0.5", "I->MS"]
    >>> check.repeats, bool(abs(check.bias) < 1), bool(0 < check.standard_error < 1)
    (20, True, True)
    """
    rng = random_generator(seed)
    results = {}
    for key, curve in curves.items():
        factor = np.linalg.cholesky(curve.correlation)
        scale = curve.deviation * math.sqrt(datasets / curve.n_datasets)
        noise = rng.standard_normal((repeats, datasets, scale.size)) @ factor.T * scale
        estimates = np.array(
            [
                monte_carlo_crossover(curve.truth + run, curve.lengths, degree=degree)
                for run in noise
            ]
        )
        results[key] = SimulatedRoots(
            curve.root,
            float(estimates[:, 0].mean() - curve.root),
            float(np.sqrt(np.mean(estimates[:, 1] ** 2))),
            float(estimates[:, 0].std(ddof=1)),
            repeats,
        )
    return results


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

    From ``CROSSOVER_SPAN[0]`` times the smallest N* to ``CROSSOVER_SPAN[1]`` times the
    largest, and at least twice :func:`msbook.theory.advice.reliable_length`.

    Parameters
    ----------
    system : LinearSystem
        The system.
    horizon : int
        H.
    constants : FiniteSampleConstants
        The theory of ``system`` at H (its crossovers N*).
    points : int
        The points of the geometric grid (:func:`msbook.experiments.montecarlo.length_grid`).

    Returns
    -------
    numpy.ndarray of int
        The lengths N.

    Raises
    ------
    ValueError
        If no pair of predictors crosses.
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


def is_clear(difference: float, standard_error: float) -> bool:
    """Whether a paired difference L(best) - L(other) puts the best clearly ahead.

    Parameters
    ----------
    difference : float
        The mean paired difference over datasets (negative: the best is ahead).
    standard_error : float
        Its standard error.

    Returns
    -------
    bool
        ``difference < -CLEAR_MARGIN * standard_error``.
    """
    return bool(difference < -CLEAR_MARGIN * standard_error)


def monte_carlo_expected_losses(
    curves, system: LinearSystem, horizon: int
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """E L(Ĝ^X_N) at every N of ``curves`` with its standard error: {X: (means, SEs)}.

    The loss itself, not the excess: each dataset's loss less its first-order control variate
    (:class:`MonteCarloCurves`), plus the noise floor when well specified (where the curves
    hold excess losses). With the estimated mean (``curves.mean``) the losses already include
    the forecast's offset term.

    Parameters
    ----------
    curves : MonteCarloCurves
        The Monte Carlo of ``system`` at H.
    system : LinearSystem
        The simulated system.
    horizon : int
        H.

    Returns
    -------
    dict of str to (numpy.ndarray, numpy.ndarray)
        Per estimator "SS", "I", "MS": E L at each N and its standard error.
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
    mean: str = "known",
) -> dict:
    """The finite-N answer by simulation: E L at N and the crossovers, with standard errors.

    The book's engine (:func:`monte_carlo_excess_curves`: SS, I and MS fitted on
    ``n_datasets`` simulated rollouts, each scored with its exact loss, the first-order
    control variates subtracted) at the user's N and on the grid :func:`crossover_grid` around
    each theory N*; each crossover by :func:`monte_carlo_crossover`. The 1/N theory's
    crossovers come early, so this is the answer to trust where a crossover matters; the
    theory stays the fast first answer.
    ``mean="estimated"``: the fits centre each window by its own means, the losses include the
    forecast's offset term and the theory's crossovers are those of the estimated mean.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1).
    horizon : int
        H.
    length : int
        The user's N (at least :func:`msbook.models.systems.minimum_length`).
    n_datasets : int
        Number of simulated rollouts (at least 2).
    seed : int
        Seed of ``jax.random.key``.
    stationary_start : bool
        Rollouts from the stationary distribution instead of x_0 = 0.
    points : int
        The points of the grid around the theory's crossovers (:func:`crossover_grid`).
    mean : {"known", "estimated"}
        Whether each fit centres its window by its own means.

    Returns
    -------
    dict
        JSON-ready: "datasets", "seed", "expected_loss" {X: {"mean", "standard_error"}} at N
        (the loss itself, not the excess), "best", "best_is_clear" (ahead of each other
        predictor by more than ``CLEAR_MARGIN`` paired standard errors), "crossovers"
        {pair: {"theory", "monte_carlo", "standard_error"}} (null where the Monte Carlo
        finds no sign change on the grid), "unconverged_I_fits" and "crossover_N", the
        crossovers under their deprecated key (:data:`msbook.theory.advice.DEPRECATED_KEYS`).
    """
    if n_datasets < 2:
        raise ValueError(f"--monte-carlo needs at least 2 datasets, got {n_datasets}")
    smallest = minimum_length(system, horizon)
    if length < smallest:
        raise ValueError(f"N must be an integer >= {smallest} for H = {horizon}, got {length}")
    constants = finite_sample_constants(system, horizon, stationary_start, mean=mean)
    lengths = np.array([length])
    if constants.crossovers():
        lengths = np.union1d(crossover_grid(system, horizon, constants, points), lengths)
    curves = monte_carlo_excess_curves(
        system, horizon, lengths, n_datasets, seed, stationary_start, constants, mean=mean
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
            lead, error = mean_and_standard_error(curves.paired_difference(best, other)[:, at])
            clear = clear and is_clear(float(lead), float(error))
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
        "crossovers": crossovers,
        "unconverged_I_fits": int(np.sum(curves.unconverged)),
        "crossover_N": crossovers,  # deprecated (msbook.theory.advice.DEPRECATED_KEYS)
    }
