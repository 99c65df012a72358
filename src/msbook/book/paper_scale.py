"""The paper-scale page: a table of what ``msbook reproduce`` ran, and the figures side by side.

Reads the summaries (``FIGURE.json``) and pictures (``FIGURE.png``) that ``msbook reproduce``
wrote under ``DIRECTORY/paper`` and ``DIRECTORY/reduced``; a figure not run at a scale says so.
"""

from __future__ import annotations

import json
from pathlib import Path

from msbook.book.status import ROWS
from msbook.experiments.figure_settings import REPRODUCE_SCALES
from msbook.run.reproduce import FIGURES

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
    """
    chunks = summary.get("chunks", {})
    if "workers" in summary and chunks.get("computed_this_call") == chunks.get("total"):
        processes = "process" if summary["workers"] == 1 else "processes"
        return f"{summary['wall_seconds_this_call']:.0f} s wall ({summary['workers']} {processes})"
    return f"{summary['compute_seconds_all_chunks']:.0f} s of compute"


def unconverged_fits(summary: dict) -> str:
    """The I fits that did not converge, summed over the figure's systems ("—": not counted)."""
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
