"""The status page cannot claim a check that does not exist or link to a missing section."""

import ast
import json
import re
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import pytest

from msbook.book.status import ROWS, VERDICTS, Row, status_markdown

ROOT = Path(__file__).resolve().parents[1]
BOOK = ROOT / "book"


def _book_text() -> str:
    parts = [path.read_text() for path in BOOK.glob("*.md")]
    for notebook in BOOK.glob("*.ipynb"):
        cells = json.loads(notebook.read_text())["cells"]
        parts += ["".join(cell["source"]) for cell in cells if cell["cell_type"] == "markdown"]
    return "\n".join(parts)


LABELS = set(re.findall(r"^\((\S+)\)=\s*$", _book_text(), flags=re.MULTILINE))


SKIPPING = {"skip", "skipif", "xfail"}


def _decorator_name(decorator: ast.expr) -> str:
    """The last attribute of a decorator: ``checks`` for ``@pytest.mark.checks(...)``."""
    target = decorator.func if isinstance(decorator, ast.Call) else decorator
    return target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")


def _asserts(node: ast.AST, helpers: frozenset[str] = frozenset()) -> bool:
    """Whether ``node`` contains an ``assert``, a ``pytest.raises``, an ``assert_*`` call or a
    call of one of ``helpers`` (functions of the same file that assert)."""
    for child in ast.walk(node):
        if isinstance(child, ast.Assert):
            return True
        if isinstance(child, ast.Call):
            if isinstance(child.func, ast.Name) and child.func.id in helpers:
                return True
            function = child.func
            name = (
                function.attr
                if isinstance(function, ast.Attribute)
                else getattr(function, "id", "")
            )
            if name == "raises" or name.lstrip("_").startswith("assert"):
                return True
    return False


class CitedTest(NamedTuple):
    """What the AST of one test function says about it."""

    checks: set[str]
    skipped: bool
    asserts: bool


def _test_functions(source: str) -> dict[str, CitedTest]:
    """Test function name -> its ``@pytest.mark.checks(...)`` items, skip marks and asserts."""
    tree = ast.parse(source)
    definitions = [node for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)]
    helpers = frozenset(node.name for node in definitions if _asserts(node))
    functions = {}
    for node in definitions:
        named, skipped = set(), False
        for decorator in node.decorator_list:
            name = _decorator_name(decorator)
            if name == "checks" and isinstance(decorator, ast.Call):
                named |= {arg.value for arg in decorator.args if isinstance(arg, ast.Constant)}
            skipped |= name in SKIPPING
        functions[node.name] = CitedTest(named, skipped, _asserts(node, helpers))
    return functions


def _cell_items(cell: dict) -> set[str]:
    """The items a notebook cell's ``checks: A`` tags name (tags, not visible comments; one
    item per tag, since a tag cannot hold a comma)."""
    items = set()
    for tag in cell.get("metadata", {}).get("tags", []):
        if tag.startswith("checks:"):
            items |= {item.strip() for item in tag.removeprefix("checks:").split(",")}
    return items


def _cell_asserts(source: str) -> bool:
    """Whether a cell's code (IPython magics dropped) has an ``assert`` statement or an
    ``assert_*`` call (``ms.assert_exceeds``: a claim with its margin)."""
    code = "\n".join(
        line for line in source.splitlines() if not line.lstrip().startswith(("%", "!"))
    )
    return _asserts(ast.parse(code))


def _row_problems(row: Row, collected: set[str], root: Path = ROOT) -> list[str]:
    """Why ``row``'s checks do not test it ([] if they do).

    A cited test must be collected by pytest (``collected``: node ids without parameters),
    marked as checking the row's key, not skipped, and assert something; a cited chapter cell
    must contain the cited text and an ``assert`` statement, and carry a ``checks:`` tag naming it.
    """
    problems = [] if row.verdict in VERDICTS else [f"unknown verdict {row.verdict!r}"]
    for check in row.checks:
        file, _, name = check.partition("::")
        path = root / file
        if not path.exists():
            problems.append(f"{check}: no such file")
        elif file.endswith(".py"):
            function = _test_functions(path.read_text()).get(name)
            if check not in collected or function is None:
                problems.append(f"{check}: not a collected test")
            elif row.key not in function.checks:
                problems.append(f"{check} is not marked as checking {row.key}")
            elif function.skipped:
                problems.append(f"{check} is skipped or expected to fail")
            elif not function.asserts:
                problems.append(f"{check} asserts nothing")
        else:
            cells = json.loads(path.read_text())["cells"]
            matching = [
                cell
                for cell in cells
                if cell["cell_type"] == "code"
                and name in "".join(cell["source"])
                and _cell_asserts("".join(cell["source"]))
            ]
            if not any(row.key in _cell_items(cell) for cell in matching):
                problems.append(f"{check}: no cell with an assert names {row.key} in a checks tag")
    return problems


@pytest.fixture(scope="module")
def collected(request) -> set[str]:
    """Node ids (parameters dropped) of the tests pytest collected for the cited files.

    Under `make test` every worker collects the whole suite; a file this session did not
    collect (``pytest tests/test_status.py`` alone) is collected in a subprocess."""
    cited = {check.partition("::")[0] for row in ROWS for check in row.checks}
    cited = {file for file in cited if file.endswith(".py")}
    ids = {item.nodeid.split("[")[0] for item in request.session.items}
    missing = sorted(file for file in cited if not any(i.startswith(file + "::") for i in ids))
    if missing:
        listing = subprocess.run(
            [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:xdist", *missing],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        ids |= {line.split("[")[0] for line in listing.splitlines() if "::" in line}
    return ids


@pytest.mark.parametrize("row", ROWS, ids=[row.item for row in ROWS])
def test_every_check_tests_its_row(row, collected):
    """Each cited test is collected, marked as checking this row's item, not skipped, and
    asserts; each cited notebook cell asserts and names the item: a check about another thing
    does not count."""
    assert _row_problems(row, collected) == []


def test_the_check_rejects_each_kind_of_mis_cited_row(tmp_path):
    """The check above can fail: a row citing a test of another item, a test that is not
    collected, a skipped one, one that asserts nothing, and a cell whose assert is a comment."""
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_x.py").write_text(
        "import pytest\n\n"
        "@pytest.mark.checks('Fig. 3')\ndef test_other():\n    assert True\n\n"
        "@pytest.mark.checks('Fig. 1')\n@pytest.mark.skip\ndef test_skipped():\n    assert True\n\n"
        "@pytest.mark.checks('Fig. 1')\ndef test_silent():\n    print(1)\n\n"
        "@pytest.mark.checks('Fig. 1')\ndef test_good():\n    assert 1 == 1\n"
    )
    cell = {
        "cell_type": "code",
        "metadata": {"tags": ["checks: Fig. 1"]},
        "source": ["x = 1  # assert x\n"],
    }
    (tmp_path / "book.ipynb").write_text(json.dumps({"cells": [cell]}))
    collected = {
        f"tests/test_x.py::{name}"
        for name in ("test_other", "test_skipped", "test_silent", "test_good")
    }

    def problems(check: str) -> list[str]:
        return _row_problems(Row("Fig. 1 (x)", "x", (check,), "confirmed", ""), collected, tmp_path)

    assert problems("tests/test_x.py::test_good") == []
    assert "not marked" in problems("tests/test_x.py::test_other")[0]
    assert "not a collected test" in problems("tests/test_x.py::test_missing")[0]
    assert "skipped" in problems("tests/test_x.py::test_skipped")[0]
    assert "asserts nothing" in problems("tests/test_x.py::test_silent")[0]
    assert "no cell" in problems("book.ipynb::x = 1")[0]
    tagged = {"metadata": {"tags": ["remove-input", "checks: Fig. 5", "checks: Prop. V.1"]}}
    assert _cell_items(tagged) == {"Fig. 5", "Prop. V.1"}


@pytest.mark.parametrize("row", ROWS, ids=[row.item for row in ROWS])
def test_every_reference_has_a_target(row):
    linked = re.findall(r"\{ref\}`(?:[^`<]*<)?([^`<>]+)>?`", row.note)
    for label in [row.label, *linked]:
        assert label in LABELS, label


def test_every_result_of_the_paper_has_a_row():
    items = " ".join(row.item for row in ROWS)
    expected = [f"Prop. III.{i}" for i in range(1, 5)] + [f"Prop. IV.{i}" for i in range(1, 5)]
    expected += ["Prop. V.1", "Lemma B.1", "Lemma C.1", "Example"]
    expected += [f"Lemma A.{i}" for i in range(1, 5)] + [f"Fig. {i}" for i in range(1, 7)]
    missing = [name for name in expected if name not in items]
    assert not missing


def test_markdown_has_one_line_per_row():
    assert status_markdown().count("\n") == len(ROWS) + 1


def test_the_verdict_comes_second():
    """Readers see the verdict without scrolling: it is the table's second column."""
    header, _, first = status_markdown().splitlines()[:3]
    assert header.split("|")[2].strip() == "verdict"
    assert first.split("|")[2].strip() == f"**{ROWS[0].verdict}**"
