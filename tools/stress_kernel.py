"""Execute every chapter several times through the book's notebook client and report stalls.

The book is executed by myst-nb through jupyter-cache, which calls ``nbclient.execute``: this
script drives the same client, with a short per-cell timeout, so that a kernel that misses a
request (ipykernel 7's shell-channel defect: client and kernel each wait for the other at
0 % CPU) shows up as a timed-out cell within seconds rather than after the build's timeout.

Usage::

    .venv/bin/python tools/stress_kernel.py --repeats 5 --cell-timeout 90 [NOTEBOOK ...]

It prints one line per execution (wall time, slowest cell) and a summary with the count of
stalls; the exit status is 1 when any execution stalled or failed, else 0.
"""

from __future__ import annotations

import argparse
import sys
import time
from datetime import datetime
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError, CellTimeoutError

BOOK = Path(__file__).resolve().parent.parent / "book"


def execute_once(path: Path, cell_timeout: int) -> tuple[str, float, float, int]:
    """Execute one notebook; return (outcome, wall seconds, slowest cell seconds, its index)."""
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(
        notebook,
        timeout=cell_timeout,
        kernel_name="python3",
        resources={"metadata": {"path": str(path.parent)}},
        record_timing=True,
    )
    start = time.perf_counter()
    outcome = "ok"
    try:
        client.execute()
    except CellTimeoutError:
        outcome = "STALL"
    except CellExecutionError as error:
        outcome = f"ERROR {str(error).splitlines()[0][:80]}"
    wall = time.perf_counter() - start
    slowest, where = 0.0, -1
    for index, cell in enumerate(notebook.cells):
        timing = cell.get("metadata", {}).get("execution", {})
        began, ended = timing.get("iopub.execute_input"), timing.get("shell.execute_reply")
        if began and ended:
            seconds = _seconds(ended) - _seconds(began)
            if seconds > slowest:
                slowest, where = seconds, index
    return outcome, wall, slowest, where


def _seconds(stamp: str) -> float:
    """Seconds since the epoch of an nbclient ISO timestamp."""
    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def main(argv: list[str] | None = None) -> int:
    """Run the stress test; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="*", type=Path)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cell-timeout", type=int, default=90)
    args = parser.parse_args(argv)
    notebooks = args.notebooks or sorted(BOOK.glob("*.ipynb"))
    stalls = failures = runs = 0
    for repeat in range(1, args.repeats + 1):
        for path in notebooks:
            outcome, wall, slowest, where = execute_once(path, args.cell_timeout)
            runs += 1
            stalls += outcome == "STALL"
            failures += outcome.startswith("ERROR")
            print(
                f"run {repeat} {path.name:24s} {outcome:6s} {wall:6.1f} s "
                f"(slowest cell {where}: {slowest:.1f} s)",
                flush=True,
            )
    print(f"{runs} executions, {stalls} stalls, {failures} failures")
    return 1 if stalls or failures else 0


if __name__ == "__main__":
    sys.exit(main())
