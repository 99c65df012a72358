"""msbook.figures: each figure's configuration, chunk arrays and summary as plain functions."""

import numpy as np

from msbook.control import ClosedLoop
from msbook.figures import figure_config, flatten, unflatten
from msbook.montecarlo import length_grid


def test_flatten_names_every_leaf_by_its_path_and_unflatten_inverts_a_level():
    loop = ClosedLoop(np.ones(2), np.zeros(2), np.full(2, 3.0))
    flat = flatten("a=0.5", {"SS": loop, "converged": np.array([True, False])})
    assert set(flat) == {
        "a=0.5/SS/spectral_radius",
        "a=0.5/SS/cost",
        "a=0.5/SS/clipped_cost",
        "a=0.5/converged",
    }
    values = flatten("well-specified", {"SS": np.arange(3.0), "I": np.ones(3), "MS": np.zeros(3)})
    back = unflatten(values, "well-specified")
    np.testing.assert_array_equal(back["SS"], np.arange(3.0))


def test_configurations_are_the_ones_the_chunk_store_hashed_before():
    """A changed configuration would orphan every stored chunk of a resumable run."""
    assert figure_config("fig1", "reduced", 0) == {
        "figure": "fig1",
        "scale": "reduced",
        "seed": 0,
        "a": (0.5, 0.75, 0.9),
        "H": 5,
        "lengths": length_grid(20, 3000, 20).tolist(),
        "n_datasets": 100,
    }
    fig4 = figure_config("fig4", "reduced", 3)
    assert fig4["lengths"] == length_grid(63, 3000, 9).tolist()  # minimum_length + 20 = 63
    assert figure_config("fig3", "paper", 1) == {
        "figure": "fig3",
        "scale": "paper",
        "seed": 1,
        "max_H": 30,
    }
    fig6 = figure_config("fig6", "paper", 0, datasets=50)
    assert fig6["H"] == list(range(5, 26)) and fig6["N"] == 300 and fig6["n_datasets"] == 50
