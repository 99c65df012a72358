"""Every chapter has a text twin (jupytext percent format, ``book/NAME.py``) that is in sync.

The twins make a chapter's change reviewable as a text diff. After editing a chapter, run
``make twins`` (or ``jupytext --to py:percent book/NAME.ipynb``) and commit both files.
"""

from pathlib import Path

import pytest

BOOK = Path(__file__).resolve().parents[1] / "book"
CHAPTERS = sorted(BOOK.glob("*.ipynb"))


@pytest.fixture(scope="module")
def jupytext():
    """jupytext, imported when a test here runs, not when pytest collects this file (as every
    worker does): it imports nbformat, whose JSON-schema validators take seconds to build."""
    import jupytext

    return jupytext


@pytest.mark.parametrize("chapter", CHAPTERS, ids=[path.stem for path in CHAPTERS])
def test_text_twin_is_in_sync(chapter, jupytext):
    twin = chapter.with_suffix(".py")
    assert twin.exists(), f"{twin.name} missing: run make twins"
    expected = jupytext.writes(jupytext.read(chapter), fmt="py:percent")
    assert twin.read_text() == expected, f"{twin.name} is out of sync: run make twins"


def test_a_changed_chapter_is_detected(tmp_path, jupytext):
    """The comparison above can fail: a twin of an edited notebook no longer matches."""
    notebook = jupytext.read(CHAPTERS[0])
    before = jupytext.writes(notebook, fmt="py:percent")
    notebook.cells[0].source += "\nedited"
    assert jupytext.writes(notebook, fmt="py:percent") != before


def test_the_strip_hook_clears_only_unchecked_outputs(tmp_path):
    """tools/strip_outputs.py (the pre-commit hook) keeps a checked cell's output, clears the
    others, and reports the change by its exit status."""
    import importlib.util

    import nbformat

    spec = importlib.util.spec_from_file_location(
        "strip_outputs", BOOK.parent / "tools" / "strip_outputs.py"
    )
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    output = nbformat.v4.new_output("stream", name="stdout", text="1.0\n")
    checked = nbformat.v4.new_code_cell("# NBVAL_CHECK_OUTPUT\nprint(1.0)", outputs=[output])
    unchecked = nbformat.v4.new_code_cell("print(2.0)", outputs=[output], execution_count=3)
    path = tmp_path / "chapter.ipynb"
    nbformat.write(nbformat.v4.new_notebook(cells=[checked, unchecked]), path)
    assert tool.main([str(path)]) == 1
    cells = nbformat.read(path, as_version=4).cells
    assert cells[0].outputs and not cells[1].outputs and cells[1].execution_count is None
    assert tool.main([str(path)]) == 0  # nothing left to clear
