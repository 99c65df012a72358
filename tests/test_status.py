"""The status page cannot claim a check that does not exist or link to a missing section."""

import ast
import json
import re
from pathlib import Path

import pytest

from msbook.book.status import ROWS, VERDICTS, status_markdown

ROOT = Path(__file__).resolve().parents[1]
BOOK = ROOT / "book"


def _book_text() -> str:
    parts = [path.read_text() for path in BOOK.glob("*.md")]
    for notebook in BOOK.glob("*.ipynb"):
        cells = json.loads(notebook.read_text())["cells"]
        parts += ["".join(cell["source"]) for cell in cells if cell["cell_type"] == "markdown"]
    return "\n".join(parts)


LABELS = set(re.findall(r"^\((\S+)\)=\s*$", _book_text(), flags=re.MULTILINE))


def _checked_items(path: Path) -> dict[str, set[str]]:
    """Test function name -> the items its ``@pytest.mark.checks(...)`` decorator names."""
    tree = ast.parse(path.read_text())
    items = {}
    for node in ast.walk(tree):
        if not isinstance(node, ast.FunctionDef):
            continue
        named = set()
        for decorator in node.decorator_list:
            if (
                isinstance(decorator, ast.Call)
                and isinstance(decorator.func, ast.Attribute)
                and decorator.func.attr == "checks"
            ):
                named |= {arg.value for arg in decorator.args if isinstance(arg, ast.Constant)}
        items[node.name] = named
    return items


def _cell_items(source: str) -> set[str]:
    """The items a notebook cell's ``# checks: A, B`` line names."""
    match = re.search(r"^# checks: (.+)$", source, flags=re.MULTILINE)
    return {item.strip() for item in match.group(1).split(",")} if match else set()


@pytest.mark.parametrize("row", ROWS, ids=[row.item for row in ROWS])
def test_every_check_tests_its_row(row):
    """Each cited test is marked as checking this row's item, each cited notebook cell asserts
    and names the item: a check about another thing does not count."""
    assert row.verdict in VERDICTS
    for check in row.checks:
        file, _, name = check.partition("::")
        path = ROOT / file
        assert path.exists(), check
        if file.endswith(".py"):
            items = _checked_items(path)
            assert name in items, check
            assert row.key in items[name], f"{check} is not marked as checking {row.key}"
        else:
            cells = json.loads(path.read_text())["cells"]
            sources = ["".join(c["source"]) for c in cells if c["cell_type"] == "code"]
            matching = [source for source in sources if name in source and "assert" in source]
            assert matching, check
            assert any(row.key in _cell_items(source) for source in matching), (
                f"{check}: no cell with an assert names {row.key} in a '# checks:' line"
            )


def test_the_comparison_rejects_a_check_of_another_item():
    """The check above can fail: a row citing a test marked for another item."""
    items = _checked_items(ROOT / "tests" / "test_bias.py")
    assert "Fig. 3" not in items["test_example_spectral_radius"]
    assert _cell_items("x = 1\n# checks: Fig. 5, Prop. V.1\nassert x") == {"Fig. 5", "Prop. V.1"}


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
