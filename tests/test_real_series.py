"""The real-series run: its committed summary is this code's, and the advice it records."""

import json
from pathlib import Path

import numpy as np
import pytest

from msbook.experiments.rolling_origin import rolling_origin
from msbook.run import real_series
from msbook.run.chunk_store import config_hash

SUMMARY = Path(__file__).parents[1] / "book" / "paper_scale" / "paper" / "real-series.json"


@pytest.fixture(scope="module")
def summary():
    return json.loads(SUMMARY.read_text())


def test_the_series_are_read_from_the_installed_package():
    shapes = {name: real_series.load_series(name).outputs.shape for name in real_series.SETTINGS}
    assert shapes == {"sunspots": (3177, 1), "stocks": (1859, 4), "treering": (7980, 1)}
    with pytest.raises(ValueError, match="unknown series"):
        real_series.load_series("lynx")


def test_the_committed_summary_is_of_this_configuration(summary):
    assert summary["config_hash"] == config_hash(real_series.config(summary["config"]["seed"]))
    assert set(summary["series"]) == set(real_series.SETTINGS)


@pytest.mark.checks("Real series")
def test_advise_data_names_every_clear_out_of_sample_winner(summary):
    clear = 0
    for result in summary["series"].values():
        for row, advised in zip(
            result["rolling_origin"]["by_N"], result["advise_data"], strict=True
        ):
            assert row["advise_data"] == advised["best"]
            if row["best_is_clear"]:
                clear += 1
                assert row["agree"] and advised["best"] == row["best"], row["N"]
    assert clear >= 10


@pytest.mark.checks("Real series")
def test_a_recomputed_cell_is_the_stored_one(summary):
    """One (series, N) cell recomputed from the installed data: the same mean losses."""
    setting = real_series.SETTINGS["treering"]
    series = real_series.load_series("treering")
    live = rolling_origin(
        series.outputs,
        None,
        setting.horizon,
        [setting.lengths[1]],
        setting.evaluation_length,
        setting.stride,
        largest_length=max(setting.lengths),
    )
    stored = summary["series"]["treering"]["rolling_origin"]["by_N"][1]
    assert stored["N"] == setting.lengths[1]
    for name in ("SS", "I", "MS"):
        assert np.mean(live.losses[name]) == pytest.approx(stored["loss"][name]["mean"], 1e-9)


def test_half_variance_ratio_is_the_late_over_the_early_variance():
    from msbook.experiments.data_advice import Series

    outputs = np.r_[np.tile([-1.0, 1.0], 50), np.tile([-2.0, 2.0], 50)][:, None]
    series = Series(outputs, np.zeros((200, 0)), ("y",), ())
    assert real_series.half_variance_ratio(series) == pytest.approx(4.0)
