"""Execute the book's notebooks in parallel into the build's execution cache.

`jupyter-book build` (myst-nb, ``execute_notebooks: cache``) executes the notebooks one after
the other, each in its own kernel, and stores them in ``_build/.jupyter_cache``. Most of a
chapter's time is single-threaded XLA compilation, so two kernels side by side use the two
cores of a small machine far better. This script fills that same cache first, with the
worker of jupyter-cache's ``local-parallel`` executor (the same ``nbclient`` execution, in
each notebook's folder, with the per-cell timeout of ``_config.yml``); the build then finds
every notebook cached and executes nothing. Notebooks whose code is already cached are skipped.

Its two worker processes take one notebook at a time, longest first, each as it becomes free
(the executor's own ``run_and_cache`` hands them out in fixed pairs, ``Pool.map``'s chunks,
and can leave one kernel with two long notebooks while the other idles).

Usage: ``.venv/bin/python tools/execute_chapters.py`` (``make book`` and ``make test`` call it).
Exit status 1, with the failing cell's traceback, when a notebook fails or times out.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from pathlib import Path

import kernel_polling
import yaml
from jupyter_cache import get_cache
from jupyter_cache.executors import load_executor
from jupyter_cache.executors.basic import ExecutionWorkerLocalMProc, ProcessData

# At import, so that it also holds in the spawned workers (spawn imports this script there as
# ``__mp_main__``): the notebook client polls the kernel's sockets in short slices, so that a
# missed socket wake-up costs at most half a second instead of a whole cell timeout.
kernel_polling.poll_in_slices()

ROOT = Path(__file__).resolve().parent.parent
CACHE = ROOT / "_build" / ".jupyter_cache"
# Longest first (their seconds in `make test`), so that the two workers finish together.
LONGEST_FIRST = (
    "well_specified",
    "nonlinear",
    "control",
    "misspecified",
    "which_predictor",
    "real_series",
    "finite_n_theory",
    "paper_scale",
    "status",
)
WORKERS = 2
"""Notebooks executed at once: two kernels keep a 2-core machine busy."""


def notebooks_in_toc() -> list[Path]:
    """The ``.ipynb`` files that ``_toc.yml`` lists, longest-running first."""
    toc = yaml.safe_load((ROOT / "_toc.yml").read_text())
    files = [toc["root"]] + [entry["file"] for entry in toc.get("chapters", [])]
    paths = [ROOT / f"{name}.ipynb" for name in files if (ROOT / f"{name}.ipynb").exists()]
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    return sorted(paths, key=lambda path: rank.get(path.stem, len(rank)))


def main() -> int:
    """Execute every uncached notebook of the book in parallel; see the module docstring."""
    config = yaml.safe_load((ROOT / "_config.yml").read_text())
    timeout = int(config["execute"]["timeout"])
    cache = get_cache(str(CACHE))
    paths = notebooks_in_toc()
    for path in paths:
        cache.add_nb_to_project(str(path))
    # Workers are spawned, not forked: a forked worker inherits this process's state (the
    # cache's database connection, imported libraries' threads).
    multiprocessing.set_start_method("spawn", force=True)
    # Two kernels share the cores: each keeps OpenBLAS to one thread (the kernels inherit this
    # environment), since two multi-threaded BLAS calls at once thrash the cores.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    start = time.perf_counter()
    executor = load_executor("local-parallel", cache)
    records = executor.get_records(filter_uris=[str(path) for path in paths])
    rank = {str(path): index for index, path in enumerate(paths)}
    records.sort(key=lambda record: rank[record.uri])
    jobs = [ProcessData(record.pk, record.uri, cache, timeout, False) for record in records]
    multiprocessing.log_to_stderr()  # a worker's failure to execute or cache, as the library's
    with multiprocessing.Pool(WORKERS) as pool:
        statuses = list(pool.imap_unordered(ExecutionWorkerLocalMProc(), jobs, chunksize=1))
    succeeded = [uri for status, uri in statuses if status == 0]
    failed = [uri for status, uri in statuses if status != 0]
    for uri in failed:
        record = cache.get_project_record(uri)
        print(f"execution failed: {uri}\n{record.traceback or ''}", file=sys.stderr)
    print(
        f"executed {len(succeeded)} notebook(s) in {time.perf_counter() - start:.0f} s"
        f" ({len(paths) - len(succeeded) - len(failed)} already cached)"
    )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
