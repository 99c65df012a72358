"""The built book's pages, as `make test`'s strict build writes them (``_build/html``)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "_ext"))
from harness_markers import without_markers  # noqa: E402

HTML = ROOT / "_build" / "html" / "book"
CHAPTERS = sorted((ROOT / "book").glob("*.ipynb"))


def test_marker_lines_are_removed_and_nothing_else():
    source = "# NBVAL_CHECK_OUTPUT\nx = 1  # NBVAL_CHECK_OUTPUT stays inside a line\nprint(x)\n"
    assert without_markers(source) == "x = 1  # NBVAL_CHECK_OUTPUT stays inside a line\nprint(x)\n"
    assert without_markers("print(1)\n    # NBVAL_SKIP\n") == "print(1)\n"
    prose = "# checked by NBVAL_CHECK_OUTPUT\n"
    assert without_markers(prose) == prose


@pytest.mark.parametrize("path", CHAPTERS, ids=[p.stem for p in CHAPTERS])
def test_pages_show_the_code_without_the_harness_markers(path: Path):
    """Every chapter's checked cells keep their marker in the notebook; its page shows their
    code without it."""
    page = HTML / f"{path.stem}.html"
    if not page.is_file():
        pytest.fail(f"{page} is missing: run the strict build first (make strict-book)")
    text = page.read_text(encoding="utf-8")
    assert "NBVAL_" not in text
    notebook = nbformat.read(path, as_version=4)
    for cell in notebook.cells:
        if cell.cell_type == "code" and "# NBVAL_CHECK_OUTPUT" in cell.source:
            first_code_line = without_markers(cell.source).strip().splitlines()[0]
            name = max(re.findall(r"\w+", first_code_line), key=len)  # one highlighted token
            assert name in text, (path.stem, first_code_line)
