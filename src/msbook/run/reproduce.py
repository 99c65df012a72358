"""``msbook reproduce``: every figure of the paper at reduced or paper scale, resumable.

A figure is a *run*: a JSON-serialisable configuration (scale, seed, systems, horizons, grid of N,
number of datasets; :func:`msbook.experiments.figures.figure_config`), whose chunks, summary and
plot are plain functions of it (:mod:`msbook.experiments.figures`). The runner

* splits the datasets into chunks (dataset i always uses the i-th key of
  ``jax.random.split(jax.random.key(seed), n_datasets)``, so chunking never changes numbers),
  spreads each chunk over all JAX devices (:mod:`msbook.run.sharding`) and keeps memory bounded;
* on a CPU, computes chunks in one spawned worker process per core (``--workers``): XLA's CPU
  runtime leaves much of a second core idle on the fits' small batched operations;
* writes each finished chunk atomically to ``DIR/FIGURE/chunks/`` with the hash of the
  configuration, so an interrupted run loses at most the chunk in progress and a rerun of the
  same command continues where it stopped;
* refuses to mix in anything written by a different configuration, computes again a stored
  chunk that is unreadable (truncated or corrupt, with a note on stderr), and lets one run at
  a time write a figure's directory (a second one is refused: :func:`chunk_store.lock_directory`);
* remembers a Ctrl-C (SIGINT) even where a library swallows its ``KeyboardInterrupt``, and
  stops the worker processes before leaving, so an interruption always ends the run;
* finally writes ``results.npz`` (raw per-dataset arrays), ``summary.json`` (scale, seed,
  versions, wall time, closed-form references, headline numbers) and the figure as PNG and SVG.

The runs of :data:`JOBS` have one scale and no datasets to chunk: each computes named parts
(a series, a case), stores each as it finishes, stamped with the configuration hash
(:func:`stored_parts`), and writes ``DIR/NAME/summary.json`` with the configuration and its
hash.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import platform
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from importlib.metadata import version
from pathlib import Path
from typing import Any, cast

import jax
import matplotlib.pyplot as plt
import numpy as np
from tqdm.auto import tqdm

from msbook.experiments import identifier_comparison
from msbook.experiments.figure_settings import FIGURE_SETTINGS, REPRODUCE_SCALES
from msbook.experiments.figures import chunk_arrays, closed_form_arrays, figure_config, finish
from msbook.experiments.montecarlo import chunk_bounds
from msbook.models.simulation import dataset_keys
from msbook.run.chunk_store import (
    CorruptFileError,
    chunk_path,
    claim_directory,
    config_hash,
    load_chunk,
    lock_directory,
    read_json,
    remove_stale_temporaries,
    save_atomically,
    write_text_atomically,
)
from msbook.run.compilation_cache import enable_compilation_cache
from msbook.run.sharding import device_count, shard_keys

__all__ = [
    "FIGURES",
    "FIGURE_FORMATS",
    "JOBS",
    "MIN_CHUNKS_PER_WORKER",
    "ReproduceError",
    "Run",
    "available_cores",
    "compute_chunk",
    "default_workers",
    "execute",
    "job_directory",
    "make_run",
    "reproduce_forecast_coverage",
    "reproduce_identifier_comparison",
    "stored_parts",
]

# the files each figure is written to, beside its summary.json and results.npz
FIGURE_FORMATS = ("png", "svg")

FIGURES = (
    "fig1",
    "fig2",
    "fig3",
    "fig4",
    "fig5",
    "fig6",
    "crossovers",
    "finite_n",
    "control_constants",
)


class ReproduceError(ValueError):
    """Bad input (a directory of another configuration: ``chunk_store.ResultsMismatchError``)."""


@dataclass(frozen=True)
class Run:
    """One figure's computation: its configuration and how it is chunked.

    What the chunks compute, and how they are assembled and plotted, are functions of ``config`` in
    :mod:`msbook.experiments.figures`; a run with no datasets (Fig. 3) is a closed form.

    Parameters
    ----------
    figure : str
        One of :data:`FIGURES`.
    config : dict
        The run's configuration (:func:`msbook.experiments.figures.figure_config`).
    n_datasets : int
        The datasets of the run (0 for a closed form).
    chunk_size : int
        Datasets per chunk.
    """

    figure: str
    config: dict[str, Any]
    n_datasets: int
    chunk_size: int

    @property
    def config_hash(self) -> str:
        """SHA-256 of the canonical JSON of the configuration (and ``RESULTS_VERSION``)."""
        return config_hash(self.config)


def make_run(
    figure: str,
    scale: str = "reduced",
    seed: int = 0,
    every_integer: bool = False,
    datasets: int | None = None,
    chunk_size: int | None = None,
) -> Run:
    """The :class:`Run` of ``figure`` at ``scale`` (``datasets``/``chunk_size`` override).

    Parameters
    ----------
    figure : str
        One of :data:`FIGURES`.
    scale : str
        "reduced" or "paper".
    seed : int
        The run's seed.
    every_integer : bool
        At paper scale, every integer N up to 3,000 instead of the geometric grid.
    datasets : int, optional
        Number of datasets (>= 2), instead of the setting's at ``scale``.
    chunk_size : int, optional
        Datasets per chunk (>= 1), instead of the setting's.

    Returns
    -------
    Run
        The figure's configuration, number of datasets and chunk size.

    Raises
    ------
    ReproduceError
        If an argument is out of range.
    """
    if figure not in FIGURES:
        raise ReproduceError(f"FIGURE must be one of {', '.join(FIGURES)} or all, got {figure!r}")
    if scale not in REPRODUCE_SCALES:
        raise ReproduceError(f"--scale must be 'reduced' or 'paper', got {scale!r}")
    if datasets is not None and datasets < 2:
        raise ReproduceError(f"--datasets must be >= 2, got {datasets}")
    if chunk_size is not None and chunk_size < 1:
        raise ReproduceError(f"--chunk-size must be >= 1, got {chunk_size}")
    config = figure_config(figure, scale, seed, every_integer, datasets)
    n_datasets = config.get("n_datasets", 0)
    default_chunk = FIGURE_SETTINGS[figure].chunk_size if n_datasets else 1
    return Run(figure, config, n_datasets, chunk_size or default_chunk)


def _versions() -> dict[str, str]:
    names = ("msbook", "jax", "jaxlib", "numpy", "scipy", "matplotlib")
    return {"python": platform.python_version(), **{name: version(name) for name in names}}


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask, not the machine's total).

    Returns
    -------
    int
        The cores of the affinity mask (off Linux: the machine's, at least 1).
    """
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


MIN_CHUNKS_PER_WORKER = 3
"""A worker process is started only for at least this many chunks: each worker compiles every
program of the figure itself (Fig. 6's two chunks took 93 s in two workers, 59 s in one)."""


def default_workers(n_pending: int) -> int:
    """Worker processes for ``n_pending`` chunks: one per available core on a CPU-only JAX.

    XLA's CPU runtime keeps about 1.4 of two cores busy on the small batched operations of
    the fits, so two processes on two cores get more done than one (the paper-scale page
    shows each figure's wall time and worker processes). At most one worker
    per ``MIN_CHUNKS_PER_WORKER`` chunks. On an
    accelerator, or with several JAX devices in the process (then :mod:`msbook.run.sharding`
    spreads each chunk over them), one.

    Parameters
    ----------
    n_pending : int
        The chunks still to compute.

    Returns
    -------
    int
        The worker processes, at least 1.
    """
    if jax.default_backend() != "cpu" or device_count() > 1:
        return 1
    return max(1, min(available_cores(), n_pending // MIN_CHUNKS_PER_WORKER))


def compute_chunk(
    config: dict[str, Any], n_datasets: int, start: int, stop: int, path: Path
) -> float:
    """Compute datasets start..stop-1 of the run ``config`` and store them at ``path``.

    The chunk's keys are keys start..stop-1 of all ``n_datasets``, whichever process computes
    it.

    Parameters
    ----------
    config : dict
        The run's configuration (:attr:`Run.config`).
    n_datasets : int
        The datasets of the whole run.
    start, stop : int
        The chunk's first dataset and one past its last.
    path : Path
        Where the chunk is stored (atomically), with the configuration hash and its seconds.

    Returns
    -------
    float
        The compute seconds (also stored in the chunk).
    """
    chunk_start = time.perf_counter()
    keys = dataset_keys(jax.random.key(config["seed"]), n_datasets)[start:stop]
    sharded, n_real = shard_keys(keys)
    computed = chunk_arrays(config, sharded)
    arrays = {k: np.asarray(v)[:n_real] for k, v in computed.items()}
    seconds = time.perf_counter() - chunk_start
    save_atomically(path, {**arrays, "config_hash": config_hash(config), "seconds": seconds})
    return seconds


_interrupted = threading.Event()
"""Set by SIGINT while :func:`_remembering_interrupts` is active."""


def _on_interrupt(signum: int, frame: Any) -> None:
    _interrupted.set()
    raise KeyboardInterrupt


@contextmanager
def _remembering_interrupts() -> Iterator[None]:
    """Remember a SIGINT while the block runs.

    It raises ``KeyboardInterrupt`` as usual and is also remembered, so that
    :func:`_raise_if_interrupted` raises it again where a library caught it. Only in the main
    thread, and not where SIGINT is ignored (e.g. in a shell's background job).
    """
    _interrupted.clear()  # a SIGINT remembered by an earlier block is not this block's
    current = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or current is signal.SIG_IGN:
        yield
        return
    signal.signal(signal.SIGINT, _on_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, current if current is not None else signal.SIG_DFL)


def _raise_if_interrupted() -> None:
    """Raise ``KeyboardInterrupt`` if a SIGINT arrived in :func:`_remembering_interrupts`."""
    if _interrupted.is_set():
        raise KeyboardInterrupt


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT while the block runs (in the main thread; elsewhere, nothing changes).

    Around the spawning of worker processes, which inherit the disposition (the only one that
    survives ``exec``), so that a Ctrl-C, which the terminal sends to every process of the
    group, reaches no worker, not even while it starts; a SIGINT in those few milliseconds is
    lost. Around the stopping of the workers, so that a second Ctrl-C does not cut it short.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)


def _start_worker(compilation_cache: str | None) -> None:
    """Start a worker process: the parent's persistent compilation cache, SIGINT ignored.

    On Ctrl-C the parent alone decides, and stops its workers (:func:`_stop_workers`).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if compilation_cache:
        enable_compilation_cache(Path(compilation_cache))


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate ``pool``'s worker processes and wait for them.

    After an interruption: the chunks they are computing are lost, those they stored stay.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    with _sigint_ignored():
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(5)
            if process.is_alive():
                process.kill()
                process.join()


def _compute_chunks(
    run: Run, tasks: list[tuple[int, int, Path]], workers: int, done: Callable[[], None]
) -> None:
    """Compute ``tasks`` (start, stop, path) in this process or in ``workers`` processes.

    Worker processes are spawned (JAX is not fork-safe) and each compiles its programs once
    (from the persistent cache, when the parent uses one). Every chunk is saved atomically
    by the process that computed it, so an interruption loses only the chunks in progress.
    """
    if workers <= 1 or len(tasks) <= 1:
        for start, stop, path in tasks:
            compute_chunk(run.config, run.n_datasets, start, stop, path)
            done()
            _raise_if_interrupted()
        return
    context = multiprocessing.get_context("spawn")
    cache = jax.config.jax_compilation_cache_dir  # type: ignore[attr-defined]
    pool = ProcessPoolExecutor(workers, context, _start_worker, (cache,))
    try:
        with _sigint_ignored():  # each submit spawns a worker, until there are ``workers``
            futures = [
                pool.submit(compute_chunk, run.config, run.n_datasets, start, stop, path)
                for start, stop, path in tasks
            ]
        _raise_if_interrupted()
        for future in as_completed(futures):
            _raise_if_interrupted()
            future.result()
            done()
    except BaseException:
        _stop_workers(pool)
        _raise_if_interrupted()  # a worker killed by the same Ctrl-C: the interruption
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def execute(
    run: Run,
    out: Path,
    progress: bool = True,
    max_chunks: int | None = None,
    workers: int | None = 1,
    figures: bool = True,
) -> dict[str, Any] | None:
    """Compute (or resume) ``run`` under ``out / run.figure`` and write its outputs.

    Parameters
    ----------
    run : Run
        The figure's computation (see :func:`make_run`).
    out : Path
        The results directory (DIR); the figure's files go to DIR/FIGURE.
    progress : bool
        Show a tqdm progress bar with an ETA over the chunks.
    max_chunks : int, optional
        Stop after computing this many new chunks (as an interruption would); returns None
        if the run is then incomplete.
    workers : int or None
        Processes that compute chunks side by side (1: this process; None:
        :func:`default_workers`). The numbers do not depend on it.
    figures : bool
        Draw the figure and write it as FIGURE.png and FIGURE.svg (False: the summary and
        the arrays only, the same numbers).

    Returns
    -------
    dict or None
        The summary written to ``summary.json``, or None when stopped early.
    """
    started = time.perf_counter()
    directory = Path(out) / run.figure
    _make_directory(Path(out), directory)
    with lock_directory(directory), _remembering_interrupts():
        summary = _execute(run, directory, started, progress, max_chunks, workers, figures)
        _raise_if_interrupted()
        return summary


def _make_directory(out: Path, directory: Path) -> None:
    """Create ``directory`` under the results directory ``out``.

    ``ReproduceError``, naming the path, where it cannot be.
    """
    for path in (out, *out.parents):
        if path.exists():
            if not path.is_dir():
                raise ReproduceError(
                    f"--out {out}: {path} is a file, not a directory; choose another --out"
                )
            break
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        reason = error.strerror or str(error)
        if error.filename is not None and str(error.filename) != str(directory):
            reason += f" ({error.filename})"
        raise ReproduceError(f"cannot create {directory}: {reason}; choose another --out") from None


def _stored_chunk_is_usable(path: Path, expected_hash: str) -> bool:
    """Whether the chunk at ``path`` is stored and readable.

    ``ResultsMismatchError`` if it is another configuration's. An unreadable one is removed,
    with a note on stderr, to be computed again: a chunk is a function of the configuration,
    so the same bits come back.
    """
    if not path.exists():
        return False
    try:
        load_chunk(path, expected_hash)
    except CorruptFileError as error:
        print(f"msbook: note: {error}; computing it again", file=sys.stderr, flush=True)
        path.unlink()
        return False
    return True


def _execute(
    run: Run,
    directory: Path,
    started: float,
    progress: bool,
    max_chunks: int | None,
    workers: int | None,
    figures: bool,
) -> dict[str, Any] | None:
    """:func:`execute` in ``directory``, whose lock this process holds."""
    claim_directory(directory, run.config)
    chunk_directory = directory / "chunks"
    chunk_directory.mkdir(exist_ok=True)
    for folder in (directory, chunk_directory):
        remove_stale_temporaries(folder)
    bounds = chunk_bounds(run.n_datasets, run.chunk_size) if run.n_datasets else []
    pending = [
        (a, b, path)
        for a, b in bounds
        if not _stored_chunk_is_usable(path := chunk_path(chunk_directory, a, b), run.config_hash)
    ]
    tasks = pending if max_chunks is None else pending[:max_chunks]
    if workers is None:
        workers = default_workers(len(tasks))
    if workers < 1:
        raise ReproduceError(f"--workers must be >= 1, got {workers}")
    bar = tqdm(
        total=len(bounds),
        initial=len(bounds) - len(pending),
        desc=run.figure,
        unit="chunk",
        disable=not progress,
    )
    try:
        _compute_chunks(run, tasks, workers, bar.update)
    finally:
        bar.close()
    _raise_if_interrupted()
    if len(tasks) < len(pending):
        return None
    parts, compute_seconds = [], 0.0
    for start, stop in bounds:
        arrays, seconds = load_chunk(chunk_path(chunk_directory, start, stop), run.config_hash)
        parts.append(arrays)
        compute_seconds += seconds
    if parts:
        results = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    else:
        results = closed_form_arrays(run.config)
    summary, draw = finish(run.config, results)
    save_atomically(directory / "results.npz", cast(dict[str, Any], results))
    files = ["results.npz", "summary.json"]
    if figures:
        figure = draw()
        for suffix in FIGURE_FORMATS:
            figure.savefig(directory / f"{run.figure}.{suffix}", dpi=150, bbox_inches="tight")
        plt.close(figure)
        files += [f"{run.figure}.{suffix}" for suffix in FIGURE_FORMATS]
    summary = {
        "figure": run.figure,
        "config": run.config,
        "config_hash": run.config_hash,
        "devices": {"count": device_count(), "kind": jax.devices()[0].device_kind},
        "workers": workers,
        "versions": _versions(),
        "wall_seconds_this_call": time.perf_counter() - started,
        "compute_seconds_all_chunks": compute_seconds,
        "chunks": {"total": len(bounds), "computed_this_call": len(tasks)},
        **summary,
        "files": [f"{run.figure}/{name}" for name in files],
    }
    write_text_atomically(directory / "summary.json", json.dumps(_jsonable(summary), indent=1))
    return summary


def _jsonable(value: Any) -> Any:
    """Plain JSON types (NaN and infinities become null)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


@contextmanager
def job_directory(out: Path, name: str, parts: str = "parts") -> Iterator[Path]:
    """``out / name``, created and locked while the block runs, with Ctrl-C remembered.

    Its folder ``parts`` is created too. Stale temporary files of ended processes in both are
    removed; a second run into the same directory is refused
    (:func:`chunk_store.lock_directory`).

    Parameters
    ----------
    out : Path
        The results directory (DIR).
    name : str
        The run's name: its directory is DIR/NAME.
    parts : str
        The folder under DIR/NAME where the run stores its parts.

    Yields
    ------
    Path
        The run's directory, DIR/NAME.
    """
    directory = Path(out) / name
    _make_directory(Path(out), directory / parts)
    with lock_directory(directory), _remembering_interrupts():
        for folder in (directory, directory / parts):
            remove_stale_temporaries(folder)
        yield directory
        _raise_if_interrupted()


def stored_parts(
    folder: Path, stamp: str, parts: Mapping[str, Callable[[], Any]]
) -> dict[str, Any]:
    """Each part's result: the one stored in ``folder/NAME.json`` with ``stamp``, else computed.

    A computed part is stored at once (``{"config_hash": stamp, "result": ...}``, atomically),
    so an interrupted run resumes at the first missing part.

    Parameters
    ----------
    folder : Path
        Where the parts are stored.
    stamp : str
        The configuration hash (:func:`chunk_store.config_hash`).
    parts : mapping of str to callable
        Each part's name and the function that computes its JSON-ready result.

    Returns
    -------
    dict
        {name: result}, in the order of ``parts``.

    Raises
    ------
    chunk_store.CorruptFileError
        If a stored part is not JSON (naming it).
    """
    results = {}
    for name, compute in parts.items():
        path = folder / f"{name}.json"
        if path.exists():
            stored = read_json(path, "remove it to compute it again")
            if (
                isinstance(stored, dict)
                and stored.get("config_hash") == stamp
                and "result" in stored
            ):
                results[name] = stored["result"]
                continue
        results[name] = compute()
        write_text_atomically(path, json.dumps({"config_hash": stamp, "result": results[name]}))
        _raise_if_interrupted()
    return results


def reproduce_identifier_comparison(out: Path, seed: int = 0, progress: bool = True) -> dict:
    """The identifier comparison: write ``out/identifier-comparison/summary.json``; the summary.

    Each case of :data:`msbook.experiments.identifier_comparison.CASES` is a part
    (:func:`stored_parts`, ``parts/case_K.json``); the summary holds the configuration, its
    hash, the cases and the layout (:data:`~msbook.experiments.identifier_comparison.SCHEMA`).

    Parameters
    ----------
    out : Path
        The results directory (DIR).
    seed : int
        The seed of the replicate series.
    progress : bool
        Progress bars over the series.

    Returns
    -------
    dict
        The summary written.
    """
    comparison = identifier_comparison
    configuration = comparison.config(seed)
    stamp = config_hash(configuration)
    with job_directory(out, comparison.FIGURE) as directory:
        start = time.perf_counter()
        parts = {
            f"case_{k}": partial(comparison.compare_case, k, seed, progress=progress)
            for k in range(len(comparison.CASES))
        }
        cases = list(stored_parts(directory / "parts", stamp, parts).values())
        summary = {
            "figure": comparison.FIGURE,
            "schema": comparison.SCHEMA,
            "config": configuration,
            "config_hash": stamp,
            "cases": cases,
            "compute_seconds_all_cases": sum(case["seconds"] for case in cases),
            "wall_seconds_this_call": time.perf_counter() - start,
            "versions": _versions(),
        }
        write_text_atomically(directory / "summary.json", json.dumps(summary, indent=1) + "\n")
    return summary


def reproduce_forecast_coverage(out: Path, seed: int = 0, progress: bool = True) -> dict:
    """The coverage of ``msbook forecast``'s intervals on the chapter's three series.

    Writes ``out/forecast-coverage/summary.json``; each series and predictor is a part
    (:func:`stored_parts`, ``parts/NAME_X.json``) of
    :func:`msbook.experiments.forecasting.coverage_part`. Nothing is random: ``seed`` is
    recorded only.

    Parameters
    ----------
    out : Path
        The results directory (DIR).
    seed : int
        Recorded in the summary.
    progress : bool
        Unused (the parts take seconds each).

    Returns
    -------
    dict
        The summary written: "figure", "config", "config_hash", "parts" (one per series and
        predictor), "compute_seconds" and "versions".
    """
    from msbook.experiments import forecasting

    configuration = forecasting.coverage_config()
    stamp = config_hash(configuration)
    with job_directory(out, forecasting.COVERAGE_FIGURE) as directory:
        parts = {
            f"{name}_{x}": partial(forecasting.coverage_part, name, x)
            for name in configuration["series"]
            for x in configuration["predictors"]
        }
        results = list(stored_parts(directory / "parts", stamp, parts).values())
        summary = {
            "figure": forecasting.COVERAGE_FIGURE,
            "config": configuration,
            "config_hash": stamp,
            "seed": seed,
            "parts": results,
            "compute_seconds": sum(part["seconds"] for part in results),
            "versions": _versions(),
        }
        write_text_atomically(directory / "summary.json", json.dumps(summary, indent=1) + "\n")
    return summary


def _reproduce_real_series(out: Path, seed: int = 0, progress: bool = True) -> dict:
    from msbook.run.real_series import reproduce_real_series

    return reproduce_real_series(out, seed, progress)


JOBS: dict[str, Callable[[Path, int, bool], dict]] = {
    "real-series": _reproduce_real_series,
    identifier_comparison.FIGURE: reproduce_identifier_comparison,
    "forecast-coverage": reproduce_forecast_coverage,
}
"""The runs of one scale and no dataset options (``msbook reproduce NAME --out DIR``): each
writes DIR/NAME/summary.json with its configuration and hash, from parts stored as they
finish (a rerun resumes)."""
