"""msbook.book.explorer_figures: the explorers' panels, built from explorer data."""

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import to_hex  # noqa: E402

from msbook.book.explorer_figures import (  # noqa: E402
    control_panels,
    draw_panels,
    misspecified_panels,
    nonlinear_panels,
    well_specified_panels,
    which_predictor_panels,
)
from msbook.book.explorers import (  # noqa: E402
    ControlExplorer,
    MisspecifiedExplorer,
    NonlinearExplorer,
    WellSpecifiedExplorer,
    WhichPredictorExplorer,
)
from msbook.experiments.plotting import COLORS  # noqa: E402

NAMES = ("SS", "I", "MS")


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def test_explorer_panels_have_the_expected_series_and_draw():
    horizon = 4
    well = WellSpecifiedExplorer(
        a=0.5,
        horizon=horizon,
        by_horizon={name: np.arange(1.0, horizon + 1) * (k + 1) for k, name in enumerate(NAMES)},
        a_values=np.linspace(0, 0.9, 5),
        ratios={"scalar": np.linspace(1, 0.5, 5), "2-D": np.linspace(1, 0.3, 5)},
    )
    miss = MisspecifiedExplorer(
        a=0.5,
        horizon=horizon,
        gaps={"SS": np.linspace(0, 1, horizon), "I": np.linspace(0, 0.5, horizon)},
        a_values=np.linspace(0, 0.9, 5),
        single_step_radius=np.linspace(0.7, 0.95, 5),
        state_radius=np.linspace(0.75, 0.9, 5),
    )
    control = ControlExplorer(
        a=0.5,
        horizon=horizon,
        horizons=np.array([1, 2, 4]),
        by_horizon={name: np.array([0.5, 0.6, 0.7]) for name in NAMES},
        a_values=np.linspace(0, 0.9, 5),
        by_a={name: np.linspace(0.5, 1.2, 5) for name in NAMES},
    )
    nonlinear = NonlinearExplorer(
        mu=0.9,
        horizon=horizon,
        length=300,
        n_datasets=40,
        settings={
            "well-specified": {"I": (0.1, 0.02, 0.0), "MS": (0.2, 0.03, 0.0)},
            "misspecified": {"I": (-0.1, 0.02, -0.12), "MS": (-0.2, 0.03, -0.25)},
        },
    )
    cases = [
        (well_specified_panels(well), [3, 2]),
        (misspecified_panels(miss), [2, 2]),
        (control_panels(control), [3, 3]),
        (nonlinear_panels(nonlinear), [4, 4]),
    ]
    for panels, sizes in cases:
        assert [len(spec["series"]) for spec in panels] == sizes
        figure = draw_panels(panels)
        assert len(figure.axes) == len(panels)
        for ax, spec in zip(figure.axes, panels, strict=True):
            assert ax.get_title() == spec["title"]
        plt.close(figure)
    left = well_specified_panels(well)[0]
    assert left["series"][2]["y"] == pytest.approx(list(3 * np.arange(1.0, horizon + 1)))
    assert left["series"][0]["color"] == to_hex(COLORS["SS"])
    bars = nonlinear_panels(nonlinear)[1]["series"][0]
    assert bars["yerr"] == pytest.approx([1.96 * 0.02]) and bars["y"] == [-0.1]


def test_live_explorer_redraws_the_panels_for_each_slider_value(monkeypatch):
    """The ipywidgets explorer calls ``panels(value, H)`` with the sliders' values."""
    from msbook.book.explorer_figures import live_explorer
    from msbook.book.static_explorer import panel, series

    calls = []

    def panels(value, horizon):
        calls.append((value, horizon))
        line = series([1, 2], [value, horizon], "#1f77b4", "line")
        return [panel("t", "x", "y", [line])]

    monkeypatch.setattr(plt, "show", lambda: None)
    interactive = live_explorer(panels, first=("a", 0.5, 0.0, 0.9, 0.1), horizon=(3, 1, 8))
    assert calls == [(0.5, 3)]  # drawn once at the initial values
    sliders = {child.description: child for child in interactive.widget.children[:2]}
    assert set(sliders) == {"a", "H"} and sliders["H"].max == 8
    sliders["H"].value = 6
    sliders["a"].value = 0.7
    assert calls[-1] == (pytest.approx(0.7), 6)


def test_which_predictor_panels_mark_n_and_h():
    lengths = np.array([10.0, 100.0, 1000.0, 10000.0])
    horizons = np.arange(1, 5)
    data = WhichPredictorExplorer(
        a=0.75,
        horizon=2,
        lengths=lengths,
        excess={name: (k + 1) * 10 / lengths for k, name in enumerate(NAMES)},
        horizons=horizons,
        bias={name: 10.0 - k + 0 * horizons for k, name in enumerate(NAMES)},
        reducible_error={name: 100.0 * (k + 1) + 0 * horizons for k, name in enumerate(NAMES)},
        reliable=300,
        crossovers={},
    )
    left, right = which_predictor_panels(data, 500)
    assert left["vlines"] == [pytest.approx(np.log10(500))] and right["vlines"] == [2]
    assert [t for _, t in left["xticks"]] == ["10", "100", "1,000", "10,000"]
    regret = data.relative_regret(500)
    assert right["series"][0]["y"] == pytest.approx(list(regret["SS"]), rel=1e-5)
    assert min(min(s["y"]) for s in right["series"]) == 0  # the best predictor's regret
    assert len(draw_panels([left, right]).axes) == 2


def test_live_explorer_with_a_third_slider(monkeypatch):
    from msbook.book.explorer_figures import live_explorer
    from msbook.book.static_explorer import panel, series

    calls = []

    def panels(value, horizon, length):
        calls.append((value, horizon, length))
        return [panel("t", "x", "y", [series([1, 2], [value, length], "#1f77b4", "line")])]

    monkeypatch.setattr(plt, "show", lambda: None)
    interactive = live_explorer(
        panels, first=("a", 0.5, 0.0, 0.9, 0.1), horizon=(3, 1, 8), third=("N", 200, [100, 200])
    )
    assert calls == [(0.5, 3, 200)]
    sliders = {child.description: child for child in interactive.widget.children[:3]}
    sliders["N"].value = 100
    assert calls[-1] == (0.5, 3, 100)
