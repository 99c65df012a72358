"""Every chapter has a text twin (jupytext percent format, ``book/NAME.py``) that is in sync.

The twins make a chapter's change reviewable as a text diff. After editing a chapter, run
``make twins`` (or ``jupytext --to py:percent book/NAME.ipynb``) and commit both files.
"""

from pathlib import Path

import jupytext
import pytest

BOOK = Path(__file__).resolve().parents[1] / "book"
CHAPTERS = sorted(BOOK.glob("*.ipynb"))


@pytest.mark.parametrize("chapter", CHAPTERS, ids=[path.stem for path in CHAPTERS])
def test_text_twin_is_in_sync(chapter):
    twin = chapter.with_suffix(".py")
    assert twin.exists(), f"{twin.name} missing: run make twins"
    expected = jupytext.writes(jupytext.read(chapter), fmt="py:percent")
    assert twin.read_text() == expected, f"{twin.name} is out of sync: run make twins"


def test_a_changed_chapter_is_detected(tmp_path):
    """The comparison above can fail: a twin of an edited notebook no longer matches."""
    notebook = jupytext.read(CHAPTERS[0])
    before = jupytext.writes(notebook, fmt="py:percent")
    notebook.cells[0].source += "\nedited"
    assert jupytext.writes(notebook, fmt="py:percent") != before
