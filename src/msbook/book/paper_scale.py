"""The paper-scale page: a table of what ``msbook reproduce`` ran, and the figures side by side.

Reads the summaries (``FIGURE.json``) and pictures (``FIGURE.png``) that ``msbook reproduce``
wrote under ``DIRECTORY/paper`` and ``DIRECTORY/reduced``; a figure not run at a scale says so.
"""

from __future__ import annotations

import json
from pathlib import Path

from msbook.book.status import ROWS
from msbook.reproduce import FIGURES

SCALES = ("paper", "reduced")


def _scale_cells(directory: Path, figure: str, scale: str) -> list[str]:
    """(what was run, its compute time) for one figure at one scale."""
    path = directory / scale / f"{figure}.json"
    if not path.exists():
        return ["not run", "—"]
    summary = json.loads(path.read_text())
    config = summary["config"]
    if "n_datasets" not in config:
        return ["closed form", "< 1 s"]
    sweep = (
        f"{len(config['H'])} H at N = {config['N']}"
        if "N" in config
        else f"{len(config['lengths'])} N"
    )
    return [
        f"{config['n_datasets']:,} datasets × {sweep}",
        f"{summary['compute_seconds_all_chunks']:.0f} s",
    ]


def paper_scale_page(directory: Path | str) -> str:
    """The page's Markdown: one table row per figure (with its status verdict), then pictures."""
    directory = Path(directory)
    verdicts = {row.item.split(" (")[0]: (row.verdict, row.note) for row in ROWS}
    lines = [
        "| figure | paper scale | compute time | reduced scale | compute time | verdict |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    pictures = []
    for figure in FIGURES:
        cells = [cell for scale in SCALES for cell in _scale_cells(directory, figure, scale)]
        name = f"Fig. {figure[-1]}"
        verdict, note = verdicts[name]
        lines.append(
            f"| {name} | {cells[0]} | {cells[1]} | {cells[2]} | {cells[3]} "
            f"| **{verdict}**: {note} |"
        )
        images = [
            f"![{name}, {scale} scale]({directory.as_posix()}/{scale}/{figure}.png)"
            if (directory / scale / f"{figure}.png").exists()
            else "not run"
            for scale in SCALES
        ]
        pictures.append(
            f"### {name}\n\n| paper scale | reduced scale |\n| --- | --- |\n"
            f"| {images[0]} | {images[1]} |"
        )
    return "\n".join(lines) + "\n\n" + "\n\n".join(pictures)
