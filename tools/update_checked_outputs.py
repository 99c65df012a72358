"""Store the build's outputs of the ``# NBVAL_CHECK_OUTPUT`` cells in the committed chapters.

After a deliberate change to what a checked cell prints, run ``make strict-book`` and then
``.venv/bin/python tools/update_checked_outputs.py``: every checked cell gets the outputs of
the build's execution (read from ``_build/.jupyter_cache``) except ``glue`` records, every
other code cell stays without outputs. Review the diff before committing it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat
from jupyter_cache import get_cache
from nbval.plugin import coalesce_streams

ROOT = Path(__file__).resolve().parent.parent
MARKER = "# NBVAL_CHECK_OUTPUT"


def _printed(outputs: list) -> list:
    """The outputs with streams merged (how nbval compares them), for a change test."""
    return [dict(o) for o in coalesce_streams([nbformat.from_dict(o) for o in outputs])]


def _is_glue(output) -> bool:
    """A myst-nb ``glue`` record: not printed, full precision, so not stored with the chapter."""
    return "scrapbook" in output.get("metadata", {})


def main() -> int:
    """Copy the checked cells' executed outputs into ``book/*.ipynb``."""
    cache = get_cache(str(ROOT / "_build" / ".jupyter_cache"))
    for path in sorted((ROOT / "book").glob("*.ipynb")):
        committed = nbformat.read(path, as_version=4)
        try:
            executed = cache.merge_match_into_notebook(committed)[1]
        except KeyError:
            print(f"{path.name}: not in the build's cache (run make strict-book)", file=sys.stderr)
            return 1
        changed = 0
        for cell, ran in zip(committed.cells, executed.cells, strict=True):
            if cell.cell_type != "code" or MARKER not in cell.source:
                continue
            outputs = [o for o in ran.outputs if not _is_glue(o)]
            if _printed(cell.outputs) != _printed(outputs):
                cell.outputs, changed = outputs, changed + 1
        if changed:
            nbformat.write(committed, path)
            print(f"{path.name}: {changed} checked cell(s) updated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
