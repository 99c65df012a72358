"""``msbook advise --data``: from a recorded series to a recommendation, and what decided it.

Three pieces of evidence at the user's N and H, side by side:

* the 1/N theory (:func:`msbook.theory.advice.advise`) of the identified model
  (:func:`msbook.fit.identification.identify`, mapped into eq. (1)) at stationarity, with the
  mean estimated by each window's own mean, as the data are fitted;
* the finite-N simulation of that model (:func:`simulation_by_length`), by default wherever N is
  below the length from which the expansion is reliable;
* a backtest on the series itself (:func:`backtest`): SS, I and MS fitted on rolling windows of
  N rows and scored on the rows that follow, with a paired test calibrated for overlapping
  windows, where the series holds at least five disjoint windows of N + H.

``best`` follows :data:`DECISION_RULE` and ``decided_by`` names the evidence that decided. The
identification bootstrap (:func:`bootstrap_advice`) refits series simulated from the
identified model and reports the share of refits naming each predictor: how stable the
model-based answer is under identification error, not a probability that a predictor wins.
"""

from __future__ import annotations

import csv
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import jax
import numpy as np
from tqdm.auto import tqdm

from msbook.fit.estimators import ESTIMATORS
from msbook.fit.identification import identify
from msbook.models.simulation import simulate
from msbook.models.systems import LinearSystem
from msbook.theory import advice

BOOTSTRAP_QUANTILES = (0.05, 0.5, 0.95)
"""The quantiles of each bootstrap N* in the report."""
REFIT_SHARE_MEANING = (
    "share of refits of the identified model naming each predictor best; "
    "not the probability that it wins out of sample"
)
"""What ``refit_share`` of :func:`bootstrap_advice` is, stated in its report."""


@dataclass(frozen=True)
class Series:
    """A recorded series: outputs y_t and inputs u_t, t = 1..T, with their column names."""

    outputs: np.ndarray
    inputs: np.ndarray
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]


def read_series(path: str | Path, input_names: tuple[str, ...] = ()) -> Series:
    """Read a CSV file: one header row, one numeric column per signal.

    Columns named in ``input_names`` are inputs; all others are outputs.

    Raises
    ------
    ValueError
        If the file cannot be read, has no rows, a cell is missing or not a number, a name in
        ``input_names`` is not a column, or no column is left for the outputs.
    """
    try:
        with open(path, newline="") as handle:
            rows = list(csv.reader(handle))
    except OSError as error:
        raise ValueError(f"data file {str(path)!r} cannot be read: {error.strerror}") from None
    except (UnicodeDecodeError, csv.Error) as error:
        raise ValueError(f"data file {str(path)!r} is not a CSV text file: {error}") from None
    rows = [row for row in rows if row]
    if len(rows) < 2:
        raise ValueError(f"data file {str(path)!r} needs a header row and at least one data row")
    header = [name.strip() for name in rows[0]]
    if len(set(header)) != len(header) or "" in header:
        raise ValueError("the header row must name every column once")
    unknown = [name for name in input_names if name not in header]
    if unknown:
        raise ValueError(f"--inputs: no column named {unknown[0]!r} (columns: {', '.join(header)})")
    values = np.empty((len(rows) - 1, len(header)))
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ValueError(f"line {line} has {len(row)} cells, the header {len(header)}")
        for column, cell in enumerate(row):
            if not cell.strip():
                raise ValueError(f"line {line}, column {header[column]!r}: missing value")
            try:
                values[line - 2, column] = float(cell)
            except ValueError:
                raise ValueError(
                    f"line {line}, column {header[column]!r}: {cell.strip()!r} is not a number"
                ) from None
    if not np.all(np.isfinite(values)):
        raise ValueError("the data have non-finite values (nan or inf)")
    outputs = [i for i, name in enumerate(header) if name not in input_names]
    if not outputs:
        raise ValueError("every column is an input: at least one output column is needed")
    inputs = [header.index(name) for name in input_names]
    return Series(
        outputs=values[:, outputs],
        inputs=values[:, inputs],
        output_names=tuple(header[i] for i in outputs),
        input_names=tuple(input_names),
    )


def _quantiles(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    return {f"q{round(100 * q):02d}": float(np.quantile(values, q)) for q in BOOTSTRAP_QUANTILES}


def bootstrap_systems(
    identified_system,
    samples: int,
    replicates: int,
    seed: int,
    order: int | None,
    max_order: int,
    progress: bool = False,
) -> list:
    """Refits of series simulated from the identified model (None where a refit fails).

    Each replicate is a stationary series of ``samples`` rows of ``identified_system`` (inputs
    u_t ~ N(0, I)), identified again by the same rule and mapped into eq. (1).
    """
    data = simulate(identified_system, jax.random.key(seed), replicates, samples, True)

    def refit(i: int) -> LinearSystem | None:
        inputs = np.asarray(data.inputs[i])
        try:
            model = identify(
                np.asarray(data.outputs[i]),
                inputs if inputs.shape[1] else None,
                order=order,
                max_order=max_order,
            )
            return model.model.to_system()
        except ValueError:
            return None

    # NumPy's factorisations release the GIL: two threads refit two series at once, in order
    with ThreadPoolExecutor(max_workers=2) as pool:
        refits = pool.map(refit, range(replicates))
        return list(tqdm(refits, total=replicates, desc="bootstrap", disable=not progress))


def bootstrap_advice(systems: list, horizon: int, length: int, seed: int) -> dict:
    """The advice of each refit of the identified model at N: how firm ``best`` and N* are.

    ``systems`` are refits (:func:`bootstrap_systems`): models identified again from series
    simulated from the identified model. Their shares say how often the identification rule,
    applied to data of that model, names each predictor; they are not the probability that a
    predictor wins on new data of the recorded process.

    Parameters
    ----------
    systems : list of LinearSystem or None
        The refits (None where a refit failed).
    horizon, length : int
        H and N.
    seed : int
        The seed of the bootstrap series, recorded in the report.

    Returns
    -------
    dict
        ``replicates`` (refits attempted), ``failed`` (refits that are unstable or whose advice
        cannot be formed), ``seed``, ``refit_share`` {SS, I, MS} (the share of successful
        refits that name each predictor best, in steps of ``resolution``), ``resolution``
        (1 / the successful refits; None if none succeeded), ``meaning``
        (``REFIT_SHARE_MEANING``) and ``crossover_N`` {pair: {"share": of the successful
        refits in which the pair crosses, "quantiles": of N* over those refits, or None}}.
    """
    best = dict.fromkeys(ESTIMATORS, 0)
    crossings: dict[str, list[float]] = {advice.pair_key(*p): [] for p in advice.PAIRS}
    failed = 0
    for system in systems:
        try:
            report = (
                None
                if system is None
                else advice.advise(system, horizon, length, True, mean="estimated")
            )
        except ValueError:
            report = None
        if report is None:
            failed += 1
            continue
        best[report.best] += 1
        for pair, value in report.crossovers.items():
            crossings[pair].append(value)
    succeeded = len(systems) - failed
    done = max(succeeded, 1)
    return {
        "replicates": len(systems),
        "failed": failed,
        "seed": seed,
        "refit_share": {name: count / done for name, count in best.items()},
        "resolution": 1 / succeeded if succeeded else None,
        "meaning": REFIT_SHARE_MEANING,
        "crossover_N": {
            pair: {"share": len(values) / done, "quantiles": _quantiles(values)}
            for pair, values in crossings.items()
        },
    }


DECISION_RULE = (
    "the backtest on the series' own past where its winner is clear; else the simulation of "
    "the identified model where it runs (by default wherever N is below reliable_from_N, or "
    "with --monte-carlo); else the 1/N theory"
)
"""How ``best`` follows from the three pieces of evidence (reported as ``decision_rule``)."""
SIMULATION_DATASETS = 200
"""Datasets of the default simulation below the reliable length (``advise --data``)."""


def simulation_by_length(
    system: LinearSystem, horizon: int, lengths, datasets: int, seed: int
) -> dict[int, dict]:
    """The identified model's expected losses by simulation at each N, with the estimated mean.

    The book's engine (:func:`msbook.experiments.finite_n_checks.monte_carlo_excess_curves`) at
    a stationary start, each simulated window centred by its own mean as the data are: one
    rollout per dataset, fitted on its first N rows at every N.

    Parameters
    ----------
    system : LinearSystem
        The identified model in eq. (1) form.
    horizon : int
        H.
    lengths : sequence of int
        The window lengths N.
    datasets : int
        Simulated rollouts.
    seed : int
        Seed of the rollouts.

    Returns
    -------
    dict of int to dict
        Per N: "datasets", "seed", "expected_loss" {X: {"mean", "standard_error"}}, "best",
        "best_is_clear" (ahead of each other predictor by more than
        :data:`msbook.experiments.finite_n_checks.CLEAR_MARGIN` standard errors of the paired
        difference) and "unconverged_I_fits".
    """
    from msbook.experiments.finite_n_checks import (
        is_clear,
        monte_carlo_excess_curves,
        monte_carlo_expected_losses,
    )
    from msbook.experiments.montecarlo import mean_and_standard_error

    lengths = np.unique(np.asarray(lengths, dtype=int))
    curves = monte_carlo_excess_curves(
        system, horizon, lengths, datasets, seed, True, mean="estimated"
    )
    expected = monte_carlo_expected_losses(curves, system, horizon)
    answers = {}
    for g, length in enumerate(curves.lengths):
        means = {x: float(expected[x][0][g]) for x in ESTIMATORS}
        best = min(ESTIMATORS, key=lambda x: means[x])
        clear = True
        for other in ESTIMATORS:
            if other != best:
                difference = curves.paired_difference(best, other)[:, g]
                clear = clear and is_clear(*mean_and_standard_error(difference))
        answers[int(length)] = {
            "datasets": datasets,
            "seed": seed,
            "expected_loss": {
                x: {"mean": means[x], "standard_error": float(expected[x][1][g])}
                for x in ESTIMATORS
            },
            "best": best,
            "best_is_clear": clear,
            "unconverged_I_fits": int(curves.unconverged[g]),
        }
    return answers


def json_ready(value):
    """``value`` with every non-finite float (NaN, where a test is not possible) as None.

    Parameters
    ----------
    value : object
        Nested dicts, lists and numbers.

    Returns
    -------
    object
        The same structure, JSON without NaN or infinity.
    """
    if isinstance(value, dict):
        return {key: json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


BACKTEST_MIN_WINDOWS = 5
"""The backtest runs where the series holds at least this many disjoint windows of N + H."""
BACKTEST_ORIGINS = 200
"""At most this many forecast times in the backtest (the stride grows with the series)."""


def backtest(
    outputs: np.ndarray,
    inputs: np.ndarray | None,
    horizon: int,
    length: int,
    stride: int | None = None,
) -> dict | None:
    """SS, I and MS on the series' own past: rolling windows of N rows, scored on what follows.

    Forecast times every ``stride`` rows (at most :data:`BACKTEST_ORIGINS` of them); at each,
    the three predictors are fitted on the N rows before it and score their H-step forecasts
    of the next ``stride`` regression samples, so that every row after the first window is
    scored once (:func:`msbook.experiments.rolling_origin.rolling_origin`, whose paired test
    is calibrated for the overlapping windows).

    Parameters
    ----------
    outputs : numpy.ndarray, shape (T, d_y)
        The series.
    inputs : numpy.ndarray, shape (T, d_u), optional
        Its inputs.
    horizon, length : int
        H and N.
    stride : int, optional
        Rows between forecast times (default: the smallest that keeps at most
        :data:`BACKTEST_ORIGINS` of them).

    Returns
    -------
    dict or None
        The summary row of N (:meth:`msbook.experiments.rolling_origin.RollingOrigin.summary`)
        with "stride", "evaluation_length", "forecast_times" and "disjoint_windows"; None
        where the series holds fewer than :data:`BACKTEST_MIN_WINDOWS` disjoint windows.
    """
    from msbook.experiments.rolling_origin import disjoint_windows, rolling_origin

    samples = outputs.shape[0]
    windows = disjoint_windows(samples, length, horizon)
    if windows < BACKTEST_MIN_WINDOWS:
        return None
    if stride is None:
        stride = max(1, math.ceil((samples - length - horizon) / BACKTEST_ORIGINS))
    scores = rolling_origin(
        outputs,
        inputs,
        horizon,
        [length],
        stride + horizon,
        stride,
        largest_length=length,
        batch_size=SIMULATION_DATASETS,  # the simulation's compiled fits of I serve it too
    )
    summary = scores.summary()
    row = dict(summary["by_N"][0])
    row.update(
        stride=stride,
        evaluation_length=stride + horizon,
        forecast_times=len(scores.origins),
        disjoint_windows=windows,
    )
    return json_ready(row)


def decide(theory: dict, simulation: dict | None, scores: dict | None) -> dict:
    """``best`` by :data:`DECISION_RULE` from the theory, the simulation and the backtest.

    Parameters
    ----------
    theory : dict
        :meth:`msbook.theory.advice.Advice.to_json` at N.
    simulation : dict or None
        :func:`simulation_by_length` at N, where it ran.
    scores : dict or None
        The :func:`backtest`, where the series holds enough disjoint windows.

    Returns
    -------
    dict
        "best", "decided_by" ("backtest", "simulation" or "theory"), "clear" (whether the
        deciding evidence makes its winner clear: the backtest's calibrated test, the
        simulation's paired differences by more than 3 standard errors; the theory has no
        standard error, so null) and "evidence" {source: {"best", "clear"}} for every source
        that ran, with "agree" (every source names the same predictor).
    """
    evidence: dict[str, dict] = {"theory": {"best": theory["best"], "clear": None}}
    if simulation is not None:
        evidence["simulation"] = {
            "best": simulation["best"],
            "clear": simulation["best_is_clear"],
        }
    if scores is not None:
        evidence["backtest"] = {"best": scores["best"], "clear": scores["best_is_clear"]}
    if scores is not None and scores["best_is_clear"]:
        source = "backtest"
    elif simulation is not None:
        source = "simulation"
    else:
        source = "theory"
    return {
        "best": evidence[source]["best"],
        "decided_by": source,
        "clear": evidence[source]["clear"],
        "evidence": evidence,
        "agree": len({entry["best"] for entry in evidence.values()}) == 1,
    }


def advise_from_series(
    series: Series,
    horizon: int,
    length: int | None = None,
    order: int | None = None,
    max_order: int = 6,
    bootstrap: int = 20,
    seed: int = 0,
    progress: bool = False,
    monte_carlo: int | None = None,
    with_backtest: bool = True,
) -> dict:
    """The report of ``msbook advise --data``.

    Three pieces of evidence at the user's N, side by side, and ``best`` from them by
    :data:`DECISION_RULE` (``decided_by`` names the one that decided): the 1/N theory of the
    identified model with the estimated mean; that model's simulation (wherever N is below
    its reliable length, or with ``monte_carlo`` datasets at any N); and a backtest on the
    series itself (:func:`backtest`: SS, I and MS fitted on
    rolling windows of N rows and scored on the rows that follow, where the series holds at
    least five disjoint windows of N + H). With ``bootstrap`` > 0, the share of refits of the
    identified model naming each predictor.

    Parameters
    ----------
    series : Series
        The recorded series (:func:`read_series`).
    horizon : int
        H.
    length : int, optional
        N, the length of the windows one would fit on (default: the whole series).
    order, max_order : int
        As in :func:`msbook.fit.identification.identify`.
    bootstrap : int
        Refits of the identified model (0: none).
    seed : int
        Seed of the bootstrap series and of the simulation.
    progress : bool
        Progress bars.
    monte_carlo : int, optional
        Datasets of the simulation, run at any N (default: :data:`SIMULATION_DATASETS`, and
        only below the reliable length).
    with_backtest : bool
        Run the backtest where the series is long enough.

    Returns
    -------
    dict
        The theory's report (:meth:`msbook.theory.advice.Advice.to_json`, with the estimated
        mean) with "best", "decided_by", "decision" (:func:`decide`), "decision_rule",
        "monte_carlo" and "backtest" (null where they did not run), "identified" and
        "identification_bootstrap".

    Raises
    ------
    ValueError
        On a series too short for the order and horizon, an unstable identified model or one
        outside the paper's assumptions, or N outside [the minimum length, T].
    """
    samples = series.outputs.shape[0]
    length = samples if length is None else int(length)
    if length > samples:
        raise ValueError(f"N = {length} exceeds the {samples} rows of the data")
    inputs = series.inputs if series.inputs.shape[1] else None
    identified = identify(series.outputs, inputs, order=order, max_order=max_order)
    system = identified.model.to_system()
    report = advice.advise(
        system, horizon, length, stationary_start=True, mean="estimated"
    ).to_json()
    report["identified"] = identified.report()
    report["identified"]["output_names"] = list(series.output_names)
    report["identified"]["input_names"] = list(series.input_names)
    report["warnings"].extend(_input_warnings(series.inputs))
    with ThreadPoolExecutor(max_workers=1) as pool:
        # the refits (NumPy) run beside the simulation and the backtest (XLA)
        refits = None
        if bootstrap > 0:
            refits = pool.submit(
                bootstrap_systems, system, samples, bootstrap, seed, order, max_order, progress
            )
        simulation = None
        if monte_carlo is not None or length < report["reliable_from_N"]:
            datasets = SIMULATION_DATASETS if monte_carlo is None else monte_carlo
            simulation = simulation_by_length(system, horizon, [length], datasets, seed)[length]
        scores = None
        if with_backtest:
            scores = backtest(series.outputs, inputs, horizon, length)
        systems = None if refits is None else refits.result()
    decision = decide(report, simulation, scores)
    report["theory_best"] = report["best"]
    report.update(
        best=decision["best"],
        decided_by=decision["decided_by"],
        decision=decision,
        decision_rule=DECISION_RULE,
        monte_carlo=simulation,
        backtest=scores,
    )
    if not decision["agree"]:
        named = ", ".join(f"{k}: {v['best']}" for k, v in decision["evidence"].items())
        report["notes"].append(
            f"the evidence disagrees ({named}); best follows the {decision['decided_by']}"
        )
    if systems is not None:
        report["identification_bootstrap"] = bootstrap_advice(systems, horizon, length, seed)
    return report


def _input_warnings(inputs: np.ndarray) -> list[str]:
    """Eq. (1) draws u_t i.i.d.; a clearly autocorrelated input makes the advice approximate."""
    warnings = []
    samples = inputs.shape[0]
    for column in range(inputs.shape[1]):
        u = inputs[:, column] - inputs[:, column].mean()
        lag_one = float(u[1:] @ u[:-1] / (u @ u))
        if abs(lag_one) > 3 / math.sqrt(samples):
            warnings.append(
                f"input {column} is autocorrelated (lag-1 correlation {lag_one:.2f}); the "
                "theory assumes i.i.d. inputs, so its numbers for this input are approximate"
            )
    return warnings
