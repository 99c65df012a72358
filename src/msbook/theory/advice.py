"""Which predictor for my system at my N and H: the advice of ``msbook advise`` and the chapter.

Everything here is closed form, built on :mod:`msbook.theory.finite_sample`: the expected loss of
each estimator to O(1/N), E L(Ĝ^X_N) = B(X) + v_X / N with v_X the reducible error, the
lengths N*(X, Y) at which the curves cross, the best predictor on a grid of (H, N), and how
these move with the horizon and with the noise. What is *not* closed form is where the 1/N
expansion can be trusted: :func:`reliable_length` is a heuristic calibrated against the Monte
Carlo of the book's finite-N chapter, which also checks the constants and the crossovers
(:mod:`msbook.experiments.finite_n_checks`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from msbook.models.predictors import ESTIMATORS
from msbook.models.systems import LinearSystem, check_horizon, minimum_length, misspecified_system
from msbook.theory.finite_sample import (
    FiniteSampleConstants,
    crossover_lengths,
    finite_sample_constants,
    lag_covariances,
    long_run_sum,
)

__all__ = [
    "ASSUMPTIONS",
    "Advice",
    "DEPRECATED_KEYS",
    "DecisionMap",
    "NoiseSweep",
    "PAIRS",
    "RELIABLE_FACTOR",
    "RELIABLE_TOLERANCE",
    "ROUNDING_TOLERANCE",
    "TIE_FRACTION",
    "advice_warnings",
    "advise",
    "best_by_length",
    "best_predictor",
    "constants_by_horizon",
    "decision_map",
    "finite_or_none",
    "gram_error_constant",
    "input_delay",
    "noise_sweep",
    "noise_system",
    "pair_key",
    "reliable_length",
    "tie_slack",
    "tied_predictors",
]

RELIABLE_FACTOR = 36.0
"""N is "reliable" when N >= RELIABLE_FACTOR * q / d_z (:func:`reliable_length`).

Equivalently, when the root-mean-square relative error of the sample regressor second
moment per regressor dimension, sqrt(q / (d_z N)), is at most 1/6. Calibrated, not derived:
on the systems the finite-N chapter checks, N (E L - B) is within
``RELIABLE_TOLERANCE`` of v_X for every estimator from this length on (the chapter asserts
it on its Monte Carlo and on the paper-scale crossover run).
"""
RELIABLE_TOLERANCE = 0.15
"""How close N (E L - B) is to v_X from the reliable length on, relatively (see above)."""

ASSUMPTIONS = (
    "Gaussian process and sensor noise; inputs i.i.d. N(0, I) (as in the book's simulations); "
    "one rollout of length N; expected population losses to O(1/N); I fitted to the "
    "population minimiser's basin (started at SS)"
)
"""What the advice assumes (reported by ``msbook advise``)."""


def pair_key(first: str, second: str) -> str:
    """The name of a crossover: ``"SS->MS"``: SS is better below N*, MS above.

    Parameters
    ----------
    first : str
        The estimator that is better below N*.
    second : str
        The estimator that is better above N*.

    Returns
    -------
    str
        ``"first->second"``.
    """
    return f"{first}->{second}"


def gram_error_constant(system: LinearSystem, horizon: int) -> float:
    """The Gram error constant q / d_z, q = lim N E||Σ_zz^{-1/2} δΣ_zz Σ_zz^{-1/2}||_F^2.

    δΣ_zz = Σ̂_zz - Σ_zz (closed form, no simulation).

    z_t = [y_t; u_t; ...; u_{t+H-1}] is the multi-step regressor, d_z its dimension. By
    Isserlis, q = sum_τ tr(S Γ(τ) S Γ(τ)) + tr(S Γ(τ))^2 with S = Σ_zz^{-1} and Γ(τ) the
    lag-τ covariance of z (the lag sum of :func:`msbook.theory.finite_sample.long_run_sum`). For
    i.i.d. regressors q / d_z = d_z + 1; serial correlation inflates it by about the
    correlation time, so q / d_z measures how many samples "one" sample of the Gram is worth.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H >= 1.

    Returns
    -------
    float
        q / d_z, with d_z = d_y + H d_u.
    """
    check_horizon(horizon)
    lags = lag_covariances(system, horizon)
    d_z = system.output_dim + horizon * system.input_dim
    inverse = np.linalg.inv(lags.explicit[0][:d_z, :d_z])

    def quadratic(gamma: np.ndarray) -> float:
        block = inverse @ gamma[:d_z, :d_z]
        return float(np.sum(block * block.T) + np.trace(block) ** 2)

    return float(long_run_sum(quadratic, lags)) / d_z


def reliable_length(system: LinearSystem, horizon: int) -> int:
    """The N from which the 1/N expansion is taken as reliable: ceil(36 q / d_z).

    A heuristic (:data:`RELIABLE_FACTOR`), never below :func:`msbook.models.systems.minimum_length`.
    Below it the expansion can be off by a factor; in the book's Monte Carlo it mostly
    underestimates the losses of I and MS, so that crossovers to them come later than
    predicted.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H.

    Returns
    -------
    int
        The reliable length N.

    Examples
    --------
    >>> import msbook as ms
    >>> ms.reliable_length(ms.scalar_system(0.5), 3)
    120
    >>> ms.reliable_length(ms.misspecified_system(0.5), 3)
    282
    """
    length = math.ceil(RELIABLE_FACTOR * gram_error_constant(system, horizon))
    return max(length, minimum_length(system, horizon))


def input_delay(system: LinearSystem) -> int | None:
    """The relative degree: the smallest k >= 1 with C A^{k-1} B != 0 (None without inputs).

    k >= 2 means C B = 0: u_t does not reach y_{t+1}, so the single-step regression's input
    gain tends to E[y_{t+1} u_t^T] = C B = 0 and the rolled-out single-step model predicts no
    effect of the inputs at all (the control chapter's relative-degree warning).

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).

    Returns
    -------
    int or None
        The relative degree k, or None when the system has no inputs (d_u = 0 or B = 0) or
        C A^{k-1} B = 0 for every k <= d_x.

    Examples
    --------
    >>> import msbook as ms
    >>> ms.input_delay(ms.well_specified_system(0.5))
    1
    >>> ms.input_delay(ms.misspecified_controlled_system(0.5))  # C B = 0
    2
    >>> ms.input_delay(ms.scalar_system(0.5)) is None  # no inputs
    True
    """
    if system.input_dim == 0 or not np.any(system.B):
        return None
    scale = np.abs(system.C).max() * np.abs(system.B).max()
    power = np.eye(system.state_dim)
    for k in range(1, system.state_dim + 1):
        if np.abs(system.C @ power @ system.B).max() > 1e-12 * max(scale, 1.0):
            return k
        power = power @ system.A
    return None


ROUNDING_TOLERANCE = 1e-9
"""Values within this fraction of the largest are equal to rounding (:func:`best_predictor`)."""
TIE_FRACTION = 0.05
"""Expected losses closer than this fraction of the smallest 1/N term, min_X v_X / N, tie.

The theory's losses are B(X) + v_X / N to O(1/N): from the reliable length on, N (E L - B) is
within :data:`RELIABLE_TOLERANCE` (15 %) of v_X, an error that shrinks as 1/N beyond it. A
gap of 5 % of the 1/N term is within that error over the first few reliable lengths, and for
an identified model within the model's own error, so the report calls such predictors tied
(``tied_with``, the refit shares) rather than name one of them on its last digits. ``best``
stays the one with the smallest loss; at H = 1 the three coincide, a tie to rounding."""


def best_predictor(
    values: dict[str, float], relative_tolerance: float = ROUNDING_TOLERANCE
) -> list[str]:
    """The estimators with the smallest value, simplest first (SS, I, MS); ties within rtol.

    ``values`` may leave estimators out (e.g. one whose population minimum did not converge).

    Parameters
    ----------
    values : dict of str to float
        A value per estimator (an expected loss).
    relative_tolerance : float
        Values within this fraction of the largest magnitude of the smallest are tied.

    Returns
    -------
    list of str
        The smallest first, then every estimator tied with it, in the order SS, I, MS.
    """
    smallest = min(values.values())
    slack = relative_tolerance * max(abs(v) for v in values.values())
    return [name for name in ESTIMATORS if name in values and values[name] <= smallest + slack]


def tie_slack(
    expected: dict[str, float], reducible_error: dict[str, float], length: float
) -> float:
    """How far above the best's expected loss another predictor's still ties with it.

    Parameters
    ----------
    expected, reducible_error : dict of str to float
        E L(Ĝ^X_N) and the reducible error v_X per estimator (those left out are not
        compared).
    length : float
        N.

    Returns
    -------
    float
        :data:`TIE_FRACTION` of min_X abs(v_X) / N, and at least the rounding slack of
        :func:`best_predictor` (:data:`ROUNDING_TOLERANCE` of the largest loss).
    """
    rounding = ROUNDING_TOLERANCE * max(abs(value) for value in expected.values())
    term = min(abs(value) for value in reducible_error.values()) / length
    return max(rounding, TIE_FRACTION * term)


def tied_predictors(values: dict[str, float], best: str, slack: float) -> list[str]:
    """The estimators other than ``best`` whose value is within ``slack`` of its.

    Parameters
    ----------
    values : dict of str to float
        An expected loss per estimator (those left out are not compared).
    best : str
        The estimator with the smallest value (:func:`best_predictor`).
    slack : float
        :func:`tie_slack`.

    Returns
    -------
    list of str
        The tied estimators, in the order SS, I, MS, without ``best``.
    """
    return [
        name
        for name in ESTIMATORS
        if name != best and name in values and values[name] <= values[best] + slack
    ]


def best_by_length(
    constants: FiniteSampleConstants, smallest_length: float = 1.0
) -> list[tuple[str, float, float]]:
    """The lower envelope of B + v / N over N >= ``smallest_length``: who is best where.

    Parameters
    ----------
    constants : FiniteSampleConstants
        B(X) and the reducible error v_X of the three estimators at one H.
    smallest_length : float
        The smallest N of the envelope.

    Returns
    -------
    list of (name, from_N, to_N)
        Consecutive ranges, the last with to_N = inf; at a tie the simplest estimator.

    Examples
    --------
    I is best up to N* = (v_MS - v_I) / (B(I) - B(MS)), MS beyond:

    >>> import msbook as ms
    >>> constants = ms.finite_sample_constants(ms.misspecified_system(0.5), 3)
    >>> [(name, round(low, 1), round(high, 1)) for name, low, high in ms.best_by_length(constants)]
    [('I', 1.0, 232.6), ('MS', 232.6, inf)]
    """
    breaks = sorted(
        length for length in constants.crossovers().values() if length > smallest_length
    )
    edges = [float(smallest_length), *breaks, math.inf]
    ranges: list[tuple[str, float, float]] = []
    for low, high in zip(edges[:-1], edges[1:], strict=True):
        probe = 2 * low if math.isinf(high) else math.sqrt(low * high)
        name = best_predictor(constants.expected_loss(probe))[0]
        if ranges and ranges[-1][0] == name:
            ranges[-1] = (name, ranges[-1][1], high)
        else:
            ranges.append((name, low, high))
    return ranges


def finite_or_none(value: float | np.ndarray) -> float | None:
    """``value`` as a float, or None where it is not finite (JSON has no infinity or NaN).

    Parameters
    ----------
    value : float or numpy.ndarray
        A number (a 0-d array passes).

    Returns
    -------
    float or None
        ``float(value)``, or None for inf, -inf and NaN.
    """
    return float(value) if np.isfinite(value) else None


@dataclass(frozen=True)
class Advice:
    """What ``msbook advise`` reports: which predictor to fit on N samples for horizon H.

    Every loss is E L(Ĝ^X_N) = B(X) + v_X / N to O(1/N) (:mod:`msbook.theory.finite_sample`);
    an estimator whose population minimum did not converge has None for its numbers and is
    left out of ``best`` and ``crossovers``. :meth:`to_json` is the CLI's JSON.

    Parameters
    ----------
    setting : str
        "well-specified" or "misspecified".
    horizon, length : int
        H and N.
    start : str
        "stationary" or "x_0 = 0".
    well_specified : bool
        Whether C = I and D_v = 0 (every estimator converges to the true predictor).
    bias, reducible_error, expected_loss, regret, start_up_term : dict of str to float or None
        B(X), the reducible error v_X, B(X) + v_X / N, its excess over the best's, and the
        start-up term (the first-order component of v_X), by X.
    best : str
        The estimator with the smallest expected loss at N.
    tied_with : tuple of str
        Estimators tied with the best: expected loss within :func:`tie_slack` of its.
    crossovers : dict of str to float
        N*(X, Y) of each pair that crosses, keyed "SS->I" etc.
    best_by_length : tuple of dict
        The best estimator on each range of N ({"best", "from_N", "to_N"}; to_N None: for
        every longer N), empty when a population minimum did not converge.
    reliable_length : int or None
        :func:`reliable_length`: from this N on the 1/N expansion is trusted (None for the
        advice at p > 1 lags, :func:`msbook.theory.lagged.lagged_advice`, where it is not
        calibrated).
    converged : dict of str to bool
        Whether each estimator's population minimum converged.
    warnings, notes : tuple of str
        :func:`advice_warnings`: where the advice should not be trusted, and remarks.
    assumptions : str
        :data:`ASSUMPTIONS`.
    """

    setting: str
    horizon: int
    length: int
    start: str
    well_specified: bool
    bias: dict[str, float | None]
    reducible_error: dict[str, float | None]
    expected_loss: dict[str, float | None]
    regret: dict[str, float | None]
    best: str
    tied_with: tuple[str, ...]
    crossovers: dict[str, float]
    best_by_length: tuple[dict, ...]
    reliable_length: int | None
    converged: dict[str, bool]
    start_up_term: dict[str, float | None]
    warnings: tuple[str, ...]
    notes: tuple[str, ...]
    assumptions: str

    @property
    def variance_constant(self) -> dict[str, float | None]:
        """Deprecated: :attr:`reducible_error`, the reducible error v_X."""
        warnings.warn(
            "Advice.variance_constant is deprecated: use Advice.reducible_error "
            "(the reducible error v_X)",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.reducible_error

    def to_json(self) -> dict:
        """The JSON of ``msbook advise`` (a new dict; its keys are the CLI's output keys).

        A key is the attribute's name; "H" and "N" are the paper's symbols for ``horizon`` and
        ``length`` (the CLI's --H and --N). The deprecated keys of :data:`DEPRECATED_KEYS`
        follow, with ``deprecated_keys`` mapping each to its new name.
        """
        return {
            "setting": self.setting,
            "H": self.horizon,
            "N": self.length,
            "start": self.start,
            "well_specified": self.well_specified,
            "bias": dict(self.bias),
            "reducible_error": dict(self.reducible_error),
            "expected_loss": dict(self.expected_loss),
            "regret": dict(self.regret),
            "best": self.best,
            "tied_with": list(self.tied_with),
            "crossovers": dict(self.crossovers),
            "best_by_length": [dict(entry) for entry in self.best_by_length],
            "reliable_length": self.reliable_length,
            "converged": dict(self.converged),
            "start_up_term": dict(self.start_up_term),
            "warnings": list(self.warnings),
            "notes": list(self.notes),
            "assumptions": self.assumptions,
            # the keys of the previous release, one release more (DEPRECATED_KEYS)
            "crossover_N": dict(self.crossovers),
            "best_by_N": [dict(entry) for entry in self.best_by_length],
            "reliable_from_N": self.reliable_length,
            "variance_constant": dict(self.reducible_error),
            "deprecated_keys": dict(DEPRECATED_KEYS),
        }


DEPRECATED_KEYS = {
    "crossover_N": "crossovers",
    "best_by_N": "best_by_length",
    "reliable_from_N": "reliable_length",
    "variance_constant": "reducible_error",
    "monte_carlo.crossover_N": "monte_carlo.crossovers",
    "identification_bootstrap.crossover_N": "identification_bootstrap.crossovers",
}
"""Old JSON key -> its new name, the Python attribute's (:meth:`Advice.to_json`).

Each old key is still printed, with the same value, for one release; a dotted key is nested
(present where its parent is)."""


def _check_length(system: LinearSystem, horizon: int, length: int) -> None:
    smallest = minimum_length(system, horizon)
    if isinstance(length, bool) or not isinstance(length, (int, np.integer)) or length < smallest:
        raise ValueError(
            f"N must be an integer >= {smallest} for H = {horizon} (the Gram matrices are "
            f"singular below), got {length!r}"
        )


def advice_warnings(
    system: LinearSystem,
    horizon: int,
    length: int,
    reliable: int,
    crossovers: dict[tuple[str, str], float],
    converged: dict[str, bool],
) -> tuple[list[str], list[str]]:
    """Where the advice at (N, H) should not be trusted, and remarks: (warnings, notes).

    Parameters
    ----------
    system : LinearSystem
        The system advised on.
    horizon, length : int
        H and N.
    reliable : int
        :func:`reliable_length` of the system at H.
    crossovers : dict of (str, str) to float
        N*(X, Y) of the pairs that cross (:func:`msbook.theory.finite_sample.crossover_lengths`).
    converged : dict of str to bool
        Whether each estimator's population minimum converged.

    Returns
    -------
    warnings, notes : list of str
    """
    warnings: list[str] = []
    notes: list[str] = []
    if length < reliable:
        warnings.append(
            f"N = {length} is below N = {reliable}, from where the 1/N expansion is reliable "
            f"(within {RELIABLE_TOLERANCE:.0%} of Monte Carlo on the systems the book checks); "
            "below it the "
            "expansion can be off by a factor, mostly underestimating the losses of I and MS, "
            "so the advice can favour them too early"
        )
    early = [
        f"{pair_key(*pair)} at {value:.0f}"
        for pair, value in crossovers.items()
        if value < reliable
    ]
    if early:
        warnings.append(
            f"crossovers below N = {reliable} ({', '.join(early)}) rest on the expansion where "
            "it is least reliable: in the book's Monte Carlo such crossovers come later than "
            "predicted, the crossover from I to MS by up to a factor"
        )
    delay = input_delay(system)
    if delay is not None and delay >= 2:
        warnings.append(
            f"C B = 0 (the input reaches y after {delay} steps): the single-step model's input "
            "gain tends to 0, so SS predicts no effect of the inputs; for control (MPC) do not "
            "use SS, whatever its loss"
        )
    failed = [name for name in ESTIMATORS if not converged[name]]
    if failed:
        warnings.append(
            f"the population minimum of {', '.join(failed)} did not converge: its numbers are "
            "null and it is left out of best and crossover_N"
        )
    if horizon == 1:
        notes.append("at H = 1 the three estimators coincide")
    elif system.is_well_specified:
        notes.append(
            "well specified: every estimator converges to the true predictor (equal biases) "
            "and SS <= I <= MS at every N to O(1/N) (Prop. III.4): no crossovers"
        )
    return warnings, notes


def advise(
    system: LinearSystem,
    horizon: int,
    length: int,
    stationary_start: bool = False,
    mean: str = "known",
) -> Advice:
    """Which predictor to fit on N samples for horizon H: the advice of ``msbook advise``.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H.
    length : int
        The dataset length N (one rollout), at least :func:`msbook.models.systems.minimum_length`.
    stationary_start : bool
        The data start at stationarity rather than at x_0 = 0.
    mean : {"known", "estimated"}
        "estimated": each fit centres its window by its own means (as on data), which adds
        :attr:`msbook.theory.finite_sample.FiniteSampleConstants.mean_term` to v_X.

    Returns
    -------
    Advice
        The losses, the best predictor, the crossovers and the warnings
        (``Advice.to_json()`` is what the CLI prints; see the which-predictor chapter).

    Examples
    --------
    >>> import msbook as ms
    >>> advice = ms.advise(ms.misspecified_system(0.5), horizon=3, length=200)
    >>> advice.best, advice.tied_with, advice.reliable_length
    ('I', ('MS',), 282)
    >>> {name: round(loss, 4) for name, loss in advice.expected_loss.items()}
    {'SS': 16.9718, 'I': 16.9215, 'MS': 16.9225}
    >>> {pair: round(length, 1) for pair, length in advice.crossovers.items()}
    {'I->MS': 232.6}
    """
    horizon = check_horizon(horizon)
    _check_length(system, horizon, length)
    constants = finite_sample_constants(system, horizon, stationary_start, mean=mean)
    converged = constants.converged
    ok = [name for name in ESTIMATORS if converged[name]]
    reducible = constants.reducible_error
    expected = constants.expected_loss(length)

    def per_estimator(values: dict[str, float]) -> dict[str, float | None]:
        return {name: float(values[name]) if converged[name] else None for name in ESTIMATORS}

    crossings = crossover_lengths(
        {name: constants.bias[name] for name in ok}, {name: reducible[name] for name in ok}
    )
    best = best_predictor({name: expected[name] for name in ok})
    ranges: tuple[dict, ...] = ()
    if len(ok) == len(ESTIMATORS):
        ranges = tuple(
            {"best": name, "from_N": low, "to_N": finite_or_none(high)}
            for name, low, high in best_by_length(constants, minimum_length(system, horizon))
        )
    reliable = reliable_length(system, horizon)
    warnings, notes = advice_warnings(system, horizon, length, reliable, crossings, converged)
    compared = {name: float(expected[name]) for name in ok}
    slack = tie_slack(compared, {name: reducible[name] for name in ok}, length)
    tied = tied_predictors(compared, best[0], slack)
    if tied and horizon > 1:
        notes.append(
            f"a tie: the expected loss of {' and '.join(tied)} is within {slack:.3g} of "
            f"{best[0]}'s ({TIE_FRACTION:.0%} of the smallest v_X / N; tied_with), below what "
            "the theory resolves; best names the smallest"
        )
    return Advice(
        setting="well-specified" if system.is_well_specified else "misspecified",
        horizon=horizon,
        length=int(length),
        start="stationary" if stationary_start else "x_0 = 0",
        well_specified=bool(system.is_well_specified),
        bias=per_estimator(constants.bias),
        reducible_error=per_estimator(reducible),
        expected_loss=per_estimator(expected),
        regret={
            name: float(expected[name] - expected[best[0]]) if converged[name] else None
            for name in ESTIMATORS
        },
        best=best[0],
        tied_with=tuple(tied),
        crossovers={pair_key(*pair): float(value) for pair, value in crossings.items()},
        best_by_length=ranges,
        reliable_length=reliable,
        converged=converged,
        start_up_term=per_estimator(
            {  # rounding-level values (I's gradient at its minimiser) shown as 0
                name: 0.0 if abs(value) < 1e-9 * abs(reducible[name]) else value
                for name, value in constants.first_order.items()
            }
        ),
        warnings=tuple(warnings),
        notes=tuple(notes),
        assumptions=ASSUMPTIONS
        + ("; each window centred by its own means" if constants.mean == "estimated" else ""),
    )


@dataclass(frozen=True)
class DecisionMap:
    """The best predictor on a grid of horizons and dataset lengths, with the crossover curves.

    Parameters
    ----------
    horizons, lengths : numpy.ndarray, shapes (K,) and (G,)
        The grid.
    best : numpy.ndarray of int, shape (K, G)
        Index into ``ESTIMATORS`` of the estimator with the smallest B + v / N (ties to the
        simplest, as :func:`best_predictor`).
    crossovers : dict of str to numpy.ndarray, shape (K,)
        N*(X, Y) against H for ``pair_key(X, Y)``; NaN where that pair does not cross.
    reliable : numpy.ndarray of int, shape (K,)
        :func:`reliable_length` against H.
    constants : tuple of FiniteSampleConstants
        The constants at each H.
    """

    horizons: np.ndarray
    lengths: np.ndarray
    best: np.ndarray
    crossovers: dict[str, np.ndarray]
    reliable: np.ndarray
    constants: tuple[FiniteSampleConstants, ...]


PAIRS = (("SS", "I"), ("SS", "MS"), ("I", "MS"))
"""The pairs whose crossovers the chapter draws (in the order the curves can cross)."""


def decision_map(
    system: LinearSystem, horizons, lengths, stationary_start: bool = False, mean: str = "known"
) -> DecisionMap:
    """:class:`DecisionMap` of ``system`` on ``horizons`` x ``lengths`` (closed forms).

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizons : sequence of int
        The horizons H of the grid, each >= 1.
    lengths : array_like of float
        The dataset lengths N of the grid.
    stationary_start : bool
        The data start at stationarity rather than at x_0 = 0.
    mean : {"known", "estimated"}
        As :func:`advise`.

    Returns
    -------
    DecisionMap
        The best predictor at every (H, N), the crossover curves N*(X, Y) and the reliable
        lengths against H.

    Examples
    --------
    Rows are H = 1, 2, 3, columns N = 10, 100, 1000; 0, 1, 2 index SS, I, MS:

    >>> import msbook as ms
    >>> grid = ms.decision_map(ms.misspecified_system(0.5), [1, 2, 3], [10, 100, 1000])
    >>> grid.best
    array([[0, 0, 0],
           [1, 2, 2],
           [1, 1, 2]])
    >>> grid.crossovers["I->MS"].round(1)
    array([  nan,  98. , 232.6])
    """
    horizons = np.array([check_horizon(int(h)) for h in horizons])
    lengths = np.asarray(lengths, dtype=float)
    constants = tuple(
        finite_sample_constants(system, int(h), stationary_start, mean=mean) for h in horizons
    )
    best = np.empty((horizons.size, lengths.size), dtype=int)
    crossovers = {pair_key(*pair): np.full(horizons.size, np.nan) for pair in PAIRS}
    for k, item in enumerate(constants):
        expected = item.expected_loss(lengths)
        values = np.stack([expected[name] for name in ESTIMATORS])
        slack = 1e-9 * np.abs(values).max(axis=0)  # ties (H = 1) go to the simplest, as in
        best[k] = np.argmax(values <= values.min(axis=0) + slack, axis=0)  # best_predictor
        for pair, value in item.crossovers().items():
            key = pair_key(*pair)
            if key in crossovers:
                crossovers[key][k] = value
    reliable = np.array([reliable_length(system, int(h)) for h in horizons])
    return DecisionMap(horizons, lengths, best, crossovers, reliable, constants)


def constants_by_horizon(
    system: LinearSystem, horizons, stationary_start: bool = False
) -> dict[str, dict[str, np.ndarray]]:
    """{"bias": {X: B(X) against H}, "reducible_error": {X: v_X against H}} at the horizons.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizons : sequence of int
        The horizons H, each >= 1.
    stationary_start : bool
        The data start at stationarity rather than at x_0 = 0.

    Returns
    -------
    dict of str to dict of str to numpy.ndarray
        ``"bias"`` (B(X)) and ``"reducible_error"`` (the reducible error v_X), each keyed "SS",
        "I" and "MS", with arrays of shape (len(horizons),); ``"variance"``, deprecated, is
        ``"reducible_error"`` for one release.

    Examples
    --------
    >>> import msbook as ms
    >>> parts = ms.constants_by_horizon(ms.misspecified_system(0.5), [1, 2, 3])
    >>> parts["bias"]["MS"].round(4)
    array([ 3.9791,  9.7452, 16.7736])
    >>> parts["reducible_error"]["SS"].round(4)
    array([ 4.5566, 16.565 , 31.4243])
    """
    rows = [finite_sample_constants(system, int(h), stationary_start) for h in horizons]
    parts = {
        part: {name: np.array([getattr(row, part)[name] for row in rows]) for name in ESTIMATORS}
        for part in ("bias", "reducible_error")
    }
    parts["variance"] = parts["reducible_error"]  # deprecated: the previous name
    return parts


def noise_system(a: float, sensor_noise: float, hidden_noise: float) -> LinearSystem:
    """Deprecated: :func:`msbook.models.systems.misspecified_system` with the two noises.

    Parameters
    ----------
    a, sensor_noise, hidden_noise : float
        As in :func:`~msbook.models.systems.misspecified_system`.

    Returns
    -------
    LinearSystem
        ``misspecified_system(a, sensor_noise, hidden_noise)``.
    """
    warnings.warn(
        "msbook.theory.advice.noise_system is deprecated: use "
        "msbook.misspecified_system(a, sensor_noise, hidden_noise)",
        DeprecationWarning,
        stacklevel=2,
    )
    return misspecified_system(a, sensor_noise, hidden_noise)


@dataclass(frozen=True)
class NoiseSweep:
    """B, v_X and the crossovers of the misspecified system on a grid of sensor and hidden noise.

    Parameters
    ----------
    a, horizon : float, int
        The system's pole and the horizon.
    sensor_noise, hidden_noise : numpy.ndarray, shapes (P,) and (Q,)
        The grid of D_v and of the second diagonal entry of B_w.
    bias, reducible_error : dict of str to numpy.ndarray, shape (P, Q)
        B(X) and the reducible error v_X.
    crossovers : dict of str to numpy.ndarray, shape (P, Q)
        N*(X, Y) for ``pair_key(X, Y)``; NaN where the pair does not cross.
    multi_step_from : numpy.ndarray, shape (P, Q)
        The N beyond which MS has the smallest expected loss (the last break of the
        envelope, :func:`best_by_length`); NaN if MS is never best.
    """

    a: float
    horizon: int
    sensor_noise: np.ndarray
    hidden_noise: np.ndarray
    bias: dict[str, np.ndarray]
    reducible_error: dict[str, np.ndarray]
    crossovers: dict[str, np.ndarray]
    multi_step_from: np.ndarray

    @property
    def variance(self) -> dict[str, np.ndarray]:
        """Deprecated: :attr:`reducible_error`, the reducible error v_X."""
        warnings.warn(
            "NoiseSweep.variance is deprecated: use NoiseSweep.reducible_error "
            "(the reducible error v_X)",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.reducible_error


def noise_sweep(a: float, horizon: int, sensor_noise, hidden_noise) -> NoiseSweep:
    """:class:`NoiseSweep` on the grid ``sensor_noise`` x ``hidden_noise`` (closed forms).

    Parameters
    ----------
    a : float
        The entry a of A of :func:`msbook.models.systems.misspecified_system`.
    horizon : int
        H.
    sensor_noise : array_like of float, shape (P,)
        The values of D_v.
    hidden_noise : array_like of float, shape (Q,)
        The values of the second diagonal entry of B_w, each > 0.

    Returns
    -------
    NoiseSweep
        B(X), v_X, the crossovers and the N from which MS is best at every grid point.

    Examples
    --------
    At D_v = 0.5 and the hidden noise 0.5 and 1, MS is best from these N on:

    >>> import msbook as ms
    >>> sweep = ms.noise_sweep(0.5, 3, sensor_noise=[0.5], hidden_noise=[0.5, 1.0])
    >>> sweep.multi_step_from.round()
    array([[211., 845.]])
    >>> sweep.bias["MS"].round(4)
    array([[ 7.077 , 13.5879]])
    """
    sensor_noise = np.asarray(sensor_noise, dtype=float)
    hidden_noise = np.asarray(hidden_noise, dtype=float)
    shape = (sensor_noise.size, hidden_noise.size)
    crossovers = {pair_key(*pair): np.full(shape, np.nan) for pair in PAIRS}
    bias = {name: np.empty(shape) for name in ESTIMATORS}
    reducible = {name: np.empty(shape) for name in ESTIMATORS}
    multi_step_from = np.full(shape, np.nan)
    for i, sensor in enumerate(sensor_noise):
        for j, hidden in enumerate(hidden_noise):
            constants = finite_sample_constants(misspecified_system(a, sensor, hidden), horizon)
            for name in ESTIMATORS:
                bias[name][i, j] = constants.bias[name]
                reducible[name][i, j] = constants.reducible_error[name]
            for pair, value in constants.crossovers().items():
                crossovers[pair_key(*pair)][i, j] = value
            ranges = best_by_length(constants)
            if ranges[-1][0] == "MS":
                multi_step_from[i, j] = ranges[-1][1]
    return NoiseSweep(
        a, horizon, sensor_noise, hidden_noise, bias, reducible, crossovers, multi_step_from
    )
