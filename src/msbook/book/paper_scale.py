"""The committed summaries: loaded with their hash check, and the paper-scale page.

Reads the summaries (``FIGURE.json``) and pictures (``FIGURE.png``) that ``msbook reproduce``
wrote under ``DIRECTORY/paper`` and ``DIRECTORY/reduced``. A chapter reads a summary with
:func:`load_summary` (``ms.load_summary``), which checks that it is of this code's
configuration; the page (:func:`paper_scale_page`) shows what was run at each scale, and a
figure not run at a scale says so.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from msbook.book.status import ROWS
from msbook.experiments import forecasting, identifier_comparison
from msbook.experiments.figure_settings import REPRODUCE_SCALES
from msbook.run import real_series
from msbook.run.chunk_store import ResultsMismatchError, config_hash, read_json
from msbook.run.reproduce import FIGURES, make_run

__all__ = [
    "COLUMNS",
    "JOBS",
    "ROW_NAMES",
    "UNHASHED",
    "load_summary",
    "paper_scale_page",
    "run_time",
    "unconverged_fits",
]

UNHASHED = ("clear-calibration",)
"""The summaries written by a tool outside ``msbook reproduce`` (``tools/calibrate_clear.py``),
which carry no configuration hash."""

JOBS = (real_series.FIGURE, identifier_comparison.FIGURE, forecasting.COVERAGE_FIGURE)
"""The single-scale jobs of ``msbook reproduce`` whose summaries carry a configuration hash."""


def _expected_config(name: str, scale: str, seed: int) -> dict[str, Any]:
    """The configuration that this code gives the run ``name`` at ``scale`` and ``seed``."""
    if name in FIGURES:
        return make_run(name, scale, seed=seed).config
    if name == real_series.FIGURE:
        return real_series.config(seed)
    if name == identifier_comparison.FIGURE:
        return identifier_comparison.config(seed)
    return forecasting.coverage_config()


def load_summary(
    name: str, scale: str = "paper", seed: int | None = None, directory: Path | str = "paper_scale"
) -> dict[str, Any]:
    """A committed summary of ``msbook reproduce``, checked to be of this code's configuration.

    The summary's configuration must be the one that this code gives the run ``name`` at
    ``scale`` (its systems, lengths, number of datasets, seed), and its ``config_hash`` that
    configuration's hash (with msbook's version): a summary of other code or settings is
    refused rather than read.

    Parameters
    ----------
    name : str
        A figure of ``msbook reproduce`` (``"fig1"`` ... ``"fig6"``, ``"crossovers"``,
        ``"finite_n"``, ``"control_constants"``), one of :data:`JOBS` (``"real-series"``,
        ``"identifier-comparison"``, ``"forecast-coverage"``), or one of :data:`UNHASHED`,
        which is read without a check.
    scale : str
        "paper" or "reduced": the folder under ``directory``.
    seed : int, optional
        The seed the run must have; by default the one its configuration records.
    directory : pathlib.Path or str
        Where ``msbook reproduce`` wrote its ``paper`` and ``reduced`` folders; by default
        ``paper_scale`` in the working directory (the book's folder, where the chapters run).

    Returns
    -------
    dict
        The summary, as ``DIRECTORY/SCALE/NAME.json`` holds it.

    Raises
    ------
    ValueError
        If ``name`` is not a known summary.
    msbook.run.chunk_store.ResultsMismatchError
        If the summary is of another configuration.

    Examples
    --------
    The chapters run in the book's folder, where ``directory`` is the default; from elsewhere
    name it (here the repository's ``book/paper_scale``):

    >>> from pathlib import Path
    >>> import msbook as ms
    >>> folder = Path(ms.__file__).parents[2] / "book" / "paper_scale"
    >>> summary = ms.load_summary("control_constants", directory=folder)
    >>> summary["config"]["a"], summary["config"]["n_datasets"]
    ([0.5, 0.9], 1000)
    >>> round(summary["constants"]["0.5"]["MS"]["theory"], 4)
    3.8809
    """
    known = (*FIGURES, *JOBS, *UNHASHED)
    if name not in known:
        raise ValueError(f"unknown summary {name!r}; one of {', '.join(known)}")
    path = Path(directory) / scale / f"{name}.json"
    recovery = (
        "run the tool that writes it again (UNHASHED)"
        if name in UNHASHED
        else f"run `msbook reproduce {name} --scale {scale}` again"
    )
    summary = read_json(path, recovery)
    if name in UNHASHED:
        return summary
    recorded = summary["config"].get("seed", 0) if seed is None else seed
    config = _expected_config(name, scale, recorded)
    expected = config_hash(config)
    if summary.get("config_hash") != expected or summary["config"] != json.loads(
        json.dumps(config)
    ):
        raise ResultsMismatchError(
            f"{path} is of another configuration (hash {summary.get('config_hash')}, this "
            f"code's at seed {recorded}: {expected}); {recovery} with --seed {recorded}"
        )
    return summary


COLUMNS = REPRODUCE_SCALES[::-1]
"""The scales in the order of the page's columns: paper scale first."""
ROW_NAMES = {
    "crossovers": "Crossover lengths N*",
    "finite_n": "Finite-N constants v_X",
    "control_constants": "Prop. V.1",
}
"""The status rows of the runs that are not one of the paper's figures."""


def run_time(summary: dict) -> str:
    """A run's time, as wall-clock seconds or as summed compute.

    Wall-clock seconds and processes when one call computed every chunk, else (a resumed
    run, or a summary without a count of workers) the chunks' summed compute seconds.

    Parameters
    ----------
    summary : dict
        A summary of ``msbook reproduce`` (:func:`load_summary`).

    Returns
    -------
    str
        E.g. "30 s wall (2 processes)" or "31 s of compute".
    """
    chunks = summary.get("chunks", {})
    if "workers" in summary and chunks.get("computed_this_call") == chunks.get("total"):
        processes = "process" if summary["workers"] == 1 else "processes"
        return f"{summary['wall_seconds_this_call']:.0f} s wall ({summary['workers']} {processes})"
    return f"{summary['compute_seconds_all_chunks']:.0f} s of compute"


def unconverged_fits(summary: dict) -> str:
    """The I fits that did not converge, summed over the figure's systems.

    Parameters
    ----------
    summary : dict
        A summary of ``msbook reproduce`` (:func:`load_summary`).

    Returns
    -------
    str
        The count with thousands separators, or "—" where the summary does not count them.
    """
    counts = summary.get("unconverged_I_fits")
    return "—" if counts is None else f"{sum(counts.values()):,}"


def _scale_cells(directory: Path, figure: str, scale: str) -> list[str]:
    """(what was run, its time, unconverged I fits) for one figure at one scale."""
    path = directory / scale / f"{figure}.json"
    if not path.exists():
        return ["not run", "—", "—"]
    summary = json.loads(path.read_text())
    config = summary["config"]
    if "n_datasets" not in config:
        return ["closed form", "< 1 s", "—"]
    lengths = config.get("lengths", [])
    if "N" in config:
        sweep = f"{len(config['H'])} H at N = {config['N']}"
    elif isinstance(lengths, dict):  # one grid per system (the crossovers)
        sweep = f"{len(next(iter(lengths.values())))} N per system"
    else:
        sweep = f"{len(lengths)} N"
    return [
        f"{config['n_datasets']:,} datasets × {sweep}",
        run_time(summary),
        unconverged_fits(summary),
    ]


def paper_scale_page(directory: Path | str) -> str:
    """The page's Markdown: one table row per figure (with its status verdict), then pictures.

    Parameters
    ----------
    directory : pathlib.Path or str
        Where ``msbook reproduce`` wrote its ``paper`` and ``reduced`` folders.

    Returns
    -------
    str
        The page's Markdown.
    """
    directory = Path(directory)
    verdicts = {row.item.split(" (")[0]: (row.verdict, row.note) for row in ROWS}
    lines = [
        "| figure | paper scale | time | unconverged I fits | reduced scale | time "
        "| unconverged I fits | verdict |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    pictures = []
    for figure in FIGURES:
        cells = [cell for scale in COLUMNS for cell in _scale_cells(directory, figure, scale)]
        name = ROW_NAMES.get(figure, f"Fig. {figure[-1]}")
        verdict, note = verdicts[name]
        lines.append(f"| {name} | {' | '.join(cells)} | **{verdict}**: {note} |")
        images = [
            f"![{name}, {scale} scale]({directory.as_posix()}/{scale}/{figure}.png)"
            if (directory / scale / f"{figure}.png").exists()
            else "not run"
            for scale in COLUMNS
        ]
        pictures.append(
            f"### {name}\n\n| paper scale | reduced scale |\n| --- | --- |\n"
            f"| {images[0]} | {images[1]} |"
        )
    return "\n".join(lines) + "\n\n" + "\n\n".join(pictures)
