"""Checked chapter outputs, compared against the book build's own execution.

`make test` executes every chapter once, in the strict cold build (`jupyter-book build --all
-W`, which fails on any cell that raises). This module then checks what nbval's ``--nbval-lax``
mode checks on top of that: every cell marked ``# NBVAL_CHECK_OUTPUT`` printed exactly what
the committed notebook stores. It reads the executed notebooks from the build's execution cache
(``_build/.jupyter_cache``, matched by the hash of the committed code cells, so a chapter edited
since the build is reported, not compared) instead of executing the chapters a second time.
(Not from ``_build/jupyter_execute/``: on a cache hit myst-nb writes the *input* notebook
there, committed outputs included.) It compares them as nbval does (streams coalesced per
name, ``text/plain`` of results and displays) except that stderr is not compared: it carries
machine-dependent warnings (JAX's platform notices), never a checked number.
``pytest --nbval-lax book`` (``make nbval``) still runs the same check by re-executing.
"""

from __future__ import annotations

import difflib
from pathlib import Path

import nbformat
import pytest
from jupyter_cache import get_cache
from nbval.plugin import coalesce_streams

ROOT = Path(__file__).resolve().parents[2]
BOOK = ROOT / "book"
CACHE = ROOT / "_build" / ".jupyter_cache"
MARKER = "# NBVAL_CHECK_OUTPUT"
CHAPTERS = sorted(BOOK.glob("*.ipynb"))


def comparable_outputs(outputs: list) -> list[tuple[str, str]]:
    """(kind, text) of the outputs nbval compares: stdout and ``text/plain``, in order."""
    compared = []
    for output in coalesce_streams([nbformat.from_dict(o) for o in outputs]):
        if output.output_type == "stream" and output.name == "stdout":
            compared.append(("stdout", output.text))
        elif output.output_type in ("execute_result", "display_data"):
            if "text/plain" in output.get("data", {}):
                compared.append(("text/plain", output.data["text/plain"]))
        elif output.output_type == "error":
            compared.append(("error", f"{output.ename}: {output.evalue}"))
    return compared


def checked_cells(notebook) -> list[tuple[int, nbformat.NotebookNode]]:
    """(index, cell) of the code cells marked for output checking."""
    return [
        (index, cell)
        for index, cell in enumerate(notebook.cells)
        if cell.cell_type == "code" and MARKER in cell.source
    ]


def executed_version(committed) -> nbformat.NotebookNode:
    """The build's execution of this notebook (its code cells with their outputs)."""
    if not CACHE.is_dir():
        pytest.fail(f"{CACHE} is missing: run the strict build first (make strict-book)")
    try:
        return get_cache(str(CACHE)).merge_match_into_notebook(committed)[1]
    except KeyError:
        pytest.fail("not in the build's cache: not executed, or edited since (make strict-book)")


@pytest.mark.parametrize("path", CHAPTERS, ids=[p.stem for p in CHAPTERS])
def test_checked_outputs_match(path: Path):
    committed = nbformat.read(path, as_version=4)
    cells = checked_cells(committed)
    if not cells:
        pytest.skip("no checked cells")
    executed = executed_version(committed)
    assert len(executed.cells) == len(committed.cells)
    for index, cell in cells:
        ran = executed.cells[index]
        expected, actual = comparable_outputs(cell.outputs), comparable_outputs(ran.outputs)
        if expected != actual:
            diff = difflib.unified_diff(
                [f"{kind}: {line}" for kind, text in expected for line in text.splitlines()],
                [f"{kind}: {line}" for kind, text in actual for line in text.splitlines()],
                "committed",
                "executed",
                lineterm="",
            )
            pytest.fail(f"{path.name} cell {index} printed other output:\n" + "\n".join(diff))


def test_comparison_coalesces_streams_ignores_stderr_and_sees_one_digit():
    def stream(name, text):
        return {"output_type": "stream", "name": name, "text": text}

    stored = [stream("stdout", "a = 0.5: 116.546\nb\n")]
    split = [stream("stdout", "a = 0.5: 116"), stream("stderr", "W: no GPU\n")]
    split.append(stream("stdout", ".546\nb\n"))
    assert comparable_outputs(split) == comparable_outputs(stored)
    changed = [stream("stdout", "a = 0.5: 116.547\nb\n")]
    assert comparable_outputs(changed) != comparable_outputs(stored)
    result = [{"output_type": "execute_result", "data": {"text/plain": "3"}, "metadata": {}}]
    result[0]["execution_count"] = 1
    assert comparable_outputs(result) == [("text/plain", "3")]


def test_every_chapter_has_checked_cells():
    """The comparison above skips a chapter without checked cells: for a marker that the
    reader of the notebooks no longer finds, every chapter of the paper must have some."""
    chapters = ("well_specified", "misspecified", "control", "nonlinear")
    for name in (*chapters, "finite_n_theory", "which_predictor"):
        assert checked_cells(nbformat.read(BOOK / f"{name}.ipynb", as_version=4)), name


PAGE_WIDTH = 88
"""Characters of a printed line that the book's pages show without cutting it off."""
HIDDEN = {"remove-output", "remove-cell"}


@pytest.mark.parametrize("path", CHAPTERS, ids=[p.stem for p in CHAPTERS])
def test_printed_lines_fit_the_page(path: Path):
    """Every line a shown cell prints (stdout, in the build's execution) fits the page."""
    executed = executed_version(nbformat.read(path, as_version=4))
    too_wide = [
        f"cell {index}: {line}"
        for index, cell in enumerate(executed.cells)
        if cell.cell_type == "code" and not HIDDEN & set(cell.metadata.get("tags", []))
        for kind, text in comparable_outputs(cell.outputs)
        if kind == "stdout"
        for line in text.splitlines()
        if len(line) > PAGE_WIDTH
    ]
    heading = f"{path.name} prints lines wider than {PAGE_WIDTH}:"
    assert not too_wide, "\n".join([heading, *too_wide])
