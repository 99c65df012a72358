"""Does ``advise --data`` on the first half of a file name the winner of its second half?

For each CSV file (one header row, one numeric column per output) and each window length N
where the second half holds at least five disjoint windows of N + H: the advice of
:func:`msbook.experiments.data_advice.advise_from_series` given the first half only, against
the winner of SS, I and MS on forecast times in the second half (rolling windows of N rows
ending at each forecast time, which may reach back into the first half, scored on the rows
after it) with its calibrated paired test
(:func:`msbook.experiments.rolling_origin.paired_test`).

    python tools/advice_on_the_future.py FILE.csv [FILE.csv ...] [--H 5] [--lengths 30 60 ...]

prints one JSON line per (file, N) and a last line with the counts: clear second-half
winners, and how many of them the first half's advice names.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from msbook.experiments.data_advice import (
    BACKTEST_MIN_WINDOWS,
    BACKTEST_ORIGINS,
    Series,
    advise_from_series,
    read_series,
)
from msbook.experiments.rolling_origin import disjoint_windows, rolling_origin


def future_winner(series: Series, horizon: int, length: int, middle: int) -> dict:
    """The winner on forecast times from ``middle`` on, with its calibrated test."""
    samples = series.outputs.shape[0]
    stride = max(1, math.ceil((samples - middle) / BACKTEST_ORIGINS))
    inputs = series.inputs if series.inputs.shape[1] else None
    run = rolling_origin(
        series.outputs, inputs, horizon, [length], stride + horizon, stride, largest_length=length
    )
    keep = run.origins >= middle
    return replace(run.subset(keep), samples=samples).summary()["by_N"][0]


def check(path: Path, horizon: int, lengths: list[int], seed: int) -> list[dict]:
    """One row per N: the first half's advice and the second half's winner."""
    series = read_series(path)
    samples = series.outputs.shape[0]
    middle = samples // 2
    first = Series(series.outputs[:middle], series.inputs[:middle], series.output_names, ())
    rows = []
    for length in lengths:
        if disjoint_windows(samples - middle, length, horizon) < BACKTEST_MIN_WINDOWS:
            continue
        report = advise_from_series(first, horizon, length, bootstrap=0, seed=seed)
        future = future_winner(series, horizon, length, middle)
        rows.append(
            {
                "file": path.name,
                "N": length,
                "advised": report["best"],
                "decided_by": report["decided_by"],
                "evidence": {k: v["best"] for k, v in report["decision"]["evidence"].items()},
                "winner": future["best"],
                "clear": future["best_is_clear"],
                "blocks": future["effective_blocks"],
                "loss": {x: round(v["mean"], 6) for x, v in future["loss"].items()},
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    return rows


def main() -> None:
    """Run :func:`check` on every file and print the counts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path)
    parser.add_argument("--H", type=int, default=5)
    parser.add_argument("--lengths", type=int, nargs="+", default=[30, 60, 100, 200, 400])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rows = [row for path in args.files for row in check(path, args.H, args.lengths, args.seed)]
    clear = [row for row in rows if row["clear"]]
    named = sum(row["advised"] == row["winner"] for row in clear)
    print(json.dumps({"cells": len(rows), "clear": len(clear), "named": named}))


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
