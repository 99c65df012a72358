"""``msbook advise --data``: from a recorded series to a recommendation, with its firmness.

The series is identified (:func:`msbook.fit.identification.identify`), the identified model is
mapped into eq. (1), and :func:`msbook.theory.advice.advise` answers for it at stationarity (a
recorded series does not start at x_0 = 0). How firm that answer is, given the
identification error, comes from a parametric bootstrap: series of the same length are
simulated from the identified model, identified again by the same rule, and advised again;
the report gives the share of bootstrap models that name each predictor best and the
quantiles of each crossover N*.
"""

from __future__ import annotations

import csv
import math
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
    systems: list[LinearSystem | None] = []
    for i in tqdm(range(replicates), desc="bootstrap", disable=not progress):
        inputs = np.asarray(data.inputs[i])
        try:
            refit = identify(
                np.asarray(data.outputs[i]),
                inputs if inputs.shape[1] else None,
                order=order,
                max_order=max_order,
            )
            systems.append(refit.model.to_system())
        except ValueError:
            systems.append(None)
    return systems


def bootstrap_advice(systems: list, horizon: int, length: int, seed: int) -> dict:
    """The advice of each bootstrap system at N: how firm ``best`` and the crossovers are.

    Returns
    -------
    dict
        ``replicates``, ``failed`` (replicates whose refit is unstable or whose advice cannot
        be formed), ``best_share`` {SS, I, MS} and ``crossover_N`` {pair: {"share", and
        the quantiles of N* where it crosses}}.
    """
    best = dict.fromkeys(ESTIMATORS, 0)
    crossings: dict[str, list[float]] = {advice.pair_key(*p): [] for p in advice.PAIRS}
    failed = 0
    for system in systems:
        try:
            report = None if system is None else advice.advise(system, horizon, length, True)
        except ValueError:
            report = None
        if report is None:
            failed += 1
            continue
        best[report.best] += 1
        for pair, value in report.crossovers.items():
            crossings[pair].append(value)
    done = max(len(systems) - failed, 1)
    return {
        "replicates": len(systems),
        "failed": failed,
        "seed": seed,
        "best_share": {name: count / done for name, count in best.items()},
        "crossover_N": {
            pair: {"share": len(values) / done, "quantiles": _quantiles(values)}
            for pair, values in crossings.items()
        },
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
) -> dict:
    """The report of ``msbook advise --data``.

    The advice for the identified model, the identification, and (``bootstrap`` > 0) how firm
    the advice is.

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
        Bootstrap replicates (0: none).
    seed : int
        Seed of the bootstrap series.
    progress : bool
        A progress bar over the bootstrap replicates.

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
    identified = identify(
        series.outputs,
        series.inputs if series.inputs.shape[1] else None,
        order=order,
        max_order=max_order,
    )
    system = identified.model.to_system()
    report = advice.advise(system, horizon, length, stationary_start=True).to_json()
    report["identified"] = identified.report()
    report["identified"]["output_names"] = list(series.output_names)
    report["identified"]["input_names"] = list(series.input_names)
    report["warnings"].extend(_input_warnings(series.inputs))
    report["notes"].append(
        "the advice is for the identified model at stationarity; 'uncertainty' shows how "
        "firm it is given the identification error (parametric bootstrap)"
    )
    if bootstrap > 0:
        systems = bootstrap_systems(system, samples, bootstrap, seed, order, max_order, progress)
        report["uncertainty"] = bootstrap_advice(systems, horizon, length, seed)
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
