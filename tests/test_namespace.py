"""``import msbook as ms``: the reader's names and every layer's modules as attributes."""

import importlib
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import msbook as ms

LAYERS = ("models", "fit", "theory", "experiments", "run", "book")
BOOK = Path(__file__).resolve().parents[1] / "book"


def test_every_top_level_name_resolves():
    for name in ms.__all__:
        assert getattr(ms, name) is not None, name


@pytest.mark.parametrize("layer", LAYERS)
def test_each_layer_lists_and_reaches_every_module_on_disk(layer):
    """Every module of a layer is an attribute; the other names a layer lists (the book's
    furniture, ``from msbook.book import live_explorer``) are its modules' objects."""
    package = importlib.import_module(f"msbook.{layer}")
    on_disk = {info.name for info in pkgutil.iter_modules(package.__path__)}
    assert on_disk <= set(package.__all__)
    for name in on_disk:
        assert getattr(package, name) is importlib.import_module(f"msbook.{layer}.{name}")
    for name in set(package.__all__) - on_disk:
        assert getattr(package, name).__module__.startswith(f"msbook.{layer}."), name
    with pytest.raises(AttributeError):
        package.no_such_module  # noqa: B018


def test_a_module_loads_on_first_use_not_at_import():
    """``import msbook`` leaves the plots (and matplotlib) unloaded until ``ms.plot`` is read."""
    probe = (
        "import sys, msbook as ms\n"
        "before = [m in sys.modules for m in ('msbook.experiments.plotting', 'matplotlib')]\n"
        "ms.plot.reducible_error_convergence\n"
        "print(*before, 'msbook.experiments.plotting' in sys.modules)\n"
    )
    completed = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120
    )
    assert completed.stdout.split() == ["False", "False", "True"]


def test_every_top_level_name_is_its_modules_object():
    """``ms.NAME`` is the object of the module that ``submod_attrs`` maps it to."""
    for name in set(ms.__all__) - set(LAYERS) - {"plot", *ms.ALIASES}:
        obj = getattr(ms, name)
        if callable(obj) and hasattr(obj, "__module__"):
            module = importlib.import_module(obj.__module__)
            assert getattr(module, name) is obj, name


def test_the_plots_are_the_plotting_functions_named_by_what_they_draw():
    """``ms.plot.NAME`` is ``msbook.experiments.plotting.NAME``; no name is a figure number."""
    from msbook.experiments import plotting

    assert ms.plot.__all__ and all(
        getattr(ms.plot, name) is getattr(plotting, name) for name in ms.plot.__all__
    )
    assert not [name for name in ms.plot.__all__ if "fig" in name or name.startswith("plot_")]
    assert set(ms.plot.__all__) <= set(plotting.__all__)


def test_the_api_page_lists_every_top_level_and_plot_name():
    """book/api.md names every ``ms.NAME`` and ``ms.plot.NAME`` (the page a reader reads)."""
    page = (Path(__file__).resolve().parents[1] / "book" / "api.md").read_text(encoding="utf-8")
    listed = set(re.findall(r"`ms\.([A-Za-z_]+) <", page))
    plots = set(re.findall(r"`ms\.plot\.([A-Za-z_]+) <", page))
    assert set(ms.__all__) - set(LAYERS) - {"plot"} == listed
    assert set(ms.plot.__all__) == plots


def test_the_chapters_reach_at_most_a_few_names_three_levels_down():
    """The chapters call ``ms.NAME`` and ``ms.plot.NAME``: a path ``ms.layer.module.name`` is
    left only for a name that is not yet a reader's, and an import names a layer at most."""
    text = "".join(path.read_text(encoding="utf-8") for path in sorted(BOOK.glob("*.py")))
    deep = set(re.findall(r"\bms\.[a-z_]+\.[a-z_]+\.[A-Za-z_]+", text))
    assert len(deep) <= 3, sorted(deep)
    assert not re.findall(r"^from msbook\.[a-z_]+\.[a-z_]+ import", text, flags=re.MULTILINE)


def test_the_series_names_are_at_the_top_level():
    """``ms.read_series`` and ``ms.advise_series`` (the series' advise) are the data path's
    functions, and ``ms.example_csv()`` is the shipped example, a CSV file that they read."""
    from msbook.experiments import data_advice

    assert ms.read_series is data_advice.read_series
    assert ms.advise_series is data_advice.advise_from_series
    assert {"read_series", "advise_series", "example_csv"} <= set(dir(ms)) & set(ms.__all__)
    series = ms.read_series(ms.example_csv())
    assert series.output_names == ("width",) and series.inputs.shape == (7980, 0)
    with pytest.raises(AttributeError):
        ms.no_such_name  # noqa: B018
