"""``import msbook as ms``: the reader's names and every layer's modules as attributes."""

import importlib
import pkgutil
import subprocess
import sys

import pytest

import msbook as ms

LAYERS = ("models", "fit", "theory", "experiments", "run", "book")


def test_every_top_level_name_resolves():
    for name in ms.__all__:
        assert getattr(ms, name) is not None, name


@pytest.mark.parametrize("layer", LAYERS)
def test_each_layer_lists_and_reaches_every_module_on_disk(layer):
    package = importlib.import_module(f"msbook.{layer}")
    on_disk = {info.name for info in pkgutil.iter_modules(package.__path__)}
    assert set(package.__all__) == on_disk
    for name in on_disk:
        assert getattr(package, name) is importlib.import_module(f"msbook.{layer}.{name}")
    with pytest.raises(AttributeError):
        package.no_such_module  # noqa: B018


def test_a_module_loads_on_first_use_not_at_import():
    """``import msbook`` leaves a module that the rest does not import (the plots) unloaded
    until ``ms.experiments.plotting`` is read."""
    probe = (
        "import sys, msbook as ms\n"
        "before = 'msbook.experiments.plotting' in sys.modules\n"
        "ms.experiments.plotting.plot_fig1\n"
        "print(before, 'msbook.experiments.plotting' in sys.modules)\n"
    )
    completed = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120
    )
    assert completed.stdout.split() == ["False", "True"]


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
