"""The real-series run: no look-ahead, the policy, the levels, and the committed summary."""

import json
from pathlib import Path

import numpy as np
import pytest

from msbook.experiments import data_advice, recorded_series
from msbook.experiments.data_advice import Series
from msbook.fit.identification import identify
from msbook.models.seeds import random_key
from msbook.models.simulation import simulate
from msbook.models.systems import misspecified_system
from msbook.run import real_series
from msbook.run.chunk_store import config_hash
from msbook.theory import advice

SUMMARY = Path(__file__).parents[1] / "book" / "paper_scale" / "paper" / "real-series.json"
TOY = recorded_series.SeriesSetting("toy", "simulated", "as given", 3, (30, 60), 10)
ROWS = 700


@pytest.fixture(scope="module")
def summary():
    return json.loads(SUMMARY.read_text())


def simulated_answer(system, horizon, lengths, datasets, seed):
    """A stand-in for the simulation (its own tests are in test_data_advice): MS, not clear."""
    return {int(n): {"best": "MS", "best_is_clear": False} for n in lengths}


def no_levels(series, setting, runs, seed):
    """A stand-in for the whole-series simulations of the levels."""
    return {}


@pytest.fixture(scope="module")
def toy():
    """A short simulated series, its rolling runs and its summary (simulations stood in for)."""
    data = simulate(misspecified_system(0.9), random_key(11), 1, ROWS, True)
    series = Series(np.asarray(data.outputs[0]), np.zeros((ROWS, 0)), ("y",), ())
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(real_series, "simulation_by_length", simulated_answer)
        patch.setattr(real_series, "levels", no_levels)
        result = real_series.compute_series(series, TOY, seed=3, epochs=2)
    return series, real_series.scores_by_length(series, TOY), result


def test_the_series_are_read_from_the_installed_package():
    shapes = {
        name: recorded_series.load_series(name).outputs.shape for name in recorded_series.SETTINGS
    }
    assert shapes == {"sunspots": (3177, 1), "stocks": (1859, 4), "treering": (7980, 1)}
    with pytest.raises(ValueError, match="unknown series"):
        recorded_series.load_series("lynx")


@pytest.mark.parametrize("name", real_series.MOVED)
def test_the_loaders_and_settings_still_resolve_from_the_run_with_a_warning(name):
    with pytest.warns(DeprecationWarning, match=f"msbook.experiments.recorded_series.{name}"):
        assert getattr(real_series, name) is getattr(recorded_series, name)
    with pytest.raises(AttributeError):
        real_series.no_such_name  # noqa: B018


def test_the_committed_summary_is_of_this_configuration(summary):
    assert summary["config_hash"] == config_hash(real_series.config(summary["config"]["seed"]))
    assert set(summary["series"]) == set(recorded_series.SETTINGS)


def test_every_length_has_its_forecast_times_on_one_lattice(toy):
    """From N on, every stride rows, to the last whose block fits: the last is kept."""
    _, runs, _ = toy
    for length, run in runs.items():
        assert run.origins[0] == length and np.all(np.diff(run.origins) == TOY.stride)
        assert run.origins[-1] + TOY.evaluation_length <= ROWS
        assert run.origins[-1] + TOY.stride + TOY.evaluation_length > ROWS
    shared = np.intersect1d(runs[30].origins, runs[60].origins)
    assert np.array_equal(shared, runs[60].origins)


@pytest.mark.checks("Real series")
def test_the_advice_at_a_decision_time_sees_only_the_rows_before_it(toy):
    """Rows from the decision time on changed beyond recognition: the same advice."""
    series, runs, result = toy
    first = result["advice"][0]
    time = first["decision_time"]
    assert time == real_series.decision_times(ROWS, TOY.stride, 2)[0] == 350
    future = series.outputs.copy()
    future[time:] = 50 * future[time:][::-1] + 7
    changed = Series(future, series.inputs, series.output_names, ())
    # the rolling runs see the changed rows; only forecast times whose block ends by then count
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(real_series, "simulation_by_length", simulated_answer)
        again = real_series.advice_at(
            changed, TOY, real_series.scores_by_length(changed, TOY), time, seed=3
        )
    assert again == first


def test_the_first_decision_is_the_rule_of_advise_data_on_the_first_half(toy):
    """The theory at stationarity with the estimated mean, the backtest of advise --data."""
    series, _, result = toy
    first = result["advice"][0]
    time = first["decision_time"]
    past = series.outputs[:time]
    system = identify(past).model.to_system()
    for length in TOY.lengths[:1]:  # one N: each refits its backtest
        decision = first["by_N"][str(length)]
        theory = advice.advise(system, TOY.horizon, length, True, mean="estimated").to_json()
        assert decision["theory_expected_loss"] == pytest.approx(theory["expected_loss"], 1e-9)
        scores = data_advice.backtest(past, None, TOY.horizon, length, TOY.stride)
        below = length < theory["reliable_length"]
        simulated = simulated_answer(system, TOY.horizon, [length], 0, 3)[length] if below else None
        expected = data_advice.decide(theory, simulated, scores)
        assert {k: decision[k] for k in expected} == expected


def test_the_policy_follows_the_latest_decision(toy):
    """Each forecast time takes the advice of the last decision time at or before it."""
    _, runs, result = toy
    times = [entry["decision_time"] for entry in result["advice"]]
    for length in TOY.lengths:
        run = runs[length]
        keep = run.origins >= times[0]
        epoch = np.searchsorted(times, run.origins[keep], side="right") - 1
        chosen = [result["advice"][e]["by_N"][str(length)]["best"] for e in epoch]
        policy = np.mean(
            [run.losses[x][i, 0] for x, i in zip(chosen, np.flatnonzero(keep), strict=True)]
        )
        entry = result["policy"][str(length)]
        assert entry["loss"]["policy"] == pytest.approx(policy, 1e-12)
        assert entry["forecast_times"] == keep.sum()
        fixed = {x: run.losses[x][keep, 0].mean() for x in ("SS", "I", "MS")}
        assert entry["best_fixed"] == min(fixed, key=fixed.get)


def test_the_second_half_is_scored_from_the_middle_on(toy):
    _, runs, result = toy
    middle = result["advice"][0]["decision_time"]
    for row in result["second_half"]:
        run = runs[row["N"]]
        keep = run.origins >= middle
        means = {x: run.losses[x][keep, 0].mean() for x in ("SS", "I", "MS")}
        assert row["winner"] == min(means, key=means.get)
        assert row["advised"] == result["advice"][0]["by_N"][str(row["N"])]["best"]


def _levels(data, model):
    """A result with the fields level_gaps reads: {N: {X: (mean, SE)}} for data and model."""

    def entry(values):
        return {x: {"mean": m, "standard_error": s} for x, (m, s) in values.items()}

    return {
        "levels": {
            "by_N": {
                str(n): {
                    "data": entry(data[n]),
                    "estimated_mean": entry(model[n]),
                    "known_mean": entry({x: (v[0] / 2, v[1]) for x, v in model[n].items()}),
                }
                for n in data
            }
        }
    }


def test_level_gaps_are_z_scores_of_the_loss_against_the_model():
    model = {n: dict.fromkeys(("SS", "I", "MS"), (10.0, 0.3)) for n in (50, 200)}
    data = {
        50: dict.fromkeys(("SS", "I", "MS"), (12.0, 0.4)),  # z = 2 / 0.5 = 4 for each
        200: {"SS": (11.0, 0.4), "I": (12.0, 0.4), "MS": (10.5, 0.4)},  # z = 2, 4, 1
    }
    gaps = real_series.level_gaps(_levels(data, model))
    assert [g["N"] for g in gaps] == [50, 200]
    assert gaps[0]["z"] == pytest.approx(dict.fromkeys(("SS", "I", "MS"), 4.0))
    assert gaps[0]["ratio_estimated"]["SS"] == pytest.approx(1.2)
    assert gaps[0]["ratio_known"]["SS"] == pytest.approx(2.4)
    assert [g["level"] for g in gaps] == ["off", "mixed"]
    assert real_series.level_gaps(_levels(data, model), margin=5)[0]["level"] == "within"
    data[50]["I"] = (12.0, None)  # too few blocks for a test: no level
    assert real_series.level_gaps(_levels(data, model))[0]["level"] is None


@pytest.mark.checks("Real series")
def test_the_first_half_names_every_clear_second_half_winner(summary):
    """The committed run: advice from the rows before the middle, winners after it."""
    clear = [row for r in summary["series"].values() for row in r["second_half"] if row["clear"]]
    assert clear and all(row["advised"] == row["winner"] for row in clear), clear


@pytest.mark.checks("Real series")
def test_following_the_advice_loses_no_more_than_its_standard_error(summary):
    """Against the best fixed choice in hindsight, wherever the group test has two segments."""
    tests = [
        entry["policy_minus_best_fixed"]
        for result in summary["series"].values()
        for entry in result["policy"].values()
        if entry["policy_minus_best_fixed"]["blocks"] >= 2
    ]
    assert tests and all(t["mean"] <= t["standard_error"] for t in tests)
