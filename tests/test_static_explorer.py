"""The static-page sliders: panels precomputed per grid point, redrawn by the page's script."""

import json
import re

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from msbook.book.explorer_figures import draw_panels  # noqa: E402
from msbook.book.static_explorer import (  # noqa: E402
    panel,
    precompute_explorer,
    precompute_grid,
    series,
)


def _panels(value: float, horizon: int) -> list[dict]:
    line = series([0, horizon], [0, value], "tab:blue", "line", marker=True)
    bars = series([1], [value], "tab:red", "bar", line=False, marker=True, yerr=[0.1])
    return [panel(f"H = {horizon}", "x", "y", [line, bars], vlines=[value], hlines=[0.0])]


def _payload(page: str) -> dict:
    return json.loads(re.search(r'class="msbook-explorer-data">(.*?)</script>', page).group(1))


def test_one_distinct_set_of_panels_per_grid_point():
    explorer = precompute_explorer(_panels, [0.1, 0.2, 0.3], [1, 2], initial=(0.2, 2))
    page = explorer._repr_html_()
    data = _payload(page)
    grid = [json.dumps(cell) for row in data["panels"] for cell in row]
    assert len(grid) == 6 and len(set(grid)) == 6
    assert data["panels"][2][1][0]["series"][0]["y"] == [0.0, 0.3]
    assert data["panels"][0][0][0]["series"][0]["color"] == "#1f77b4"  # SVG needs hex colours
    assert data["labels"] == [["0.1", "0.2", "0.3"], ["1", "2"]]
    assert page.count('type="range"') == 2 and 'value="1"' in page
    assert "http" not in page.replace(json.dumps(data), "").replace("http://www.w3.org", "")
    assert explorer._repr_html_() == page  # deterministic (stable element id)


def test_values_are_rounded_and_non_finite_values_become_null():
    entry = series([1.0, 2.0], [1 / 3, np.inf], "k")
    assert entry["y"] == [0.333333, None]
    with pytest.raises(ValueError, match="differ in length"):
        series([1.0], [1.0, 2.0], "k")
    with pytest.raises(ValueError, match="legend"):
        panel("t", "x", "y", [], legend="centre")


def test_the_same_panels_draw_in_matplotlib():
    figure = draw_panels(_panels(0.2, 2))
    ax = figure.axes[0]
    assert ax.get_title() == "H = 2" and len(ax.get_lines()) >= 4  # line, marker, h/v lines
    assert np.allclose(ax.get_lines()[0].get_ydata(), [0, 0.2])


def test_initial_must_be_on_the_grid():
    with pytest.raises(ValueError, match="not on the grid"):
        precompute_explorer(_panels, [0.1], [1], initial=(0.5, 1))


def test_a_grid_of_three_parameters_has_three_sliders():
    def three(value, horizon, length):
        return _panels(value * length, horizon)

    explorer = precompute_grid(
        three, [[0.1, 0.2], [1, 2, 3], [10, 20]], ("a", "H", "N"), initial=(0.2, 3, 10)
    )
    page = explorer._repr_html_()
    data = _payload(page)
    assert page.count('type="range"') == 3 and explorer.initial == (1, 2, 0)
    assert data["labels"] == [["0.1", "0.2"], ["1", "2", "3"], ["10", "20"]]
    assert data["panels"][1][2][1][0]["series"][0]["y"] == [0.0, 4.0]  # 0.2 * 20 at H = 3
    assert "picked.join" in page  # the script indexes one level per slider
    with pytest.raises(ValueError, match="names"):
        precompute_grid(three, [[0.1], [1]], ("a",))
    with pytest.raises(ValueError, match="not on the grid"):
        precompute_grid(three, [[0.1], [1], [10]], ("a", "H", "N"), initial=(0.1, 1, 30))
