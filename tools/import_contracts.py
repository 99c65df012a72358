"""An import-linter contract type for names that a layer's own code must not use.

import-linter's ``forbidden`` contract sees an external package as its top-level node only
(``jax``, never ``jax.random``), so it cannot keep a layer off one submodule of a package that
the layer needs. The ``forbidden_use`` contract reads the source of each module of
``source_modules`` (each a package with its descendants) and fails on every line that imports
or reaches one of ``forbidden_names``, or a name below it:

    import jax.random            from jax import random          from jax.random import split
    import jax; jax.random.split(...)                            import jax as j; j.random.key

It checks the modules' own code, not what they import: a layer below may use the name (that
is what the layer below is for). Registered in ``pyproject.toml``:

    [tool.importlinter]
    contract_types = ["forbidden_use: tools.import_contracts.ForbiddenUseContract"]
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path
from typing import Any

from grimp import ImportGraph
from importlinter import Contract, ContractCheck, fields, output
from importlinter.domain.helpers import module_expressions_to_modules


def _is_under(name: str, forbidden: set[str]) -> str | None:
    """The forbidden name that ``name`` is or lies below, if any."""
    for candidate in sorted(forbidden):
        if name == candidate or name.startswith(candidate + "."):
            return candidate
    return None


def _dotted(node: ast.expr) -> tuple[str, str] | None:
    """(base name, rest) of an attribute chain ``a.b.c`` -> ("a", "b.c"); None otherwise."""
    parts: list[str] = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return node.id, ".".join(reversed(parts))


def forbidden_uses(source: str, forbidden: set[str]) -> list[tuple[int, str]]:
    """(line, forbidden name) of each line of ``source`` that imports or reaches a forbidden name.

    Parameters
    ----------
    source : str
        The text of a Python module.
    forbidden : set of str
        Dotted names such as ``"jax.random"``.

    Returns
    -------
    list of (int, str)
        Sorted, one entry per line and name.
    """
    tree = ast.parse(source)
    bound: dict[str, str] = {}  # a local name -> the dotted name that it stands for
    uses: set[tuple[int, str | None]] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                uses.add((node.lineno, _is_under(alias.name, forbidden)))
                local = alias.asname or alias.name.split(".")[0]
                bound[local] = alias.name if alias.asname else local
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            for alias in node.names:
                name = f"{node.module}.{alias.name}"
                uses.add((node.lineno, _is_under(node.module, forbidden)))
                uses.add((node.lineno, _is_under(name, forbidden)))
                bound[alias.asname or alias.name] = name
    for node in ast.walk(tree):
        chain = _dotted(node) if isinstance(node, ast.Attribute) else None
        if chain is not None and chain[0] in bound:
            uses.add((node.lineno, _is_under(f"{bound[chain[0]]}.{chain[1]}", forbidden)))
    return sorted((line, name) for line, name in uses if name is not None)


def _source_path(module: str) -> Path:
    """The file of ``module`` (its ``__init__.py`` for a package), found without importing it."""
    root, *parts = module.split(".")
    spec = importlib.util.find_spec(root)
    if spec is None or not spec.submodule_search_locations:
        raise ValueError(f"cannot find the package {root!r}")
    base = Path(next(iter(spec.submodule_search_locations)), *parts)
    return base / "__init__.py" if base.is_dir() else base.with_suffix(".py")


class ForbiddenUseContract(Contract):
    """``source_modules`` (packages) neither import nor reach ``forbidden_names`` in their code.

    Configuration options:
        - source_modules:  module expressions; each matching module and its descendants.
        - forbidden_names: dotted names (``jax.random``), external or not, and what lies below.
    """

    type_name = "forbidden_use"

    source_modules = fields.SetField(subfield=fields.ModuleExpressionField())
    forbidden_names = fields.SetField(subfield=fields.StringField())

    def check(self, graph: ImportGraph, verbose: bool) -> ContractCheck:
        """Read every source module and list the lines that use a forbidden name."""
        modules = module_expressions_to_modules(
            graph, self.source_modules, as_packages=True, raise_if_unmatched=True
        )
        forbidden = {str(name) for name in self.forbidden_names}
        found: list[dict[str, Any]] = []
        for module in sorted(modules, key=lambda m: m.name):
            path = _source_path(module.name)
            text = path.read_text(encoding="utf-8")
            lines = text.splitlines()
            for line, name in forbidden_uses(text, forbidden):
                found.append(
                    {"module": module.name, "line": line, "name": name, "text": lines[line - 1]}
                )
        return ContractCheck(kept=not found, metadata={"uses": found})

    def render_broken_contract(self, check: ContractCheck) -> None:
        """One line per use: module, line number, the forbidden name and the line itself."""
        for use in check.metadata["uses"]:
            output.print_error(f"{use['module']}:{use['line']} uses {use['name']}:", bold=True)
            output.indent_cursor()
            output.print_error(use["text"].strip(), bold=False)
            output.new_line()
