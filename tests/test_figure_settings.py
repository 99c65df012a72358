"""msbook.experiments.figure_settings: each figure's a, H, N grid and dataset counts, once."""

import numpy as np
import pytest

from msbook.experiments.figure_settings import FIGURE_SETTINGS, paper_lengths
from msbook.experiments.montecarlo import length_grid
from msbook.run.reproduce import FIGURES


def test_every_figure_has_a_setting_and_every_scale_its_datasets():
    assert set(FIGURE_SETTINGS) == set(FIGURES)
    for name, setting in FIGURE_SETTINGS.items():
        assert setting.figure == name
        if name != "fig3":  # closed form, no datasets
            assert set(setting.datasets) == {"chapter", "reduced", "paper"}


def test_the_chapters_grids_are_the_ones_they_always_used():
    """The chapters read these settings: their printed numbers depend on exactly these grids."""
    expected = {
        "fig1": (400, length_grid(20, 3000, 25), 2026),
        "fig2": (750, length_grid(20, 3000, 20), 2027),
        "fig4": (100, length_grid(60, 3000, 9), 2028),
        "fig5": (100, length_grid(60, 3000, 9), 2029),
    }
    for name, (datasets, lengths, seed) in expected.items():
        setting = FIGURE_SETTINGS[name]
        assert setting.datasets["chapter"] == datasets and setting.chapter_seed == seed
        np.testing.assert_array_equal(setting.lengths("chapter"), lengths)
    fig6 = FIGURE_SETTINGS["fig6"]
    np.testing.assert_array_equal(fig6.horizons("chapter"), [5, 10, 15, 20, 25])
    np.testing.assert_array_equal(fig6.horizons("paper"), np.arange(5, 26))
    assert fig6.min_length == 300 and fig6.parameters == (0.9,)


def test_paper_scale_has_at_least_200_values_of_n():
    grid = paper_lengths(20, every_integer=False)
    assert grid.size >= 200 and grid.min() == 20 and grid.max() == 3000
    assert np.all(np.diff(grid) > 0)
    assert paper_lengths(60, every_integer=True).size == 3000 - 60 + 1


def test_an_unknown_scale_is_refused():
    with pytest.raises(ValueError, match="scale"):
        FIGURE_SETTINGS["fig1"].lengths("huge")
