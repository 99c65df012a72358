"""Per-cell wall time and XLA compilations of the book's chapters.

Executes each chapter through ``nbclient`` (as the build does), with one extra first cell that
starts a `compile_profile.CompileRecorder` in the kernel and one extra last cell that hands its
records back. Prints one JSON object: per chapter, its wall time, its compilations and their
seconds, and its slowest cells with theirs.

Usage: ``.venv/bin/python tools/profile_chapters.py [--top 8] [--parallel 2] [NAME ...]``
(NAME: a chapter's stem, e.g. ``control``; default every chapter of ``_toc.yml``). With
``--parallel 2`` two chapters run side by side, as in ``tools/execute_chapters.py``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime
from functools import partial
from pathlib import Path

import kernel_polling
import nbformat
from execute_chapters import notebooks_in_toc
from nbclient import NotebookClient

kernel_polling.poll_in_slices()
TOOLS = Path(__file__).resolve().parent
START_RECORDER = (
    f"import sys; sys.path.insert(0, {str(TOOLS)!r})\n"
    "from compile_profile import CompileRecorder\n"
    "_compile_recorder = CompileRecorder()"
)
REPORT_RECORDER = "import json; print(json.dumps(_compile_recorder.compilations))"


def _seconds(stamp) -> float:
    if hasattr(stamp, "timestamp"):
        return stamp.timestamp()
    return datetime.fromisoformat(str(stamp).replace("Z", "+00:00")).timestamp()


def profile(path: Path, top: int) -> dict:
    """Execute one chapter and return its profile (see the module docstring)."""
    notebook = nbformat.read(path, as_version=4)
    notebook.cells.insert(0, nbformat.v4.new_code_cell(START_RECORDER))
    notebook.cells.append(nbformat.v4.new_code_cell(REPORT_RECORDER))
    client = NotebookClient(
        notebook,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": str(path.parent)}},
        record_timing=True,
    )
    start = time.perf_counter()
    client.execute()
    wall = time.perf_counter() - start
    compilations = json.loads(notebook.cells[-1].outputs[0]["text"])
    cells = []
    for index, cell in enumerate(notebook.cells[1:-1], start=1):
        timing = cell.get("metadata", {}).get("execution", {})
        began, ended = timing.get("iopub.execute_input"), timing.get("shell.execute_reply")
        if cell.cell_type != "code" or not (began and ended):
            continue
        began, ended = _seconds(began), _seconds(ended)
        inside = [seconds for at, seconds in compilations if began <= at <= ended]
        cells.append(
            {
                "cell": index,
                "seconds": round(ended - began, 2),
                "compilations": len(inside),
                "compile_seconds": round(sum(inside), 2),
                "first_line": cell.source.splitlines()[0][:70] if cell.source else "",
            }
        )
    cells.sort(key=lambda entry: -entry["seconds"])
    return {
        "wall_seconds": round(wall, 1),
        "compilations": len(compilations),
        "compile_seconds": round(sum(seconds for _, seconds in compilations), 1),
        "slowest_cells": cells[:top],
    }


def main() -> int:
    """Profile the chapters named on the command line (default: all); see the docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*")
    parser.add_argument("--top", type=int, default=8)
    parser.add_argument("--parallel", type=int, default=1)
    args = parser.parse_args()
    paths = [p for p in notebooks_in_toc() if not args.names or p.stem in args.names]
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.parallel, mp_context=context) as pool:
        results = pool.map(partial(profile, top=args.top), paths)
        profiles = dict(zip([path.stem for path in paths], results, strict=True))
    json.dump(profiles, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
