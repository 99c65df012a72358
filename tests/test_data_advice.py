"""`msbook advise --data`: reading a series, the advice for its identified model, bad input."""

import json

import numpy as np
import pytest

from msbook.experiments import data_advice
from msbook.experiments.data_advice import (
    REFIT_SHARE_MEANING,
    Series,
    advise_from_series,
    backtest,
    bootstrap_advice,
    decide,
    read_series,
)
from msbook.fit.identification import identify
from msbook.models.seeds import random_key, shifted_seed
from msbook.models.simulation import simulate
from msbook.models.systems import misspecified_controlled_system
from msbook.run.cli import main
from msbook.theory import advice

ROWS = 2000


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A CSV series of the control chapter's system (a = 0.9) in offset, scaled units."""
    data = simulate(misspecified_controlled_system(0.9), random_key(7), 1, ROWS, True)
    y, u = np.asarray(data.outputs[0, :, 0]), np.asarray(data.inputs[0, :, 0])
    path = tmp_path_factory.mktemp("data") / "series.csv"
    lines = ["temperature,heater"] + [
        f"{a + 20:.9f},{3 * b + 1:.9f}" for a, b in zip(y, u, strict=True)
    ]
    path.write_text("\n".join(lines) + "\n")
    return path, y, u


def run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_read_series_splits_inputs_from_outputs(recorded):
    path, y, u = recorded
    series = read_series(path, ("heater",))
    assert series.output_names == ("temperature",) and series.input_names == ("heater",)
    np.testing.assert_allclose(series.outputs[:, 0], y + 20, atol=1e-8)
    np.testing.assert_allclose(series.inputs[:, 0], 3 * u + 1, atol=1e-8)


def test_the_advice_is_that_of_the_identified_model_with_the_bootstrap_around_it(recorded):
    """Offsets and input scale do not change the identified model (centring and scaling by the
    data's own statistics), the theory is `advise` of its eq. (1) form at stationarity with the
    mean estimated, and the bootstrap's median N* lies near the point estimate."""
    path, y, u = recorded
    report = advise_from_series(
        read_series(path, ("heater",)), 5, 500, bootstrap=8, seed=shifted_seed(1)
    )
    direct = identify(y, u)
    assert report["identified"]["order"] == direct.order
    np.testing.assert_allclose(
        report["identified"]["system"]["A"], direct.model.to_system().A, atol=1e-6
    )
    expected = advice.advise(direct.model.to_system(), 5, 500, True, mean="estimated")
    assert report["theory_best"] == expected.best
    for key in ("SS", "I", "MS"):
        assert report["expected_loss"][key] == pytest.approx(expected.expected_loss[key], 1e-6)
    bootstrap = report["identification_bootstrap"]
    assert set(bootstrap) == set(BOOTSTRAP_KEYS)
    assert bootstrap["replicates"] == 8 and bootstrap["failed"] == 0
    assert bootstrap["resolution"] == 1 / 8 and bootstrap["meaning"] == REFIT_SHARE_MEANING
    for pair, value in report["crossover_N"].items():
        quantiles = bootstrap["crossover_N"][pair]["quantiles"]
        assert 0.5 * value < quantiles["q50"] < 2 * value, (pair, value, quantiles)


BOOTSTRAP_KEYS = ("replicates", "failed", "seed", "refit_share", "resolution", "meaning")
BOOTSTRAP_KEYS += ("crossover_N",)


def test_refit_shares_count_the_successful_refits():
    """At N = 300 three refits name I, one SS, one fails: shares of the four that succeeded, in
    steps of 1/4."""
    from msbook.models.systems import misspecified_system

    systems = [misspecified_system(0.5)] * 3 + [misspecified_system(0.75), None]
    report = bootstrap_advice(systems, 5, 300, seed=3)
    assert report["replicates"] == 5 and report["failed"] == 1 and report["seed"] == 3
    assert report["resolution"] == 1 / 4
    assert report["refit_share"] == {"SS": 0.25, "I": 0.75, "MS": 0.0}
    assert bootstrap_advice([None], 5, 300, seed=3)["resolution"] is None


def test_the_bootstrap_identifies_distinct_series_of_the_recorded_length(recorded, monkeypatch):
    """Each replicate is its own draw of T rows (the recorded series' length, not N): the
    series handed to identify, recorded by a stand-in that fails the refits (so that no refit
    is identified or advised)."""
    path, _, _ = recorded
    real, seen = data_advice.identify, []

    def recording(outputs, inputs=None, **options):
        seen.append(np.array(outputs, copy=True))
        if len(seen) == 1:  # the recorded series itself
            return real(outputs, inputs, **options)
        raise ValueError("not identified in this test")

    monkeypatch.setattr(data_advice, "identify", recording)
    report = advise_from_series(read_series(path, ("heater",)), 5, 500, bootstrap=8, seed=4)
    assert report["identification_bootstrap"]["failed"] == 8
    replicates = seen[1:]
    assert len(replicates) == 8 and all(series.shape == (ROWS, 1) for series in replicates)
    for i in range(8):
        for j in range(i):
            assert not np.allclose(replicates[i], replicates[j]), (i, j)


def test_a_series_of_length_N_defaults_to_all_rows(recorded):
    path, y, u = recorded
    series = Series(y[:, None], u[:, None], ("y",), ("u",))
    assert advise_from_series(series, 3, bootstrap=0)["N"] == ROWS


def test_advise_data_prints_json(capsys, recorded):
    path, _, _ = recorded
    argv = ["advise", "--data", str(path), "--inputs", "heater", "--H", "4", "--bootstrap", "0"]
    status, out, err = run(capsys, *argv)
    report = json.loads(out)
    assert status == 0 and report["N"] == ROWS and "identification_bootstrap" not in report
    assert report["identified"]["criterion"] == "BIC"


@pytest.mark.parametrize(
    ("text", "extra", "message"),
    [
        ("y,u\n1.0,abc\n", (), "is not a number"),
        ("y,u\n1.0,\n", (), "missing value"),
        ("y\n" + "1.0\n" * 300, (), "constant"),
        ("y\n1.0\n2.0\n0.5\n", (), "rows"),
        ("y,u\n1.0,2.0\n", ("--inputs", "v"), "no column named 'v'"),
        ("y,u\n1.0,2.0\n", ("--inputs", "y,u"), "every column is an input"),
        ("y,u\n1.0,2.0,3.0\n", (), "cells"),
    ],
)
def test_bad_data_is_one_line_and_status_2(capsys, tmp_path, text, extra, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    status, out, err = run(capsys, "advise", "--data", str(path), "--H", "3", *extra)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and message in err, err


def test_data_options_belong_to_data(capsys):
    argv = ["advise", "--setting", "misspecified", "--a", "0.5", "--H", "3", "--N", "50"]
    status, _, err = run(capsys, *argv, "--order", "2")
    assert status == 2 and "--order applies to --data" in err
    status, _, err = run(capsys, "advise", "--setting", "misspecified", "--a", "0.5", "--H", "3")
    assert status == 2 and "--N is required" in err


def test_N_beyond_the_rows_is_refused(capsys, recorded):
    path, _, _ = recorded
    status, _, err = run(capsys, "advise", "--data", str(path), "--H", "3", "--N", "999999")
    assert status == 2 and "exceeds" in err


def _evidence(best, clear):
    return {"best": best, "best_is_clear": clear}


@pytest.mark.parametrize(
    ("simulation", "scores", "best", "source"),
    [
        (None, None, "MS", "theory"),
        (_evidence("SS", True), None, "SS", "simulation"),
        (_evidence("SS", False), None, "SS", "simulation"),
        (_evidence("SS", True), _evidence("I", False), "SS", "simulation"),
        (_evidence("SS", True), _evidence("I", True), "I", "backtest"),
        (None, _evidence("I", False), "MS", "theory"),
        (None, _evidence("SS", True), "SS", "backtest"),
    ],
)
def test_the_decision_follows_the_stated_rule(simulation, scores, best, source):
    """A clear backtest decides; else the simulation where it ran; else the theory."""
    decision = decide({"best": "MS"}, simulation, scores)
    assert (decision["best"], decision["decided_by"]) == (best, source)
    named = {"MS"} | {e["best"] for e in (simulation, scores) if e is not None}
    assert decision["agree"] == (len(named) == 1)


def test_the_backtest_needs_five_disjoint_windows():
    """N + H rows per window: five of them run the backtest, fewer do not."""
    y = np.asarray(
        simulate(misspecified_controlled_system(0.9), random_key(3), 1, 300, True).outputs[0]
    )
    assert backtest(y[: 5 * 35 - 1], None, 5, 30) is None
    row = backtest(y[: 5 * 35], None, 5, 30)
    assert row is not None and row["disjoint_windows"] == 5 and row["N"] == 30
