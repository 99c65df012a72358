"""Every top-level name of ``import msbook as ms`` that is a function or a class has an
``Examples`` section in its docstring, and the examples run as doctests.

An example runs with ``ms`` (msbook) and ``np`` (NumPy) already imported, as a reader's session
would have them; it prints only digits that are stable to rounding (round, or compare with a
tolerance). A doctest's output is compared with ``ELLIPSIS`` and ``NORMALIZE_WHITESPACE``.
"""

import doctest
import inspect

import numpy as np
import pytest

import msbook as ms


def _documented(obj: object) -> bool:
    """Whether ``obj`` is a function or a class defined in msbook (what carries Examples)."""
    function = callable(obj) and inspect.isfunction(inspect.unwrap(obj))
    module = getattr(obj, "__module__", "") or ""
    return (function or inspect.isclass(obj)) and module.startswith("msbook")


TOP_LEVEL = sorted(name for name in ms.__all__ if name != "plot" and _documented(getattr(ms, name)))
PLOTS = sorted(name for name in ms.plot.__all__ if _documented(getattr(ms.plot, name)))
OPTIONS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _run_examples(qualified: str, obj: object) -> tuple[int, list[str]]:
    """(the number of examples, the failures' reports) of the docstring of ``obj``."""
    finder = doctest.DocTestFinder(recurse=False)
    tests = finder.find(obj, qualified, globs={"ms": ms, "np": np})
    examples = sum(len(test.examples) for test in tests)
    failures: list[str] = []
    runner = doctest.DocTestRunner(optionflags=OPTIONS)
    for test in tests:
        result = runner.run(test, out=failures.append)
        assert result.attempted == len(test.examples)
    return examples, failures


def test_the_top_level_has_names_to_document():
    """The collection finds the reader's names (a guard against finding none)."""
    assert {"simulate", "advise", "finite_sample_constants", "LinearSystem"} <= set(TOP_LEVEL)


@pytest.mark.parametrize("name", TOP_LEVEL)
def test_each_top_level_name_has_examples_that_run(name):
    """``ms.NAME``'s docstring has an Examples section whose examples pass."""
    obj = getattr(ms, name)
    assert "Examples\n" in (inspect.getdoc(obj) or ""), f"ms.{name} has no Examples section"
    examples, failures = _run_examples(f"ms.{name}", obj)
    assert examples > 0, f"ms.{name}'s Examples section has no example"
    assert not failures, "".join(failures)


@pytest.mark.parametrize("name", PLOTS)
def test_each_plot_has_examples_that_run(name):
    """``ms.plot.NAME``'s docstring has an Examples section whose examples pass."""
    obj = getattr(ms.plot, name)
    assert "Examples\n" in (inspect.getdoc(obj) or ""), f"ms.plot.{name} has no Examples section"
    examples, failures = _run_examples(f"ms.plot.{name}", obj)
    assert examples > 0
    assert not failures, "".join(failures)
