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


def _result(losses, simulated, reliable_from=100):
    """A one-series result with the fields level_gaps reads: {N: (mean, SE)} per predictor."""
    rows, advised = [], []
    for length in losses:
        rows.append(
            {
                "N": length,
                "loss": {
                    x: {"mean": m, "standard_error": s} for x, (m, s) in losses[length].items()
                },
            }
        )
        advised.append(
            {
                "N": length,
                "reliable_from_N": reliable_from,
                "monte_carlo": {
                    x: {"mean": m, "standard_error": s} for x, (m, s) in simulated[length].items()
                },
            }
        )
    return {"rolling_origin": {"by_N": rows}, "advise_data": advised}


def test_level_gaps_are_z_scores_of_the_loss_against_the_model():
    model = {n: dict.fromkeys(("SS", "I", "MS"), (10.0, 0.3)) for n in (50, 200)}
    losses = {
        50: dict.fromkeys(("SS", "I", "MS"), (12.0, 0.4)),  # z = 2 / 0.5 = 4 for each
        200: {"SS": (11.0, 0.4), "I": (12.0, 0.4), "MS": (10.5, 0.4)},  # z = 2, 4, 1
    }
    gaps = real_series.level_gaps(_result(losses, model))
    assert [g["N"] for g in gaps] == [50, 200]
    assert gaps[0]["z"] == pytest.approx(dict.fromkeys(("SS", "I", "MS"), 4.0))
    assert gaps[0]["ratio"]["SS"] == pytest.approx(1.2)
    assert gaps[0]["gap"]["I"] == pytest.approx(2.0)
    assert gaps[0]["standard_error"]["I"] == pytest.approx(0.5)
    assert [g["level"] for g in gaps] == ["off", "mixed"]
    assert [g["reliable"] for g in gaps] == [False, True]
    assert real_series.level_gaps(_result(losses, model), margin=5)[0]["level"] == "within"


@pytest.mark.checks("Real series")
def test_the_levels_are_off_on_both_sides_of_the_reliable_length(summary):
    """Where the out-of-sample levels differ from the identified model's by > 3 SE."""
    gaps = {name: real_series.level_gaps(result) for name, result in summary["series"].items()}
    off = {name: [g["N"] for g in entries if g["level"] == "off"] for name, entries in gaps.items()}
    assert off == {"sunspots": [30, 52], "stocks": [313], "treering": [30, 4000]}
    for name, entries in gaps.items():
        # higher than the model's below the reliable length, lower beyond it
        assert len(real_series.assert_level_sides(name, entries)) == 3 * len(off[name])
    beyond = [(name, g["N"]) for name, e in gaps.items() for g in e if g["reliable"]]
    assert ("stocks", 313) in beyond and ("treering", 4000) in beyond
    # and below the reliable length the levels are within 3 SE at most N
    below = [g["level"] for entries in gaps.values() for g in entries if not g["reliable"]]
    assert below.count("within") > len(below) / 2
