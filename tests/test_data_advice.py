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
    mean estimated, of the outputs divided by output_scale (its losses times output_scale^2 in
    the report), and the bootstrap's median N* lies near the point estimate."""
    path, y, u = recorded
    report = advise_from_series(
        read_series(path, ("heater",)), 5, 500, bootstrap=8, seed=shifted_seed(1)
    )
    scale = report["identified"]["output_scale"]
    assert scale == pytest.approx(np.std(y), rel=1e-9)
    direct = identify((y - y.mean()) / scale, u)
    assert report["identified"]["order"] == direct.order == identify(y, u).order
    np.testing.assert_allclose(
        report["identified"]["system"]["A"], direct.model.to_system().A, atol=1e-6
    )
    expected = advice.advise(direct.model.to_system(), 5, 500, True, mean="estimated")
    raw = advice.advise(identify(y, u).model.to_system(), 5, 500, True, mean="estimated")
    assert report["theory_best"] == expected.best == raw.best
    for key in ("SS", "I", "MS"):
        loss = report["expected_loss"][key]
        assert loss == pytest.approx(scale**2 * expected.expected_loss[key], 1e-6)
        assert loss == pytest.approx(raw.expected_loss[key], 1e-6)
    bootstrap = report["identification_bootstrap"]
    assert set(bootstrap) == set(BOOTSTRAP_KEYS)
    assert bootstrap["replicates"] == 8 and bootstrap["failed"] == 0
    assert bootstrap["resolution"] == 1 / 8 and bootstrap["meaning"] == REFIT_SHARE_MEANING
    for pair, value in report["crossover_N"].items():
        quantiles = bootstrap["crossover_N"][pair]["quantiles"]
        assert 0.5 * value < quantiles["q50"] < 2 * value, (pair, value, quantiles)


BOOTSTRAP_KEYS = ("replicates", "failed", "seed", "refit_share", "resolution", "meaning")
BOOTSTRAP_KEYS += ("tied_share", "crossovers", "crossover_N")


def test_refit_shares_count_the_successful_refits():
    """At N = 300 three refits name I, one SS, one fails: shares of the four that succeeded, in
    steps of 1/4."""
    from msbook.models.systems import misspecified_system

    systems = [misspecified_system(0.5)] * 3 + [misspecified_system(0.75), None]
    report = bootstrap_advice(systems, 5, 300, seed=3)
    assert report["replicates"] == 5 and report["failed"] == 1 and report["seed"] == 3
    assert report["resolution"] == 1 / 4
    # MS is within the tie slack of I at a = 0.5 (the mean estimated): a tie counts for both
    assert report["refit_share"] == {"SS": 0.25, "I": 0.75, "MS": 0.75}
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


def arma_series(rows, seed=11):
    """Two outputs of an ARMA process driven by one i.i.d. input: columns y1, y2, u."""
    rng = np.random.default_rng(seed)
    u, e = rng.standard_normal(rows), rng.standard_normal((rows, 2))
    y = np.zeros((rows, 2))
    for t in range(1, rows):
        y[t, 0] = 0.8 * y[t - 1, 0] + 0.5 * u[t - 1] + e[t, 0] + 0.6 * e[t - 1, 0]
        y[t, 1] = 0.5 * y[t - 1, 1] + 0.3 * y[t - 1, 0] + 0.5 * e[t, 1]
    return y, u


UNITS_ARGV = ("--H", "5", "--N", "30", "--order", "2", "--bootstrap", "0")
"""T = 600 rows at N = 30: the theory, the simulation and the backtest all run (the backtest's
shapes are those of test_the_backtest_needs_five_disjoint_windows: one output, no input)."""


@pytest.fixture(scope="module")
def units_reports(tmp_path_factory):
    """advise --data on y + 5 times 1, 1e100, 1e-100, 1e200 and 1e-200."""
    import contextlib
    import io

    y = arma_series(600)[0][:, 0] + 5
    folder = tmp_path_factory.mktemp("units")
    reports = {}
    for factor in (1.0, 1e100, 1e-100, 1e200, 1e-200):
        path = folder / f"scaled-{factor:g}.csv"
        path.write_text("y\n" + "\n".join(repr(float(v)) for v in y * factor) + "\n")
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            assert main(["advise", "--data", str(path), *UNITS_ARGV]) == 0
        reports[factor] = json.loads(out.getvalue())
    return reports


def _losses(report):
    """Every loss of the report: the theory's, the simulation's and the backtest's."""
    values = {
        f"theory {k} {x}": report[k][x] for k in data_advice.LOSS_ENTRIES for x in "SS I MS".split()
    }
    for x, entry in report["monte_carlo"]["expected_loss"].items():
        values[f"simulation {x}"] = entry["mean"]
    for x, entry in report["backtest"]["loss"].items():
        values[f"backtest {x}"] = entry["mean"]
    return values


@pytest.mark.parametrize("factor", [1e100, 1e-100, 1e200, 1e-200])
def test_the_units_of_the_outputs_do_not_change_the_advice(units_reports, factor):
    """y, 1e100 y, ..., 1e-200 y: the same best, decided_by and flags; the losses in the data's
    units (times factor^2) where that is a float, else in units of output_scale^2."""
    base, scaled = units_reports[1.0], units_reports[factor]
    assert base["monte_carlo"] is not None and base["backtest"] is not None
    for key in ("best", "decided_by", "theory_best", "converged", "decision"):
        assert scaled[key] == base[key], key
    assert scaled["identified"]["order"] == base["identified"]["order"]
    scale = base["identified"]["output_scale"]
    assert scaled["identified"]["output_scale"] == pytest.approx(factor * scale, rel=1e-12)
    mean = base["identified"]["output_mean"][0]
    assert scaled["identified"]["output_mean"][0] == pytest.approx(factor * mean, rel=1e-12)
    in_range = 1e-150 <= factor <= 1e150
    conversion = factor**2 if in_range else 1 / scale**2
    assert base["loss_units"] == "the outputs' units squared"
    assert scaled["loss_units"] == (
        base["loss_units"] if in_range else "identified.output_scale squared"
    )
    base_losses, scaled_losses = _losses(base), _losses(scaled)
    for name, value in base_losses.items():
        if value is None:
            assert scaled_losses[name] is None, name
        else:
            assert scaled_losses[name] == pytest.approx(value * conversion, rel=1e-6), name
    beyond = [w for w in scaled["warnings"] if "beyond floating point" in w]
    assert len(beyond) == (0 if in_range else 1)


@pytest.mark.parametrize(
    ("outputs", "inputs", "message"),
    [
        (data_advice.MAX_OUTPUTS + 1, 0, f"more than the {data_advice.MAX_OUTPUTS} advised on"),
        (1, data_advice.MAX_INPUTS + 1, f"more than the {data_advice.MAX_INPUTS} advised on"),
    ],
)
def test_too_many_columns_are_refused_before_any_work(capsys, tmp_path, outputs, inputs, message):
    rng = np.random.default_rng(2)
    names = [f"y{i}" for i in range(outputs)] + [f"u{i}" for i in range(inputs)]
    path = tmp_path / "wide.csv"
    rows = [",".join(f"{v:.5f}" for v in row) for row in rng.standard_normal((200, len(names)))]
    path.write_text("\n".join([",".join(names), *rows]) + "\n")
    extra = ("--inputs", ",".join(names[outputs:])) if inputs else ()
    status, out, err = run(capsys, "advise", "--data", str(path), "--H", "3", *extra)
    assert status == 2 and out == "" and err.count("\n") == 1 and message in err, err


def test_a_horizon_beyond_a_minute_of_advice_is_refused_before_any_work(capsys, tmp_path):
    """Ten outputs: H = 7 is the largest (about a minute of closed-form advice), 8 is refused."""
    assert data_advice.largest_horizon(data_advice.MAX_OUTPUTS) == 7
    assert data_advice.largest_horizon(1) >= 80  # the paper's single output: advise's own H limit
    rng = np.random.default_rng(4)
    path = tmp_path / "ten.csv"
    rows = [",".join(f"{v:.5f}" for v in row) for row in rng.standard_normal((200, 10))]
    path.write_text("\n".join([",".join(f"y{i}" for i in range(10)), *rows]) + "\n")
    status, out, err = run(capsys, "advise", "--data", str(path), "--H", "8")
    assert status == 2 and err.count("\n") == 1 and "at most H = 7 for this series" in err, err


def test_too_many_values_are_refused_before_any_work(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(data_advice, "MAX_CELLS", 300)
    path = tmp_path / "many.csv"
    values = np.random.default_rng(3).random((101, 3))
    path.write_text("a,b,c\n" + "\n".join(",".join(f"{v:.5f}" for v in row) for row in values))
    status, out, err = run(capsys, "advise", "--data", str(path), "--H", "3")
    assert status == 2 and err.count("\n") == 1, err
    assert "101 rows of 3 columns, more than the 300 values" in err, err


def test_too_many_rows_are_refused_before_any_work(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(data_advice, "MAX_ROWS", 100)
    path = tmp_path / "long.csv"
    path.write_text(
        "y\n" + "\n".join(f"{v:.5f}" for v in np.random.default_rng(3).random(101)) + "\n"
    )
    status, out, err = run(capsys, "advise", "--data", str(path), "--H", "3")
    assert status == 2 and err.count("\n") == 1 and "101 rows, more than the 100" in err, err


def test_the_bootstrap_draws_do_not_depend_on_its_chunks(monkeypatch):
    """Replicate i is drawn from the i-th split key whatever the chunk size (here 1 against
    all 3 at once): the series handed to identify, recorded by a stand-in."""
    import jax

    system, seed = misspecified_controlled_system(0.9), shifted_seed(5)
    seen: dict[int, list] = {}

    def recording(outputs, inputs=None, **options):
        seen.setdefault(chunk, []).append(np.array(outputs, copy=True))
        raise ValueError("not identified in this test")

    monkeypatch.setattr(data_advice, "identify", recording)
    for chunk in (3, 1):
        monkeypatch.setattr(
            data_advice, "bootstrap_chunk", lambda system, samples, size=chunk: size
        )
        assert data_advice.bootstrap_systems(system, 300, 3, seed, 1, 1) == [None] * 3
    for ours, theirs in zip(seen[1], seen[3], strict=True):
        np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12)
    expected = simulate(system, jax.random.key(seed), 3, 300, True)
    np.testing.assert_allclose(seen[1][2], np.asarray(expected.outputs[2]), rtol=1e-12, atol=1e-12)


def test_a_bootstrap_chunk_stays_within_its_memory():
    """10^6 rows of ten outputs: one replicate per chunk; 600 rows: every replicate at once."""
    from msbook.models.systems import LinearSystem

    d = 10
    wide = LinearSystem(
        A=0.5 * np.eye(d), B=np.zeros((d, 0)), Bw=np.eye(d), C=np.eye(d), Dv=np.zeros((d, d))
    )
    assert data_advice.bootstrap_chunk(wide, 10**6) == 1
    assert data_advice.bootstrap_chunk(misspecified_controlled_system(0.9), 600) >= 20


def test_the_advice_at_p_lags_is_the_lagged_theory_and_the_lagged_backtest(recorded):
    """At p = 2 the theory is :func:`msbook.theory.lagged.lagged_advice` of the identified
    model (the keys of the p = 1 report), the backtest fits the predictors at two lags, and
    the decision follows the same rule; "auto" takes the order of least BIC and says so."""
    from msbook.models.lags import bic_lag_order
    from msbook.theory.lagged import lagged_advice

    path, y, u = recorded
    series = read_series(path, ("heater",))
    report = advise_from_series(series, 3, 300, bootstrap=2, lags=2)
    assert report["lags"] == 2 and report["lag_selection"] == {"method": "user"}
    assert report["monte_carlo"] is None and "identification_bootstrap" not in report
    assert any("neither the identification bootstrap" in note for note in report["notes"])
    system = identify((y - y.mean()) / np.std(y), u).model.to_system()
    expected = lagged_advice(system, 3, 300, 2)
    assert set(expected) <= set(report) and report["theory_best"] == expected["best"]
    factor = report["identified"]["output_scale"] ** 2
    for name in ("SS", "I", "MS"):
        assert report["bias"][name] == pytest.approx(factor * expected["bias"][name], rel=1e-5)
    series_units = (series.outputs - series.outputs.mean(0)) / np.std(series.outputs)
    inputs = (series.inputs - series.inputs.mean(0)) / series.inputs.std(0)
    at_two = data_advice.backtest(series_units, inputs, 3, 300, lags=2)
    for name in ("SS", "I", "MS"):
        assert report["backtest"]["loss"][name]["mean"] == pytest.approx(
            factor * at_two["loss"][name]["mean"], rel=1e-6
        )
    assert report["decision"]["evidence"]["backtest"]["best"] == at_two["best"]
    auto = advise_from_series(series, 3, 300, bootstrap=0, with_backtest=False, lags="auto")
    assert auto["lag_selection"]["method"] == "BIC"
    assert auto["lags"] == bic_lag_order(series_units, inputs)[0]
    with pytest.raises(ValueError, match="lag order p must be an integer from 1 to 10"):
        advise_from_series(series, 3, 300, bootstrap=0, lags=11)
    with pytest.raises(ValueError, match="at p = 10 lags"):
        advise_from_series(series, 3, 25, bootstrap=0, lags=10)


def test_advise_data_takes_lags_and_refuses_them_without_data(capsys, recorded):
    path, _, _ = recorded
    argv = ["--data", str(path), "--inputs", "heater", "--H", "3", "--N", "400"]
    status, out, _ = run(capsys, "advise", *argv, "--bootstrap", "0", "--lags", "2")
    assert status == 0 and json.loads(out)["lags"] == 2
    status, out, err = run(capsys, "advise", "--setting", "example", "--H", "3", "--N", "400",
                           "--lags", "2")  # fmt: skip
    assert status == 2 and out == "" and "--lags applies to --data" in err
    status, out, err = run(capsys, "advise", *argv, "--lags", "0")
    assert status == 2 and "--lags must be from 1 to 10" in err
