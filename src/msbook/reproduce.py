"""``msbook reproduce``: every figure of the paper at reduced or paper scale, resumable.

A figure is a *run*: a JSON-serialisable configuration (scale, seed, systems, horizons, grid
of N, number of datasets; :func:`msbook.figures.figure_config`), whose chunks, summary and
plot are plain functions of it (:mod:`msbook.figures`). The runner

* splits the datasets into chunks (dataset i always uses the i-th key of
  ``jax.random.split(jax.random.key(seed), n_datasets)``, so chunking never changes numbers),
  spreads each chunk over all JAX devices (:mod:`msbook.sharding`) and keeps memory bounded;
* writes each finished chunk atomically to ``DIR/FIGURE/chunks/`` with the hash of the
  configuration, so an interrupted run loses at most the chunk in progress and a rerun of the
  same command continues where it stopped;
* refuses to mix in anything written by a different configuration;
* finally writes ``results.npz`` (raw per-dataset arrays), ``summary.json`` (scale, seed,
  versions, wall time, closed-form references, headline numbers) and the figure as PNG and SVG.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
from typing import Any

import jax
import matplotlib.pyplot as plt
import numpy as np
from tqdm.auto import tqdm

from msbook.chunk_store import (
    chunk_path,
    claim_directory,
    config_hash,
    load_chunk,
    save_atomically,
)
from msbook.figure_settings import FIGURE_SETTINGS
from msbook.figures import chunk_arrays, closed_form_arrays, figure_config, finish
from msbook.montecarlo import chunk_bounds
from msbook.sharding import device_count, shard_keys
from msbook.simulation import dataset_keys

FIGURES = ("fig1", "fig2", "fig3", "fig4", "fig5", "fig6")
SCALES = ("reduced", "paper")


class ReproduceError(ValueError):
    """Bad input (a directory of another configuration: ``chunk_store.ResultsMismatchError``)."""


@dataclass(frozen=True)
class Run:
    """One figure's computation: its configuration and how it is chunked.

    What the chunks compute, and how they are assembled and plotted, are functions of
    ``config`` in :mod:`msbook.figures`; a run with no datasets (Fig. 3) is a closed form.
    """

    figure: str
    config: dict[str, Any]
    n_datasets: int
    chunk_size: int

    @property
    def config_hash(self) -> str:
        """SHA-256 of the canonical JSON of the configuration (and msbook's version)."""
        return config_hash(self.config)


def make_run(
    figure: str,
    scale: str = "reduced",
    seed: int = 0,
    every_integer: bool = False,
    datasets: int | None = None,
    chunk_size: int | None = None,
) -> Run:
    """The :class:`Run` of ``figure`` at ``scale`` (``datasets``/``chunk_size`` override)."""
    if figure not in FIGURES:
        raise ReproduceError(f"FIGURE must be one of {', '.join(FIGURES)} or all, got {figure!r}")
    if scale not in SCALES:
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


def execute(
    run: Run, out: Path, progress: bool = True, max_chunks: int | None = None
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

    Returns
    -------
    dict or None
        The summary written to ``summary.json``, or None when stopped early.
    """
    started = time.perf_counter()
    directory = Path(out) / run.figure
    claim_directory(directory, run.config)
    chunk_directory = directory / "chunks"
    keys = dataset_keys(jax.random.key(run.config["seed"]), max(run.n_datasets, 1))
    bounds = chunk_bounds(run.n_datasets, run.chunk_size) if run.n_datasets else []
    parts, compute_seconds, computed = [], 0.0, 0
    done = sum(chunk_path(chunk_directory, *b).exists() for b in bounds)
    bar = tqdm(total=len(bounds), initial=done, desc=run.figure, unit="chunk", disable=not progress)
    for start, stop in bounds:
        path = chunk_path(chunk_directory, start, stop)
        if path.exists():
            arrays, seconds = load_chunk(path, run.config_hash)
        else:
            if max_chunks is not None and computed >= max_chunks:
                bar.close()
                return None
            chunk_start = time.perf_counter()
            sharded, n_real = shard_keys(keys[start:stop])
            computed_arrays = chunk_arrays(run.config, sharded)
            arrays = {k: np.asarray(v)[:n_real] for k, v in computed_arrays.items()}
            seconds = time.perf_counter() - chunk_start
            save_atomically(path, {**arrays, "config_hash": run.config_hash, "seconds": seconds})
            computed += 1
            bar.update()
        parts.append(arrays)
        compute_seconds += seconds
    bar.close()
    if parts:
        results = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    else:
        results = closed_form_arrays(run.config)
    summary, figure = finish(run.config, results)
    np.savez(directory / "results.npz", **results)
    for suffix in ("png", "svg"):
        figure.savefig(directory / f"{run.figure}.{suffix}", dpi=150, bbox_inches="tight")
    plt.close(figure)
    summary = {
        "figure": run.figure,
        "config": run.config,
        "config_hash": run.config_hash,
        "devices": {"count": device_count(), "kind": jax.devices()[0].device_kind},
        "versions": _versions(),
        "wall_seconds_this_call": time.perf_counter() - started,
        "compute_seconds_all_chunks": compute_seconds,
        "chunks": {"total": len(bounds), "computed_this_call": computed},
        **summary,
        "files": [
            f"{run.figure}/{name}"
            for name in ("results.npz", "summary.json", f"{run.figure}.png", f"{run.figure}.svg")
        ],
    }
    (directory / "summary.json").write_text(json.dumps(_jsonable(summary), indent=1))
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
