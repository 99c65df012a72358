"""``msbook reproduce``: every figure of the paper at reduced or paper scale, resumable.

A figure is a *run*: a JSON-serialisable configuration (scale, seed, systems, horizons, grid
of N, number of datasets), a function that computes one chunk of datasets, and a plot. The
runner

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
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import Any

import jax
import matplotlib.pyplot as plt
import numpy as np
from tqdm.auto import tqdm

from msbook import bias, koopman
from msbook.asymptotics import reducible_errors
from msbook.chunk_store import (
    chunk_path,
    claim_directory,
    config_hash,
    load_chunk,
    save_atomically,
)
from msbook.control import ControlCurves, closed_loop, control_chunk, lqr, population_gains
from msbook.estimators import ESTIMATORS
from msbook.figure_settings import FIGURE_SETTINGS
from msbook.montecarlo import (
    HorizonCurves,
    LossCurves,
    chunk_bounds,
    chunk_losses,
    horizon_chunk,
    minimum_length,
)
from msbook.plotting import (
    plot_bias_by_horizon,
    plot_fig1,
    plot_fig2,
    plot_fig4,
    plot_fig5,
    plot_fig6,
)
from msbook.sharding import device_count, shard_keys
from msbook.simulation import dataset_keys
from msbook.systems import (
    example_system,
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)

FIGURES = ("fig1", "fig2", "fig3", "fig4", "fig5", "fig6")
SCALES = ("reduced", "paper")


class ReproduceError(ValueError):
    """Bad input or a results directory that belongs to another configuration."""


@dataclass
class Run:
    """One figure's computation: configuration, chunk function, assembly and plot."""

    figure: str
    config: dict[str, Any]
    n_datasets: int
    chunk_size: int
    compute_chunk: Callable[[jax.Array], dict[str, np.ndarray]] | None
    finish: Callable[[dict[str, np.ndarray]], tuple[dict[str, Any], Any]]
    """(arrays) -> (summary, matplotlib figure)."""
    arrays_without_datasets: Callable[[], dict[str, np.ndarray]] = field(default=lambda: {})
    """For figures with no Monte Carlo (fig3): the arrays, computed at once."""

    @property
    def config_hash(self) -> str:
        """SHA-256 of the canonical JSON of the configuration (and msbook's version)."""
        return config_hash(self.config)


def _sweep_config(figure, scale, seed, a_values, horizon, lengths, n_datasets) -> dict:
    """The configuration of a sweep over N for several a (what the chunk hash covers)."""
    return {
        "figure": figure,
        "scale": scale,
        "seed": seed,
        "a": a_values,
        "H": horizon,
        "lengths": lengths.tolist(),
        "n_datasets": n_datasets,
    }


def _loss_sweep_run(figure, scale, seed, every_integer, datasets, chunk_size) -> Run:
    """Fig. 1 (well-specified) or Fig. 2 (misspecified): E loss against N for three a, H = 5."""
    well = figure == "fig1"
    make = well_specified_system if well else misspecified_system
    setting = FIGURE_SETTINGS[figure]
    a_values, horizon = setting.parameters, setting.horizon
    n_datasets = datasets or setting.datasets[scale]
    lengths = setting.lengths(scale, every_integer=every_integer)
    config = _sweep_config(figure, scale, seed, a_values, horizon, lengths, n_datasets)

    def compute_chunk(keys):
        arrays = {}
        for a in a_values:
            values, converged, _ = chunk_losses(
                make(a), keys, lengths, horizon, "levenberg-marquardt", False
            )
            arrays.update({f"a={a}/{name}": value for name, value in values.items()})
            arrays[f"a={a}/converged"] = converged
        return arrays

    def finish(arrays):
        panels, summary = [], {"references": {}, "monte_carlo": {}, "unconverged_I_fits": {}}
        for a in a_values:
            curves = LossCurves(
                lengths=lengths,
                values={name: arrays[f"a={a}/{name}"] for name in ESTIMATORS},
                converged=arrays[f"a={a}/converged"],
                horizon=horizon,
                seed=seed,
                quantity="excess loss" if well else "loss",
            )
            system = make(a)
            if well:
                reference = reducible_errors(system, horizon)
                extrapolated = {name: curves.extrapolated(name, 300) for name in ESTIMATORS}
                summary["monte_carlo"][str(a)] = {
                    name: {"N_times_excess_limit": value, "standard_error": error}
                    for name, (value, error) in extrapolated.items()
                }
            else:
                reference = bias.irreducible_errors(system, horizon)
                summary["monte_carlo"][str(a)] = {
                    name: {"mean_at_max_N": float(curves.mean(name)[-1])} for name in ESTIMATORS
                }
            summary["references"][str(a)] = reference
            summary["unconverged_I_fits"][str(a)] = int((~curves.converged).sum())
            panels.append((a, curves, reference))
        note = f"{n_datasets} datasets, {lengths.size} values of N up to {lengths.max()}"
        plot = plot_fig1 if well else plot_fig2
        return summary, plot(panels, note=note)

    return Run(figure, config, n_datasets, chunk_size or setting.chunk_size, compute_chunk, finish)


def _example_bias_run(scale: str, seed: int) -> Run:
    """Fig. 3: the Example's biases B(SS), B(I), B(MS) for H = 1..30 (closed form)."""
    max_horizon = FIGURE_SETTINGS["fig3"].horizon
    config = {"figure": "fig3", "scale": scale, "seed": seed, "max_H": max_horizon}

    def arrays():
        table = bias.irreducible_errors_by_horizon(example_system(), max_horizon, True)
        return {name: np.asarray(values) for name, values in table.items()}

    def finish(arrays):
        summary = {
            "references": {name: values.tolist() for name, values in arrays.items()},
            "note": "closed form; no Monte Carlo, the same at every scale",
        }
        return summary, plot_bias_by_horizon(arrays, title="Example of Section IV")

    return Run("fig3", config, 0, 1, None, finish, arrays)


def _control_run(figure, scale, seed, every_integer, datasets, chunk_size) -> Run:
    """Fig. 4 (well-specified LQR cost, a = 0.9) or Fig. 5 (misspecified rho, a = 0.6, 0.75)."""
    well = figure == "fig4"
    setting = FIGURE_SETTINGS[figure]
    horizon, a_values = setting.horizon, setting.parameters
    make = well_specified_system if well else misspecified_controlled_system
    n_datasets = datasets or setting.datasets[scale]
    min_length = max(minimum_length(make(a_values[0]), horizon) + 20, setting.min_length)
    lengths = setting.lengths(scale, min_length, every_integer)
    config = _sweep_config(figure, scale, seed, a_values, horizon, lengths, n_datasets)

    def compute_chunk(keys):
        arrays = {}
        for a in a_values:
            loops, converged = control_chunk(make(a), keys, lengths, horizon)
            for name, loop in loops.items():
                arrays[f"a={a}/{name}/spectral_radius"] = np.asarray(loop.spectral_radius)
                arrays[f"a={a}/{name}/cost"] = np.asarray(loop.cost)
                arrays[f"a={a}/{name}/clipped_cost"] = np.asarray(loop.clipped_cost)
            arrays[f"a={a}/converged"] = converged
        return arrays

    def curves_for(arrays, a):
        field_of = lambda f: {n: arrays[f"a={a}/{n}/{f}"] for n in ESTIMATORS}  # noqa: E731
        return ControlCurves(
            lengths=lengths,
            spectral_radius=field_of("spectral_radius"),
            cost=field_of("cost"),
            clipped_cost=field_of("clipped_cost"),
            converged=arrays[f"a={a}/converged"],
            horizon=horizon,
            seed=seed,
        )

    def finish(arrays):
        note = f"{n_datasets} datasets, {lengths.size} values of N up to {lengths.max()}"
        curves = {a: curves_for(arrays, a) for a in a_values}
        summary: dict[str, Any] = {"monte_carlo": {}}
        for a, c in curves.items():
            summary["monte_carlo"][str(a)] = {
                name: {
                    "stabilising_fraction_at_min_N": float(c.stabilizing[name][:, 0].mean()),
                    "stabilising_fraction_at_max_N": float(c.stabilizing[name][:, -1].mean()),
                    "mean_clipped_cost_at_max_N": float(c.clipped_cost[name][:, -1].mean()),
                }
                for name in ESTIMATORS
            }
        if well:
            _, lqr_cost = lqr(make(a_values[0]))
            summary["references"] = {"lqr_cost": lqr_cost}
            return summary, plot_fig4(curves[a_values[0]], lqr_cost, note=note)
        population = {
            a: {
                name: closed_loop(make(a), K)
                for name, K in population_gains(make(a), horizon).items()
            }
            for a in a_values
        }
        summary["references"] = {
            str(a): {
                name: {"spectral_radius": float(loop.spectral_radius), "cost": float(loop.cost)}
                for name, loop in loops.items()
            }
            for a, loops in population.items()
        }
        return summary, plot_fig5(curves, population, note=note)

    return Run(figure, config, n_datasets, chunk_size or 250, compute_chunk, finish)


def _nonlinear_run(scale, seed, datasets, chunk_size) -> Run:
    """Fig. 6: prediction error against H at N = 300, both observation models."""
    setting = FIGURE_SETTINGS["fig6"]
    horizons = setting.horizons(scale)
    n_datasets = datasets or setting.datasets[scale]
    length = setting.min_length
    systems = {
        "well-specified": koopman.well_specified_koopman(),
        "misspecified": koopman.misspecified_koopman(),
    }
    config = {
        "figure": "fig6",
        "scale": scale,
        "seed": seed,
        "H": horizons.tolist(),
        "N": length,
        "n_datasets": n_datasets,
        "mu": setting.parameters[0],
        "sigma_w": 0.1,
        "sigma_v": 0.4,
        "noise_parameter": systems["misspecified"].noise_parameter,
    }

    def compute_chunk(keys):
        arrays = {}
        for setting, system in systems.items():
            values, converged = horizon_chunk(system, keys, horizons, length)
            arrays.update({f"{setting}/{name}": value for name, value in values.items()})
            arrays[f"{setting}/converged"] = converged
        return arrays

    def finish(arrays):
        curves, summary = {}, {"references": {}, "paired_z": {}}
        for setting, system in systems.items():
            limits = [koopman.limit_losses(system, int(h)) for h in horizons]
            curves[setting] = HorizonCurves(
                horizons=horizons,
                values={name: arrays[f"{setting}/{name}"] for name in ESTIMATORS},
                converged=arrays[f"{setting}/converged"],
                length=length,
                seed=seed,
                limits={name: np.array([lim[name] for lim in limits]) for name in limits[0]},
            )
            summary["references"][setting] = {
                name: values.tolist() for name, values in curves[setting].limits.items()
            }
            summary["paired_z"][setting] = {
                f"{first} - {second}": (
                    np.divide(*curves[setting].paired_difference(first, second)).tolist()
                )
                for first, second in (("I", "SS"), ("MS", "I"), ("MS", "SS"))
            }
        note = f"{n_datasets} datasets, N = {length}"
        return summary, plot_fig6(curves["well-specified"], curves["misspecified"], note=note)

    return Run("fig6", config, n_datasets, chunk_size or setting.chunk_size, compute_chunk, finish)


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
    if figure in ("fig1", "fig2"):
        return _loss_sweep_run(figure, scale, seed, every_integer, datasets, chunk_size)
    if figure in ("fig4", "fig5"):
        return _control_run(figure, scale, seed, every_integer, datasets, chunk_size)
    if figure == "fig3":
        return _example_bias_run(scale, seed)
    return _nonlinear_run(scale, seed, datasets, chunk_size)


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
            arrays = {k: np.asarray(v)[:n_real] for k, v in run.compute_chunk(sharded).items()}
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
        results = run.arrays_without_datasets()
    summary, figure = run.finish(results)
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
