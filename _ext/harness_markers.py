"""Sphinx extension: the test harness's markers are not shown on the book's pages.

A chapter's code cell whose printed output is checked starts with the line
``# NBVAL_CHECK_OUTPUT``: nbval's marker, which the chapters' tooling keys on
(``tools/strip_outputs.py``, ``tools/update_checked_outputs.py``, ``tests/book``). It is an
instruction to the harness, not part of the code a reader reads, so this removes every
``# NBVAL_...`` marker line from the displayed code of each page; the notebooks keep it.
"""

from __future__ import annotations

import re

from docutils import nodes

MARKER_LINE = re.compile(r"^[ \t]*# NBVAL_[A-Z_]+[ \t]*(\n|$)", flags=re.MULTILINE)


def without_markers(source: str) -> str:
    """``source`` without its ``# NBVAL_...`` marker lines."""
    return MARKER_LINE.sub("", source)


def _hide_markers(app, doctree) -> None:
    for block in list(doctree.findall(nodes.literal_block)):
        text = block.astext()
        cleaned = without_markers(text)
        if cleaned != text:
            block[:] = [nodes.Text(cleaned)]
            block.rawsource = cleaned


def setup(app) -> dict:
    """Register the clean-up with Sphinx."""
    app.connect("doctree-read", _hide_markers)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
