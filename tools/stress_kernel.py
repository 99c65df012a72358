"""Execute every chapter several times through the book's notebook client and report stalls.

The book is executed by myst-nb through jupyter-cache, which calls ``nbclient.execute``: this
script drives the same client, with a short per-cell timeout, so that a kernel that misses a
request (ipykernel 7's shell-channel defect: client and kernel each wait for the other at
0 % CPU) shows up as a timed-out cell within seconds rather than after the build's timeout.

It also catches the client-side variant (see ``kernel_polling``): the kernel answers, the
client misses the socket's wake-up and finds the reply only when its poll times out, and the
cell then "succeeds" late without an error. For every cell the script compares the time the
client received the ``execute_reply`` with the kernel's own timestamp on it; a reply received
more than ``LATE_REPLY_S`` after it was sent counts as a late reply. The build's client polls
in short slices (``kernel_polling.poll_in_slices``, also used here unless ``--plain-polling``),
which bounds that delay by one slice.

Usage::

    .venv/bin/python tools/stress_kernel.py --repeats 5 --cell-timeout 90 [--plain-polling] [NB]

It prints one line per execution (wall time, slowest cell, latest reply) and a summary with
the counts of stalls and late replies; the exit status is 1 when any execution stalled,
received a late reply or failed, else 0.
"""

from __future__ import annotations

import argparse
import sys
import time
from datetime import datetime
from pathlib import Path

import kernel_polling
import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError, CellTimeoutError

BOOK = Path(__file__).resolve().parent.parent / "book"
LATE_REPLY_S = 2.0


def execute_once(path: Path, cell_timeout: int) -> tuple[str, float, float, int, float]:
    """Execute one notebook.

    Returns (outcome, wall seconds, slowest cell seconds, its index, the largest delay in
    seconds between the kernel sending a cell's ``execute_reply`` and the client receiving it).
    """
    notebook = nbformat.read(path, as_version=4)
    delays: list[float] = []

    def record_delay(cell, cell_index, execute_reply):
        sent = execute_reply["header"]["date"]
        delays.append(
            time.time() - (sent.timestamp() if hasattr(sent, "timestamp") else _seconds(sent))
        )

    client = NotebookClient(
        notebook,
        timeout=cell_timeout,
        kernel_name="python3",
        resources={"metadata": {"path": str(path.parent)}},
        record_timing=True,
        on_cell_executed=record_delay,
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
    return outcome, wall, slowest, where, max(delays, default=0.0)


def _seconds(stamp: str) -> float:
    """Seconds since the epoch of an nbclient ISO timestamp."""
    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def main(argv: list[str] | None = None) -> int:
    """Run the stress test; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="*", type=Path)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cell-timeout", type=int, default=90)
    parser.add_argument(
        "--plain-polling",
        action="store_true",
        help="wait as nbclient does by default (one poll per timeout), for comparison",
    )
    args = parser.parse_args(argv)
    if not args.plain_polling:
        kernel_polling.poll_in_slices()
    notebooks = args.notebooks or sorted(BOOK.glob("*.ipynb"))
    stalls = failures = late = runs = 0
    for repeat in range(1, args.repeats + 1):
        for path in notebooks:
            outcome, wall, slowest, where, delay = execute_once(path, args.cell_timeout)
            runs += 1
            late += delay > LATE_REPLY_S
            stalls += outcome == "STALL"
            failures += outcome.startswith("ERROR")
            print(
                f"run {repeat} {path.name:24s} {outcome:6s} {wall:6.1f} s "
                f"(slowest cell {where}: {slowest:.1f} s; "
                f"latest reply {delay:.2f} s after sending)",
                flush=True,
            )
    print(
        f"{runs} executions, {stalls} stalls, {late} with a reply received more than "
        f"{LATE_REPLY_S:.0f} s late, {failures} failures"
        f" ({'plain' if args.plain_polling else 'sliced'} polling)"
    )
    return 1 if stalls or late or failures else 0


if __name__ == "__main__":
    sys.exit(main())
