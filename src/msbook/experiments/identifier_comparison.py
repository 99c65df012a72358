"""Two identification libraries compared on the quantities that drive the advice.

N4SID (``nfoursid``, through :func:`msbook.fit.identification.identify`) against maximum
likelihood (``statsmodels``' ARIMA(n, 0, n), whose state-space form is already eq. (1) with
D_v = 0), each with the order n chosen by BIC among 1..6 (the book's rule), on replicate series
of the paper's misspecified system (scalar output, no input, true order 2), started at
stationarity.

Each identified model is scored against the true system by what the advice is made of, at
H = 5 with a stationary start (:func:`msbook.theory.finite_sample.finite_sample_constants`):

- the bias gaps B(SS) - B(MS) and B(I) - B(MS), relative to the true gap;
- v_SS, v_I, v_MS, relative to the true v_X;
- the crossovers N*(X, Y) of the truth, by log(N̂* / N*) (None where the identified model's
  curves do not cross);
- the share of a log grid of N on which the identified model advises another predictor than the
  truth does;
- B(SS), relative (the common noise level: nearly the same error for SS, I and MS);
- whether the true order is found.

For each score, the two methods are compared on the same series: the paired difference
abs(error of N4SID) - abs(error of ML) (positive: ML is the more accurate), its mean with its
standard error and its median. The time of each fit (all orders and the BIC) is recorded per
series. ``msbook reproduce identifier-comparison`` computes each case (:func:`compare_case`) and
stores the summary that the real-series chapter reads; its ``schema`` key (:data:`SCHEMA`)
describes the layout.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from importlib.metadata import version

import jax
import numpy as np
from tqdm.auto import tqdm

from msbook.fit.identification import identify
from msbook.models.predictors import ESTIMATORS
from msbook.models.simulation import simulate
from msbook.models.systems import LinearSystem, misspecified_system
from msbook.theory.advice import best_by_length, best_predictor, pair_key
from msbook.theory.finite_sample import FiniteSampleConstants, finite_sample_constants

__all__ = [
    "ADVICE_GRID",
    "CASES",
    "FIGURE",
    "GAPS",
    "HORIZON",
    "METHODS",
    "ML",
    "N4SID",
    "ORDERS",
    "REPLICATES",
    "SCHEMA",
    "SCORES",
    "SEED",
    "STATIONARY_START",
    "TRUE_ORDER",
    "compare",
    "compare_case",
    "config",
    "maximum_likelihood",
    "paired",
    "scores",
    "subspace",
]

FIGURE = "identifier-comparison"
"""The run's name (``msbook reproduce identifier-comparison``) and its folder."""
HORIZON = 5
ORDERS = (1, 2, 3, 4, 5, 6)
TRUE_ORDER = 2
CASES = ((0.75, 2000), (0.5, 5000))
REPLICATES = 40
SEED = 0
STATIONARY_START = True
ADVICE_GRID = (20.0, 20000.0, 61)
"""The log grid of N (first, last, points) on which the advice is compared."""
N4SID, ML = "N4SID (nfoursid)", "ML (statsmodels)"
GAPS = (("SS", "MS"), ("I", "MS"))
SCORES = {
    "gap_SS-MS": "(B^(SS) - B^(MS)) / (B(SS) - B(MS)) - 1",
    "gap_I-MS": "(B^(I) - B^(MS)) / (B(I) - B(MS)) - 1",
    "v_SS": "v^_SS / v_SS - 1",
    "v_I": "v^_I / v_I - 1",
    "v_MS": "v^_MS / v_MS - 1",
    "log_crossover_SS->MS": "log(N^*(SS, MS) / N*(SS, MS)); None where the model has none",
    "log_crossover_SS->I": "log(N^*(SS, I) / N*(SS, I)); None where the model has none",
    "log_crossover_I->MS": "log(N^*(I, MS) / N*(I, MS)); None where the model has none",
    "advice_mismatch": "share of the N grid where the model's best predictor is not the truth's",
    "B_SS": "B^(SS) / B(SS) - 1 (the common noise level)",
    "true_order_found": "1 if the chosen order is the true one, else 0",
}
"""Each score's error, per series and method (^: of the identified model)."""


def config(seed: int = SEED, replicates: int = REPLICATES) -> dict:
    """The configuration of ``msbook reproduce identifier-comparison`` (hashed into its summary).

    Parameters
    ----------
    seed : int
        The seed of the replicate series.
    replicates : int
        Series per case.

    Returns
    -------
    dict
        The figure, the system and its cases (a, T), the orders and their rule, the seed and
        keys, H, the advice grid, the two methods with the versions of their libraries, and
        what each score is.
    """
    return {
        "figure": FIGURE,
        "system": "msbook.models.systems.misspecified_system(a)",
        "cases": [{"a": a, "T": length} for a, length in CASES],
        "orders": list(ORDERS),
        "order_rule": "BIC",
        "true_order": TRUE_ORDER,
        "replicates": replicates,
        "seed": seed,
        "keys": "case k: jax.random.fold_in(jax.random.key(seed), k); series i: "
        "msbook.models.simulation.simulate(system, key, replicates, T, stationary_start=True)"
        "'s dataset i",
        "horizon": HORIZON,
        "stationary_start": STATIONARY_START,
        "advice_grid": {"first": ADVICE_GRID[0], "last": ADVICE_GRID[1], "points": ADVICE_GRID[2]},
        "methods": {
            N4SID: "msbook.fit.identification.identify(y, max_order=6)",
            ML: "statsmodels ARIMA(n, 0, n), trend='n', on y - mean(y), fit(cov_type='none')",
        },
        "libraries": {name: version(name) for name in ("nfoursid", "statsmodels")},
        "scores": SCORES,
    }


def maximum_likelihood(outputs: np.ndarray) -> tuple[int, LinearSystem]:
    """Maximum likelihood: statsmodels' ARIMA(n, 0, n), n by BIC, as eq. (1).

    Each order n of :data:`ORDERS` is fitted to the demeaned series (an order whose fit fails
    is skipped); the one with the smallest BIC is returned in its state-space form.

    Parameters
    ----------
    outputs : numpy.ndarray, shape (T,)
        The scalar series y_t.

    Returns
    -------
    order : int
        The order n chosen by BIC.
    system : LinearSystem
        Its state-space form: A, B_w and C of the ARIMA model, no input and D_v = 0.
    """
    from statsmodels.tsa.arima.model import ARIMA

    fits = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for n in ORDERS:
            try:
                fits[n] = ARIMA(outputs - outputs.mean(), order=(n, 0, n), trend="n").fit(
                    cov_type="none"
                )
            except (np.linalg.LinAlgError, ValueError):
                continue
    order = min(fits, key=lambda n: fits[n].bic)
    model = fits[order].model
    model.update(fits[order].params)
    ssm = model.ssm
    A = np.asarray(ssm["transition"])
    return order, LinearSystem(
        A=A,
        B=np.zeros((len(A), 0)),
        Bw=np.asarray(ssm["selection"]) * np.sqrt(np.asarray(ssm["state_cov"])[0, 0]),
        C=np.asarray(ssm["design"]),
        Dv=np.zeros((1, 1)),
    )


def subspace(outputs: np.ndarray) -> tuple[int, LinearSystem]:
    """N4SID with BIC: the package's identification (:func:`msbook.fit.identification.identify`).

    Parameters
    ----------
    outputs : numpy.ndarray, shape (T,)
        The scalar series y_t.

    Returns
    -------
    order : int
        The order n chosen by BIC among 1 to max(:data:`ORDERS`).
    system : LinearSystem
        The identified model as eq. (1).
    """
    found = identify(outputs, max_order=max(ORDERS))
    return found.order, found.model.to_system()


METHODS: dict[str, Callable[[np.ndarray], tuple[int, LinearSystem]]] = {
    N4SID: subspace,
    ML: maximum_likelihood,
}


def _advice_grid() -> np.ndarray:
    """The N of the advice comparison."""
    first, last, points = ADVICE_GRID
    return np.geomspace(first, last, int(points))


def _advised(constants: FiniteSampleConstants, lengths: np.ndarray) -> list[str]:
    """The best predictor by B + v / N at each N (the simplest at a tie)."""
    return [best_predictor(constants.expected_loss(float(n)))[0] for n in lengths]


def scores(truth: FiniteSampleConstants, model: FiniteSampleConstants, order: int) -> dict:
    """The errors of ``model``'s constants against ``truth``'s (keys: :data:`SCORES`).

    Parameters
    ----------
    truth : FiniteSampleConstants
        The true system's B(X), v_X and crossovers at H = :data:`HORIZON`.
    model : FiniteSampleConstants
        The identified model's.
    order : int
        The order chosen for the model.

    Returns
    -------
    dict
        {score: error} for every score of :data:`SCORES`; a crossover's error is None where
        the model's curves do not cross.
    """
    errors: dict[str, float | None] = {}
    for first, second in GAPS:
        true_gap = truth.bias[first] - truth.bias[second]
        gap = model.bias[first] - model.bias[second]
        errors[f"gap_{first}-{second}"] = gap / true_gap - 1
    for name in ESTIMATORS:
        errors[f"v_{name}"] = model.reducible_error[name] / truth.reducible_error[name] - 1
    found = {pair_key(*pair): value for pair, value in model.crossovers().items()}
    for pair, value in truth.crossovers().items():
        key = pair_key(*pair)
        errors[f"log_crossover_{key}"] = math.log(found[key] / value) if key in found else None
    lengths = _advice_grid()
    errors["advice_mismatch"] = float(
        np.mean(
            [
                x != y
                for x, y in zip(_advised(model, lengths), _advised(truth, lengths), strict=True)
            ]
        )
    )
    errors["B_SS"] = model.bias["SS"] / truth.bias["SS"] - 1
    errors["true_order_found"] = float(order == TRUE_ORDER)
    return errors


def _summary(values: list[float | None]) -> dict:
    """n, missing, mean error and mean absolute error with their SEs, median absolute error."""
    present = np.array([v for v in values if v is not None], dtype=float)
    n = present.size
    if n == 0:
        return {"n": 0, "missing": len(values)}
    spread = (lambda x: float(np.std(x, ddof=1) / math.sqrt(n))) if n > 1 else (lambda x: None)
    return {
        "n": n,
        "missing": len(values) - n,
        "mean_error": float(present.mean()),
        "se_error": spread(present),
        "mean_abs_error": float(np.abs(present).mean()),
        "se_abs_error": spread(np.abs(present)),
        "median_abs_error": float(np.median(np.abs(present))),
    }


def paired(first: list[float | None], second: list[float | None], signed: bool = False) -> dict:
    """abs(first) - abs(second) where both exist: n, the mean with its SE, the median, mean / SE.

    Parameters
    ----------
    first, second : list of float or None
        The errors of the two methods, per series (None where missing).
    signed : bool
        Compare the values themselves rather than their sizes (for an indicator such as
        true_order_found).

    Returns
    -------
    dict
        "n", the series where both exist, and for n >= 2 "mean_difference", "se",
        "median_difference" and "mean_over_se" (None where se = 0).
    """
    pairs = [(x, y) for x, y in zip(first, second, strict=True) if x is not None and y is not None]
    n = len(pairs)
    if n < 2:
        return {"n": n}
    size = (lambda v: v) if signed else abs
    difference = np.array([size(x) - size(y) for x, y in pairs])
    se = float(np.std(difference, ddof=1) / math.sqrt(n))
    mean = float(difference.mean())
    return {
        "n": n,
        "mean_difference": mean,
        "se": se,
        "median_difference": float(np.median(difference)),
        "mean_over_se": mean / se if se > 0 else None,
    }


def _truth_summary(truth: FiniteSampleConstants) -> dict:
    """The true system's constants, gaps, crossovers and advice."""
    return {
        "bias": truth.bias,
        "variance": truth.reducible_error,
        "gaps": {f"{x}-{y}": truth.bias[x] - truth.bias[y] for x, y in GAPS},
        "crossovers": {pair_key(*pair): value for pair, value in truth.crossovers().items()},
        "best_by_length": [
            [name, low, None if math.isinf(high) else high]
            for name, low, high in best_by_length(truth)
        ],
    }


def compare(
    index: int, a: float, length: int, replicates: int, seed: int, progress: bool = False
) -> dict:
    """Both methods on ``replicates`` series of length T of the misspecified system at a.

    Parameters
    ----------
    index : int
        k, the case's key: ``jax.random.fold_in(jax.random.key(seed), k)``.
    a : float
        The pole of :func:`msbook.models.systems.misspecified_system`.
    length : int
        T, the rows of each series.
    replicates : int
        The series.
    seed : int
        The run's seed.
    progress : bool
        A progress bar over the series.

    Returns
    -------
    dict
        "a", "T", "truth" (the true system's constants, gaps, crossovers and advice),
        "methods" (per method: orders, failures, fit times, per score n, missing, the mean
        error and mean absolute error with their standard errors and the median absolute
        error, and the errors per series) and "paired" (per score, :func:`paired`).
    """
    system = misspecified_system(a)
    truth = finite_sample_constants(system, HORIZON, stationary_start=STATIONARY_START)
    key = jax.random.fold_in(jax.random.key(seed), index)
    data = np.asarray(simulate(system, key, replicates, length, STATIONARY_START).outputs)
    per_series: dict[str, dict[str, list]] = {
        name: {"order": [], "seconds": [], "failure": [], **{s: [] for s in SCORES}}
        for name in METHODS
    }
    for i in tqdm(range(replicates), desc=f"a = {a}, T = {length}", disable=not progress):
        for name, method in METHODS.items():
            record = per_series[name]
            start = time.perf_counter()
            order: int | None = None
            errors: dict[str, float | None] = dict.fromkeys(SCORES)
            failure = None
            try:
                order, found = method(data[i, :, 0])
            except (ValueError, np.linalg.LinAlgError, RuntimeError) as error:
                failure = f"fit: {error!r}"
            record["seconds"].append(time.perf_counter() - start)
            if order is not None:  # the fit succeeded
                try:
                    constants = finite_sample_constants(found, HORIZON, STATIONARY_START)
                    errors = scores(truth, constants, order)
                except (ValueError, np.linalg.LinAlgError, RuntimeError) as error:
                    failure = f"constants: {error!r}"
            record["order"].append(order)
            record["failure"].append(failure)
            for score in SCORES:
                record[score].append(errors.get(score))
    methods = {}
    for name, record in per_series.items():
        methods[name] = {
            "true_order_found": sum(o == TRUE_ORDER for o in record["order"]),
            "orders": record["order"],
            "failures": [f for f in record["failure"] if f is not None],
            "median_seconds": float(np.median(record["seconds"])),
            "total_seconds": float(np.sum(record["seconds"])),
            "scores": {score: _summary(record[score]) for score in SCORES},
            "per_series": {score: record[score] for score in SCORES},
        }
    comparison = {
        score: paired(
            per_series[N4SID][score], per_series[ML][score], signed=score == "true_order_found"
        )
        for score in SCORES
    }
    return {
        "a": a,
        "T": length,
        "truth": _truth_summary(truth),
        "methods": methods,
        "paired": comparison,
    }


SCHEMA = {
    "config": "the run's configuration (cases, orders, replicates, seed, horizon, ...)",
    "cases[k]": "a, T, truth (bias, variance, gaps, crossovers, best_by_length of the true "
    "system), methods, paired, seconds (the case's compute time)",
    "cases[k].methods[name]": "true_order_found (count), orders (per series), failures, "
    "median_seconds and total_seconds (the fits of all orders and the BIC, per series), "
    "scores[score] (n, missing, mean_error, se_error, mean_abs_error, se_abs_error, "
    "median_abs_error), per_series[score] (the error on each series, None where missing)",
    "cases[k].paired[score]": f"|error of {N4SID}| - |error of {ML}| on the series where both "
    "exist (true_order_found: found by N4SID - found by ML): n, mean_difference, se, "
    "median_difference, mean_over_se; a positive difference means ML is the more accurate",
}


def compare_case(
    index: int, seed: int = SEED, replicates: int = REPLICATES, progress: bool = False
) -> dict:
    """Case ``index`` of :data:`CASES`, as stored: :func:`compare` and its compute seconds.

    Parameters
    ----------
    index : int
        k, the case's position in :data:`CASES` and its key.
    seed : int
        The run's seed.
    replicates : int
        Series per case.
    progress : bool
        A progress bar over the series.

    Returns
    -------
    dict
        :func:`compare`'s dict with "seconds", the case's compute time.
    """
    import statsmodels.tsa.arima.model  # noqa: F401  (imported here, not inside the first timing)

    a, length = CASES[index]
    start = time.perf_counter()
    result = compare(index, a, length, replicates, seed, progress)
    return {**result, "seconds": time.perf_counter() - start}
