"""Execute every chapter with its seeds shifted: every asserted claim must hold on other data.

For each seed shift k (``MSBOOK_SEED_SHIFT=k``, see :mod:`msbook.models.seeds`), every chapter
of ``_toc.yml`` is executed from scratch in a fresh kernel, two at a time, with the per-cell
timeout of ``_config.yml``. A chapter passes when every cell runs: every ``assert`` of every
chapter is run on the shifted data. The checked outputs (``# NBVAL_CHECK_OUTPUT``) are not
compared, since their digits depend on the seed; the committed paper-scale summaries are read
as they are. The executed notebooks are written to ``_build/robustness/shift-k/`` (nothing
in ``book/`` changes), and every margin that a chapter asserts through
:mod:`msbook.experiments.margins` is logged to ``_build/robustness/margins.jsonl``; the
smallest are printed at the end.

Usage: ``.venv/bin/python tools/robustness.py 1 2`` (``make robustness`` calls it).
Exit status 1, with the failing cell's error, when a chapter fails under some shift.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import kernel_polling
import nbformat
import yaml
from execute_chapters import ROOT, notebooks_in_toc
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError, CellTimeoutError

from msbook.experiments.margins import MARGIN_LOG_VARIABLE
from msbook.models.seeds import SEED_SHIFT_VARIABLE

kernel_polling.poll_in_slices()

OUT = ROOT / "_build" / "robustness"
MARGIN_LOG = OUT / "margins.jsonl"


def execute(path: Path, shift: int, timeout: int) -> tuple[str, int, float, str | None]:
    """Execute the notebook at ``path`` under seed shift ``shift``; (name, shift, s, error)."""
    os.environ[SEED_SHIFT_VARIABLE] = str(shift)
    os.environ[MARGIN_LOG_VARIABLE] = str(MARGIN_LOG)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(
        notebook,
        timeout=timeout,
        kernel_name="python3",
        resources={"metadata": {"path": path.parent}},
    )
    start = time.perf_counter()
    error = None
    try:
        client.execute()
    except (CellExecutionError, CellTimeoutError) as failure:
        error = str(failure)
    finally:
        folder = OUT / f"shift-{shift}"
        folder.mkdir(parents=True, exist_ok=True)
        nbformat.write(notebook, folder / path.name)
    return path.stem, shift, time.perf_counter() - start, error


def smallest_margins(count: int = 10) -> list[dict]:
    """The ``count`` logged claims with the least room, each once, at its least over the shifts.

    The room is z - threshold for a claim that a difference exceeds its threshold, and
    threshold - |z| for an agreement.
    """
    least: dict[str, dict] = {}
    for line in MARGIN_LOG.read_text().splitlines() if MARGIN_LOG.exists() else []:
        entry = json.loads(line)
        z, threshold = entry["z"], entry["threshold"]
        entry["room"] = z - threshold if entry["kind"] == "exceeds" else threshold - abs(z)
        if entry["claim"] not in least or entry["room"] < least[entry["claim"]]["room"]:
            least[entry["claim"]] = entry
    return sorted(least.values(), key=lambda entry: entry["room"])[:count]


def main() -> int:
    """Execute every chapter under every shift given; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("shifts", nargs="+", type=int, help="seed shifts k >= 1")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    if any(shift < 1 for shift in args.shifts):
        parser.error("a seed shift must be at least 1 (0 is `make test`'s own execution)")
    timeout = int(yaml.safe_load((ROOT / "_config.yml").read_text())["execute"]["timeout"])
    OUT.mkdir(parents=True, exist_ok=True)
    MARGIN_LOG.unlink(missing_ok=True)
    jobs = [(path, shift) for shift in args.shifts for path in notebooks_in_toc()]
    failures = []
    start = time.perf_counter()
    # Workers are spawned, not forked: this process has imported JAX, whose threads a fork
    # would not carry over.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.workers, mp_context=context) as pool:
        futures = [pool.submit(execute, path, shift, timeout) for path, shift in jobs]
        for future in futures:
            name, shift, seconds, error = future.result()
            print(f"shift {shift}: {name} {'FAILED' if error else 'passed'} in {seconds:.0f} s")
            if error:
                failures.append((name, shift, error))
    for name, shift, error in failures:
        print(f"\n{name}, seed shift {shift}:\n{error}", file=sys.stderr)
    print(
        f"\n{len(jobs) - len(failures)} of {len(jobs)} chapter executions passed in "
        f"{time.perf_counter() - start:.0f} s; the smallest asserted margins (in SE):"
    )
    for entry in smallest_margins():
        print(
            f"  room {entry['room']:+5.2f}  z = {entry['z']:+6.2f} ({entry['kind']} "
            f"{entry['threshold']:g}), shift {entry['shift']}: {entry['claim']}"
        )
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
