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

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import jax
import numpy as np
from tqdm.auto import tqdm

from msbook.experiments.series_file import Series
from msbook.experiments.series_file import read_series as read_series  # its former home
from msbook.fit.identification import identify
from msbook.models.lags import bic_lag_order, check_lags, minimum_lagged_length
from msbook.models.predictors import ESTIMATORS
from msbook.models.simulation import dataset_keys, simulate_from_keys
from msbook.models.systems import LinearSystem
from msbook.theory import advice
from msbook.theory.lagged import lagged_advice

__all__ = [
    "ADVICE_WORK_LIMIT",
    "BACKTEST_MIN_WINDOWS",
    "BACKTEST_ORIGINS",
    "BOOTSTRAP_CHUNK_BYTES",
    "BOOTSTRAP_QUANTILES",
    "DECISION_RULE",
    "IDENTIFIED_UNITS",
    "LOSS_ENTRIES",
    "LOSS_SCALE_RANGE",
    "MAX_CELLS",
    "MAX_INPUTS",
    "MAX_OUTPUTS",
    "MAX_ROWS",
    "REFIT_SHARE_MEANING",
    "SIMULATION_DATASETS",
    "advise_from_series",
    "backtest",
    "bootstrap_advice",
    "bootstrap_chunk",
    "bootstrap_systems",
    "bootstrap_warnings",
    "decide",
    "json_ready",
    "largest_horizon",
    "read_series",
    "simulation_by_length",
]

BOOTSTRAP_QUANTILES = (0.05, 0.5, 0.95)
"""The quantiles of each bootstrap N* in the report."""
REFIT_SHARE_MEANING = (
    "share of refits of the identified model naming each predictor best; "
    "not the probability that it wins out of sample"
)
"""What ``refit_share`` of :func:`bootstrap_advice` is, stated in its report."""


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
    u_t ~ N(0, I)), identified again by the same rule and mapped into eq. (1). The replicates
    are simulated in chunks of at most :data:`BOOTSTRAP_CHUNK_BYTES` (:func:`bootstrap_chunk`),
    replicate i from the i-th key of ``jax.random.split(key, replicates)`` at any chunk size, as
    :func:`msbook.models.simulation.simulate` draws it.

    Parameters
    ----------
    identified_system : LinearSystem
        The identified model in eq. (1) form.
    samples : int
        T, the rows of each simulated series (those of the recorded series).
    replicates : int
        The number of refits.
    seed : int
        Seed of ``jax.random.key``.
    order : int or None
        The model order of :func:`msbook.fit.identification.identify` (None: chosen by its
        rule, up to ``max_order``).
    max_order : int
        The largest order the rule considers.
    progress : bool
        A progress bar over the refits (on stderr).

    Returns
    -------
    list of LinearSystem or None
        One refit per replicate, in order; None where the identification fails.
    """
    keys = dataset_keys(jax.random.key(seed), replicates)
    chunk = bootstrap_chunk(identified_system, samples)

    def refit(series: tuple[np.ndarray, np.ndarray]) -> LinearSystem | None:
        outputs, inputs = series
        try:
            model = identify(
                outputs, inputs if inputs.shape[1] else None, order=order, max_order=max_order
            )
            return model.model.to_system()
        except ValueError:
            return None

    systems: list = []
    bar = tqdm(total=replicates, desc="bootstrap", disable=not progress)
    # NumPy's factorisations release the GIL: two threads refit two series at once, in order
    with bar, ThreadPoolExecutor(max_workers=2) as pool:
        for start in range(0, replicates, chunk):
            data = simulate_from_keys(identified_system, keys[start : start + chunk], samples, True)
            series = list(zip(np.asarray(data.outputs), np.asarray(data.inputs), strict=True))
            del data  # the states too: only the chunk's outputs and inputs stay
            for system in pool.map(refit, series):
                systems.append(system)
                bar.update()
    return systems


BOOTSTRAP_CHUNK_BYTES = 200_000_000
"""The most memory (bytes) that one chunk of bootstrap series is simulated in."""


def bootstrap_chunk(system: LinearSystem, samples: int) -> int:
    """Replicates simulated at once within :data:`BOOTSTRAP_CHUNK_BYTES` (at least one).

    A replicate of T rows holds its draws, states, inputs and outputs, and XLA's intermediates
    beside them: taken as 32 (T + 1) (2 d_x + 2 d_u + d_y + d_w + d_v) bytes, four times the
    values named (measured: 781 MB at the peak for two replicates of 3 10^5 rows with
    d_x = d_w = 10, d_y = 4, d_u = 0, against 730 MB by this count).

    Parameters
    ----------
    system : LinearSystem
        The simulated system.
    samples : int
        T, the rows of each replicate.

    Returns
    -------
    int
        The replicates of one chunk.
    """
    dims = 2 * system.state_dim + 2 * system.input_dim + system.output_dim
    dims += system.Bw.shape[1] + system.Dv.shape[1]
    return max(1, int(BOOTSTRAP_CHUNK_BYTES // (32 * (samples + 1) * dims)))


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
        refits that name each predictor best or tied with the best,
        :func:`msbook.theory.advice.tie_slack`, in steps of ``resolution``: a tie counts
        for each tied predictor, so the shares can sum to more than 1), ``tied_share`` (the
        share of successful refits with a tie), ``resolution`` (1 / the successful refits;
        None if none succeeded), ``meaning`` (``REFIT_SHARE_MEANING``) and ``crossovers``
        {pair: {"share": of the successful refits in which the pair crosses, "quantiles": of
        N* over those refits, or None}}, also as ``crossover_N`` (deprecated,
        :data:`msbook.theory.advice.DEPRECATED_KEYS`).
    """
    best = dict.fromkeys(ESTIMATORS, 0)
    tied = 0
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
        for name in (report.best, *report.tied_with):  # a tie counts for each tied predictor
            best[name] += 1
        tied += bool(report.tied_with)
        for pair, value in report.crossovers.items():
            crossings[pair].append(value)
    succeeded = len(systems) - failed
    done = max(succeeded, 1)
    crossovers = {
        pair: {"share": len(values) / done, "quantiles": _quantiles(values)}
        for pair, values in crossings.items()
    }
    return {
        "replicates": len(systems),
        "failed": failed,
        "seed": seed,
        "refit_share": {name: count / done for name, count in best.items()},
        "tied_share": tied / done,
        "resolution": 1 / succeeded if succeeded else None,
        "meaning": REFIT_SHARE_MEANING,
        "crossovers": crossovers,
        "crossover_N": crossovers,  # deprecated (advice.DEPRECATED_KEYS)
    }


def bootstrap_warnings(bootstrap: dict, best: str, decided_by: str) -> list[str]:
    """A warning where most refits name another predictor than ``best``, saying why they differ.

    Parameters
    ----------
    bootstrap : dict
        :func:`bootstrap_advice`.
    best, decided_by : str
        The report's ``best`` and the evidence that decided it (:func:`decide`).

    Returns
    -------
    list of str
        One warning if a predictor other than ``best`` has a refit share above one half and
        above ``best``'s, else none.
    """
    shares = bootstrap["refit_share"]
    if bootstrap["resolution"] is None:
        return []
    top = max(shares[name] for name in ESTIMATORS if name != best)
    if top <= 0.5 or top <= shares[best]:
        return []
    rivals = " and ".join(name for name in ESTIMATORS if name != best and shares[name] == top)
    why = (
        f"the {decided_by} and the identified model disagree"
        if decided_by != "theory"
        else "the point estimate of the model sits where a small change of the model changes "
        "the answer"
    )
    return [
        f"best ({best}) follows the {decided_by}; the refits of the identified model name "
        f"{rivals} in {top:.0%} of refits ({best} in {shares[best]:.0%}; "
        f"identification_bootstrap.refit_share): {why}, so the answer at this N is not firm"
    ]


DECISION_RULE = (
    "the backtest on the series' own past where its winner is clear; else the simulation of "
    "the identified model where it runs (by default wherever N is below reliable_from_N, or "
    "with --monte-carlo); else the 1/N theory"
)
"""How ``best`` follows from the three pieces of evidence (reported as ``decision_rule``)."""
SIMULATION_DATASETS = 200
"""Datasets of the default simulation below the reliable length (``advise --data``)."""


def simulation_by_length(
    system: LinearSystem, horizon: int, lengths, datasets: int, seed: int, progress: bool = False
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
    progress : bool
        A progress bar over the simulation's chunks (on stderr).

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
        system, horizon, lengths, datasets, seed, True, mean="estimated", progress=progress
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
    lags: int = 1,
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
    lags : int
        p, the lag order of the predictors (:func:`msbook.experiments.rolling_origin.
        rolling_origin`).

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
        lags=lags,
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
    lags: int | str = 1,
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

    Everything runs on the series in standardised units (the outputs centred and divided by
    one overall scale, each input by its own), so the advice does not depend on the data's
    units, and every loss is reported in the outputs' units squared (``loss_units``). Its size
    is checked first, against :data:`MAX_OUTPUTS`, :data:`MAX_INPUTS`, :data:`MAX_ROWS`,
    :data:`MAX_CELLS` and :data:`ADVICE_WORK_LIMIT`.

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
    lags : int or "auto"
        p, the lag order of the predictors (:mod:`msbook.models.lags`), or "auto": the order
        of least BIC of the one-step ARX(p) fit, p = 1..:data:`msbook.models.lags.MAX_LAGS`
        (``lag_selection`` says which). At p > 1 the theory is the p-lag one of the
        identified model (:func:`msbook.theory.lagged.lagged_advice`: stationary start, the
        mean known), the backtest fits the predictors at p lags, and neither the simulation
        nor the identification bootstrap runs (they are those of p = 1).

    Returns
    -------
    dict
        The theory's report (:meth:`msbook.theory.advice.Advice.to_json`, with the estimated
        mean) with "best", "decided_by", "decision" (:func:`decide`), "decision_rule",
        "monte_carlo" and "backtest" (null where they did not run), "identified" (with the
        units of its model: the outputs' mean and scale, the inputs' means and scales),
        "identification_bootstrap" and "loss_units".

    Raises
    ------
    ValueError
        On a series beyond the size limits, with a constant column, too short for the order
        and horizon, an unstable identified model or one outside the paper's assumptions, or
        N outside [the minimum length, T].

    Examples
    --------
    The example series at H = 2, with the cheapest options (no identification bootstrap, no
    backtest): N is the whole series, beyond the reliable length, so the theory decides.

    >>> import msbook as ms
    >>> series = ms.read_series(ms.example_csv())
    >>> report = ms.advise_series(series, 2, bootstrap=0, with_backtest=False)
    >>> report["decided_by"], report["best"] in ("SS", "I", "MS"), report["N"]
    ('theory', True, 7980)
    """
    _check_size(series, horizon)
    samples = series.outputs.shape[0]
    length = samples if length is None else int(length)
    if length > samples:
        raise ValueError(f"N = {length} exceeds the {samples} rows of the data")
    series, units = _standardise(series)  # in the units below, nothing squared overflows
    inputs = series.inputs if series.inputs.shape[1] else None
    lag_order, lag_selection = _lag_order(series.outputs, inputs, lags)
    _check_lagged_length(series, horizon, length, lag_order)
    identified = identify(series.outputs, inputs, order=order, max_order=max_order)
    system = identified.model.to_system()
    if lag_order == 1:
        report = advice.advise(
            system, horizon, length, stationary_start=True, mean="estimated"
        ).to_json()
    else:
        report = lagged_advice(system, horizon, length, lag_order)
        if bootstrap > 0 or monte_carlo is not None:
            report["notes"].append(
                f"at p = {lag_order} lags neither the identification bootstrap nor the simulation "
                "runs: the decision rests on the backtest and the p-lag theory"
            )
        bootstrap, monte_carlo = 0, None
    report["lags"] = lag_order
    report["lag_selection"] = lag_selection
    report["identified"] = identified.report()
    report["identified"].update(units.to_json())
    report["identified"]["output_names"] = list(series.output_names)
    report["identified"]["input_names"] = list(series.input_names)
    report["warnings"].extend(_input_warnings(series.inputs, series.input_names))
    with ThreadPoolExecutor(max_workers=1) as pool:
        # the refits (NumPy) run beside the simulation and the backtest (XLA)
        refits = None
        if bootstrap > 0:
            refits = pool.submit(
                bootstrap_systems, system, samples, bootstrap, seed, order, max_order, progress
            )
        simulation = None
        if lag_order == 1 and (monte_carlo is not None or length < report["reliable_length"]):
            datasets = SIMULATION_DATASETS if monte_carlo is None else monte_carlo
            by_length = simulation_by_length(system, horizon, [length], datasets, seed, progress)
            simulation = by_length[length]
        scores = None
        if with_backtest:
            scores = backtest(series.outputs, inputs, horizon, length, lags=lag_order)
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
        report["warnings"].extend(
            bootstrap_warnings(
                report["identification_bootstrap"], decision["best"], decision["decided_by"]
            )
        )
    report["loss_units"] = units.loss_units
    if not units.losses_in_data_units:
        report["warnings"].append(
            f"the outputs' scale ({units.output_scale:.3g}) squared is beyond floating point: "
            "every loss is in units of identified.output_scale squared"
        )
    return _in_data_units(report, units.loss_factor)


def _lag_order(outputs: np.ndarray, inputs: np.ndarray | None, lags: int | str):
    """The lag order p and how it was chosen: {"method": "user"} or {"method": "BIC", ...}."""
    if isinstance(lags, str):
        if lags != "auto":
            raise ValueError(f"lags must be an integer from 1 to 10 or 'auto', got {lags!r}")
        chosen, bic = bic_lag_order(outputs, inputs)
        return chosen, {"method": "BIC", "bic": {str(p): value for p, value in bic.items()}}
    return check_lags(lags), {"method": "user"}


def _check_lagged_length(series: Series, horizon: int, length: int, lags: int) -> None:
    """ValueError where N is too short for the regressions at p lags."""
    d_y, d_u = series.outputs.shape[1], series.inputs.shape[1]
    smallest = minimum_lagged_length(d_y, d_u, horizon, lags)
    if lags > 1 and length < smallest:
        raise ValueError(
            f"N must be at least {smallest} for H = {horizon} at p = {lags} lags with {d_y} "
            f"outputs and {d_u} inputs (the Gram matrices are singular below), got {length}"
        )


def _input_warnings(inputs: np.ndarray, names: tuple[str, ...] | None = None) -> list[str]:
    """Eq. (1) draws u_t i.i.d.; a clearly autocorrelated input makes the advice approximate.

    Parameters
    ----------
    inputs : numpy.ndarray, shape (T, d_u)
        The inputs (in any units: the lag-1 correlation is that of the standardised column).
    names : tuple of str, optional
        The inputs' column names (default: their positions).

    Returns
    -------
    list of str
        One warning per clearly autocorrelated input.
    """
    warnings = []
    samples = inputs.shape[0]
    for column in range(inputs.shape[1]):
        u = inputs[:, column] - inputs[:, column].mean()
        u = u / np.max(np.abs(u))  # a product of two entries neither overflows nor underflows
        lag_one = float(u[1:] @ u[:-1] / (u @ u))
        if abs(lag_one) > 3 / math.sqrt(samples):
            label = repr(names[column]) if names else str(column)
            warnings.append(
                f"input {label} is autocorrelated (lag-1 correlation {lag_one:.2f}); the "
                "theory assumes i.i.d. inputs, so its numbers for this input are approximate"
            )
    return warnings


MAX_OUTPUTS = 10
"""The most output columns d_y of ``advise --data``: the closed-form advice of one model grows
as about d_y^5.5 at a given H (:func:`_advice_work`), 20 s for 10 outputs at H = 5, so 20
outputs would take half an hour."""
MAX_INPUTS = 20
"""The most input columns d_u of ``advise --data``."""
MAX_ROWS = 1_000_000
"""The most rows T of ``advise --data``."""
MAX_CELLS = 4_000_000
"""The most values T (d_y + d_u) of ``advise --data``: the identification's Hankel matrices
and each bootstrap refit hold about 2 (i + 1) (d_y + d_u) T values (i the block rows)."""
ADVICE_WORK_LIMIT = 48_000_000
"""The largest :func:`_advice_work` of ``advise --data``, where the closed-form advice of one
identified model (:func:`msbook.theory.advice.advise` with the estimated mean) takes about a
minute on one core. Calibrated on twelve timings, (d_y, d_u, H) from (1, 5, 20) to (10, 0, 10),
0.3 s to 136 s: their time over their work, 3.5e-7 to 2.7e-6 s, has its upper quartile at
1.25e-6 s, and 60 s / 1.25e-6 s is this limit (e.g. H <= 7 for 10 outputs, H <= 34 for 5,
H <= 20 for 2 outputs and 10 inputs)."""


def _advice_work(outputs: int, inputs: int, horizon: int) -> float:
    """d_y^2 (d_y + d_u)^3.5 H^2.5: how the closed-form advice's time grows (fitted).

    Parameters
    ----------
    outputs, inputs : int
        d_y and d_u.
    horizon : int
        H.

    Returns
    -------
    float
        The work, compared with :data:`ADVICE_WORK_LIMIT`.
    """
    return float(outputs**2 * (outputs + inputs) ** 3.5 * horizon**2.5)


def largest_horizon(outputs: int, inputs: int = 0) -> int:
    """The largest H that ``advise --data`` advises at for d_y outputs and d_u inputs.

    Parameters
    ----------
    outputs, inputs : int
        d_y and d_u.

    Returns
    -------
    int
        The largest H with :func:`_advice_work` <= :data:`ADVICE_WORK_LIMIT` (0 if none).
    """
    horizon = 0
    while _advice_work(outputs, inputs, horizon + 1) <= ADVICE_WORK_LIMIT:
        horizon += 1
    return horizon


def _check_size(series: Series, horizon: int | None = None) -> None:
    """Refuse, before any work, a series too large to advise on.

    Parameters
    ----------
    series : Series
        The recorded series.
    horizon : int, optional
        H, checked against :func:`largest_horizon` of the series' outputs and inputs.

    Raises
    ------
    ValueError
        One line, naming the limit: :data:`MAX_OUTPUTS`, :data:`MAX_INPUTS`,
        :data:`MAX_ROWS`, :data:`MAX_CELLS` or :data:`ADVICE_WORK_LIMIT`.
    """
    samples, d_y = series.outputs.shape
    d_u = series.inputs.shape[1]
    if d_y > MAX_OUTPUTS:
        raise ValueError(
            f"the series has {d_y} output columns, more than the {MAX_OUTPUTS} advised on; "
            "name fewer with --outputs"
        )
    if d_u > MAX_INPUTS:
        raise ValueError(
            f"the series has {d_u} input columns, more than the {MAX_INPUTS} advised on"
        )
    if samples > MAX_ROWS:
        raise ValueError(
            f"the series has {samples:,} rows, more than the {MAX_ROWS:,} advised on; pass a "
            "part of it"
        )
    if samples * (d_y + d_u) > MAX_CELLS:
        raise ValueError(
            f"the series has {samples:,} rows of {d_y + d_u} columns, more than the "
            f"{MAX_CELLS:,} values advised on; pass a part of it, or fewer columns"
        )
    largest = None if horizon is None else largest_horizon(d_y, d_u)
    if largest is not None and horizon is not None and horizon > largest:
        raise ValueError(
            f"H = {horizon} with {d_y} outputs and {d_u} inputs is more than the closed-form "
            "advice computes in about a minute (it grows as d_y^2 (d_y + d_u)^3.5 H^2.5): at most "
            f"H = {largest} for this series"
        )


LOSS_SCALE_RANGE = (1e-150, 1e150)
"""Output scales whose square, times a loss of the standardised series, stays a normal float:
within it losses are reported in the data's units, outside it in units of the scale squared."""


@dataclass(frozen=True)
class _Units:
    """The standardisation of a series, in which everything but the report is computed.

    y = output_mean + output_scale y' and u = input_mean + input_scale u', where y' and u' are
    the series that the identification, the theory, the simulation and the backtest see.

    Attributes
    ----------
    output_mean : numpy.ndarray, shape (d_y,)
        The outputs' means.
    output_scale : float
        One scale for every output: the root mean square of the centred outputs, so that the
        outputs keep their relative scales (the H-step loss sums over them).
    input_mean, input_scale : numpy.ndarray, shape (d_u,)
        Each input's mean and standard deviation.
    """

    output_mean: np.ndarray
    output_scale: float
    input_mean: np.ndarray
    input_scale: np.ndarray

    @property
    def losses_in_data_units(self) -> bool:
        """Whether output_scale^2 is a normal float (:data:`LOSS_SCALE_RANGE`)."""
        low, high = LOSS_SCALE_RANGE
        return bool(low <= self.output_scale <= high)

    @property
    def loss_factor(self) -> float:
        """What turns a loss of y' into one of y: output_scale^2 where it is a normal float."""
        return self.output_scale**2 if self.losses_in_data_units else 1.0

    @property
    def loss_units(self) -> str:
        """The units of the reported losses."""
        if self.losses_in_data_units:
            return "the outputs' units squared"
        return "identified.output_scale squared"

    def to_json(self) -> dict:
        """The centring and scales as the report's ``identified`` states them."""
        return {
            "output_mean": self.output_mean.tolist(),
            "output_scale": float(self.output_scale),
            "input_mean": self.input_mean.tolist(),
            "input_scale": self.input_scale.tolist(),
            "units": IDENTIFIED_UNITS,
        }


IDENTIFIED_UNITS = (
    "the identified model (innovations_form, system) is that of the standardised series "
    "(y - output_mean) / output_scale and (u - input_mean) / input_scale; the losses are in "
    "loss_units"
)
"""What ``identified.units`` of ``advise --data`` says."""


def _centre_and_scale(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each column's mean, the centred columns divided by their peaks, and the peaks.

    Dividing by the largest magnitude first keeps every entry within [-1, 1], so that nothing
    computed from them (a mean, a square) overflows or vanishes.
    """
    peak = np.max(np.abs(values), axis=0)
    peak = np.where(peak > 0, peak, 1.0)
    unit = values / peak  # entries within [-1, 1]: their squares neither overflow nor vanish
    mean = unit.mean(axis=0)
    centred = unit - mean
    return mean * peak, centred, peak


def _standardise(series: Series) -> tuple[Series, _Units]:
    """The series in standardised units, and the units (:class:`_Units`).

    The outputs are centred and divided by one overall scale, the root mean square of all
    centred outputs; each input is centred and divided by its standard deviation. The
    predictors, the theory and the simulation are equivariant to these changes, so the advice
    does not depend on the data's units.

    Parameters
    ----------
    series : Series
        The recorded series.

    Returns
    -------
    tuple of Series and _Units
        The standardised series (its names unchanged) and its units.

    Raises
    ------
    ValueError
        If a column is constant.
    """
    for kind, values, names in (
        ("output", series.outputs, series.output_names),
        ("input", series.inputs, series.input_names),
    ):
        constant = np.flatnonzero(np.ptp(values, axis=0) == 0) if len(values) else np.zeros(0, int)
        if len(constant):
            raise ValueError(f"{kind} column {names[int(constant[0])]!r} is constant")
    output_mean, centred, peak = _centre_and_scale(series.outputs)
    top = np.max(peak)
    centred = centred * (peak / top)  # every output in the units of the largest
    rms = float(np.sqrt(np.mean(centred**2)))
    outputs = centred / rms
    input_mean, centred_inputs, input_peak = _centre_and_scale(series.inputs)
    input_rms = np.sqrt(np.mean(centred_inputs**2, axis=0))
    inputs = centred_inputs / input_rms
    units = _Units(output_mean, float(rms * top), input_mean, input_rms * input_peak)
    standardised = Series(outputs, inputs, series.output_names, series.input_names)
    return standardised, units


LOSS_ENTRIES = ("bias", "reducible_error", "expected_loss", "regret", "start_up_term")
"""The entries {SS, I, MS} of the theory's report that are losses (or losses times N).

The deprecated keys of :data:`msbook.theory.advice.DEPRECATED_KEYS` whose new name is one of
these are scaled with them (:func:`_in_data_units`)."""


def _in_data_units(report: dict, factor: float) -> dict:
    """``report`` with every loss multiplied by ``factor`` (output_scale^2: the data's units).

    Parameters
    ----------
    report : dict
        The report of :func:`advise_from_series`, its losses of the standardised series.
    factor : float
        :attr:`_Units.loss_factor`.

    Returns
    -------
    dict
        The same report (changed in place): the theory's :data:`LOSS_ENTRIES`, the
        simulation's expected losses and the backtest's losses and differences scaled.
    """

    def scaled(value):
        return None if value is None else value * factor

    deprecated = [old for old, new in advice.DEPRECATED_KEYS.items() if new in LOSS_ENTRIES]
    for entry in (*LOSS_ENTRIES, *deprecated):
        report[entry] = {x: scaled(v) for x, v in report[entry].items()}
    if report.get("monte_carlo") is not None:
        for loss in report["monte_carlo"]["expected_loss"].values():
            loss.update({k: scaled(v) for k, v in loss.items()})
    if report.get("backtest") is not None:
        for loss in report["backtest"]["loss"].values():
            loss.update({k: scaled(v) for k, v in loss.items()})
        for difference in report["backtest"]["difference"].values():
            for key in ("mean", "block_mean", "standard_error"):
                difference[key] = scaled(difference[key])
    return report
