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
