"""Clear the outputs of every chapter cell that is not a checked cell (pre-commit's hook).

Chapters are committed without outputs, except the ``# NBVAL_CHECK_OUTPUT`` cells, whose
outputs ``tests/book`` compares with the build's execution. ``python tools/strip_outputs.py
[NOTEBOOK ...]`` (default: ``book/*.ipynb``) clears the rest in place and exits with status
1 when it changed a file, so that pre-commit stops the commit for a second look.
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parent.parent
MARKER = "# NBVAL_CHECK_OUTPUT"


def strip(path: Path) -> bool:
    """Clear the outputs and execution counts of the unchecked code cells; True if changed."""
    notebook = nbformat.read(path, as_version=4)
    changed = False
    for cell in notebook.cells:
        if cell.cell_type != "code" or MARKER in cell.source:
            continue
        if cell.outputs or cell.execution_count is not None:
            cell.outputs, cell.execution_count, changed = [], None, True
    if changed:
        nbformat.write(notebook, path)
    return changed


def main(paths: list[str]) -> int:
    """Strip each notebook of ``paths`` (default: every chapter); 1 if any changed."""
    notebooks = [Path(p) for p in paths] or sorted((ROOT / "book").glob("*.ipynb"))
    changed = [path for path in notebooks if strip(path)]
    for path in changed:
        print(f"{path}: outputs of unchecked cells cleared")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
