"""``msbook forecast`` and :mod:`msbook.experiments.forecasting`: the forecast and its intervals."""

import functools
import json

import numpy as np
import pytest

import msbook as ms
from msbook.experiments import forecasting
from msbook.run.cli import main

H, N = 3, 60  # one H and N throughout: the tests share the compiled fits of their windows


@functools.cache
def _rollout(with_inputs: bool):
    """One stationary rollout of 2,000 rows of a system of the paper (one compiled simulation).

    Without inputs the misspecified system (d_y = 1), with them the well-specified one (d_y = 2,
    d_u = 1).
    """
    system = ms.well_specified_system(0.5) if with_inputs else ms.misspecified_system(0.5)
    data = ms.simulate(system, ms.random_key(1), 1, 2000, True)
    return np.asarray(data.outputs[0]), np.asarray(data.inputs[0])


def _series(part: int, samples: int, with_inputs: bool = False):
    """Rows [100 part, 100 part + samples) of :func:`_rollout`: outputs (T, d_y), inputs."""
    outputs, inputs = _rollout(with_inputs)
    rows = slice(100 * part, 100 * part + samples)
    assert 100 * part + samples <= len(outputs)
    return outputs[rows], inputs[rows]


def _independent_forecast(y, u, future, horizon, length, predictor, lags=1):
    """SS or MS at p lags on the last N rows by NumPy's least squares, the window's mean
    removed: the regressors [y_t; ...; y_{t-p+1}; u_t; ...] stacked row by row."""
    y, u = y[-length:], u[-length:]
    mean, u_mean, u_sd = y.mean(0), u.mean(0), u.std(0)
    yc = y - mean
    uc = (np.concatenate([u, future]) - u_mean) / u_sd
    d_y, d_u = y.shape[1], u.shape[1]

    def past(t):  # [y_t; y_{t-1}; ...; y_{t-p+1}]
        return np.concatenate([yc[t - i] for i in range(lags)])

    if predictor == "MS":
        times = range(lags - 1, length - horizon)
        Z = np.array([np.concatenate([past(t), uc[t : t + horizon].ravel()]) for t in times])
        Y = np.array([yc[t + 1 : t + horizon + 1].ravel() for t in times])
        G = np.linalg.lstsq(Z, Y, rcond=None)[0].T
        z = np.concatenate([past(length - 1), uc[length - 1 : length - 1 + horizon].ravel()])
        return mean + (G @ z).reshape(horizon, d_y)
    times = range(lags - 1, length - 1)
    Z = np.array([np.concatenate([past(t), uc[t]]) for t in times])
    coefficient = np.linalg.lstsq(Z, yc[lags:], rcond=None)[0].T
    A, B = coefficient[:, : lags * d_y], coefficient[:, lags * d_y :]
    history, steps = [yc[length - 1 - i] for i in range(lags)], []
    for k in range(horizon):
        step = A @ np.concatenate(history) + (B @ uc[length - 1 + k] if d_u else 0)
        history = [step, *history[:-1]]
        steps.append(step)
    return mean + np.array(steps)


@pytest.mark.parametrize(("predictor", "lags"), [("SS", 1), ("MS", 1), ("SS", 3), ("MS", 3)])
def test_forecast_mean_is_the_predictors_prediction(predictor, lags):
    """The recursive and direct ARX(p) forecasts, at p = 1 (the paper's) and p = 3."""
    y, u = _series(1, 200, with_inputs=True)
    future = ms.random_generator(2).standard_normal((H, u.shape[1]))
    result = ms.forecast_series(
        y, u, H, length=N, predictor=predictor, future_inputs=future, lags=lags
    )
    expected = _independent_forecast(y, u, future, H, N, predictor, lags)
    assert result.lags == lags
    np.testing.assert_allclose(result.mean, expected, rtol=1e-8, atol=1e-10)
    assert result.predictor == predictor and result.decided_by == "user"
    assert result.interval_method == "empirical"
    assert result.interval_errors == -(-(200 - H - N + 1) // H)  # H rows apart, any p
    assert result.output_names == ("y0", "y1")
    # the last future input enters no forecast of eq. (1)
    changed = future.copy()
    changed[-1] += 10.0
    again = ms.forecast_series(
        y, u, H, length=N, predictor=predictor, future_inputs=changed, lags=lags
    )
    np.testing.assert_allclose(again.mean, result.mean)


def test_intervals_nest_and_widen_with_the_level():
    y, _ = _series(3, 300)
    result = ms.forecast_series(y, horizon=H, length=N, predictor="SS", levels=(50, 80, 95))
    assert result.levels == (50, 80, 95)
    for narrow, wide in ((50, 80), (80, 95)):
        assert np.all(result.lower[wide] <= result.lower[narrow])
        assert np.all(result.upper[narrow] <= result.upper[wide])
    assert np.all(result.lower[50] < result.upper[50])


@pytest.mark.checks("Forecast intervals")
def test_gaussian_intervals_where_the_backtest_is_short():
    y, _ = _series(4, N + H + 100)  # 34 past forecast times H rows apart, fewer than 40
    result = ms.forecast_series(y, horizon=H, length=N, predictor="MS")
    assert result.interval_method == "gaussian" and result.interval_errors == 0
    np.testing.assert_allclose(result.mean, (result.upper[95] + result.lower[95]) / 2)
    # the in-sample k-step residual SD of MS on the last window, n - d_z degrees of freedom
    window = y[-N:] - y[-N:].mean(0)
    n = N - H
    Z, Y = window[:n], np.hstack([window[k : k + n] for k in range(1, H + 1)])
    residual = Y - Z @ np.linalg.lstsq(Z, Y, rcond=None)[0]
    scale = np.sqrt(np.sum(residual**2, axis=0) / (n - 1))[:, None]
    for level, z in ((80, 1.2815515655446004), (95, 1.959963984540054)):
        np.testing.assert_allclose((result.upper[level] - result.mean) / scale, z)


@pytest.mark.checks("Forecast intervals")
def test_backtest_uses_no_row_after_its_end():
    y, _ = _series(5, 300)
    end = 220
    times, errors = forecasting.backtest_errors(y, None, H, N, "SS", end=end)
    assert times.max() + H == end and np.all(np.diff(times) == H) and times.min() - N < H
    scrambled = y.copy()
    scrambled[end:] = ms.random_generator(6).permutation(y[end:])
    again = forecasting.backtest_errors(scrambled, None, H, N, "SS", end=end)
    np.testing.assert_array_equal(again[0], times)
    np.testing.assert_allclose(again[1], errors)
    # and the forecast at the end of rows [0, end) uses the same errors
    short = ms.forecast_series(y[:end], horizon=H, length=N, predictor="SS")
    assert short.interval_errors == len(times)


@pytest.mark.checks("Forecast intervals")
def test_coverage_is_nominal_on_a_stationary_series():
    y, _ = _series(5, 1500)
    result = forecasting.interval_coverage(y, None, H, N, "MS", stride=2)
    for level in (80, 95):
        values = result.coverage[level].mean()
        error = float(np.mean(result.standard_error[level]))
        assert abs(values - level / 100) < 3 * error, (level, values, error)
    summary = result.to_json()
    assert summary["N"] == N and set(summary["by_level"]) == {"80", "95"}


def test_coverage_scores_the_intervals_of_the_forecast():
    y, _ = _series(2, 400)
    result = forecasting.interval_coverage(y, None, H, N, "SS", stride=50)
    for row, t in enumerate(result.forecast_times):
        forecast = ms.forecast_series(y[:t], horizon=H, length=N, predictor="SS")
        realised = y[t : t + H]
        for level in (80, 95):
            inside = (forecast.lower[level] <= realised) & (realised <= forecast.upper[level])
            np.testing.assert_array_equal(result.inside[level][row], inside)


@pytest.mark.checks("Forecast intervals")
def test_coverage_uses_only_earlier_errors():
    y, _ = _series(2, 400)
    full = forecasting.interval_coverage(y, None, H, N, "SS", stride=2)
    cut = forecasting.interval_coverage(y[:300], None, H, N, "SS", stride=2)
    # a forecast time of both has the same interval: its hits agree
    shared = len(cut.forecast_times)
    np.testing.assert_array_equal(full.forecast_times[:shared], cut.forecast_times)
    for level in (80, 95):
        np.testing.assert_array_equal(full.inside[level][:shared], cut.inside[level])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"horizon": 0}, "H must be"),
        ({"length": 401}, "exceeds the 400 rows"),
        ({"levels": (80, 100)}, "strictly between 0 and 100"),
        ({"predictor": "AR"}, "predictor must be"),
        ({"lags": 0}, "lag order p must be an integer from 1 to 10"),
        ({"lags": 11}, "lag order p must be an integer from 1 to 10"),
        ({"lags": 2.5}, "lag order p must be an integer from 1 to 10"),
        ({"lags": 10, "length": 20}, "N must be at least 23 for H = 3 .* at p = 10 lags"),
    ],
)
def test_bad_arguments_are_one_line_value_errors(kwargs, message):
    y, _ = _series(3, 400)
    arguments = {"horizon": H, "predictor": "SS", **kwargs}
    with pytest.raises(ValueError, match=message) as error:
        ms.forecast_series(y, **arguments)
    assert "\n" not in str(error.value)


def test_inputs_need_future_inputs_of_h_rows():
    y, u = _series(4, 200, with_inputs=True)
    with pytest.raises(ValueError, match="future_inputs"):
        ms.forecast_series(y, u, 3, predictor="SS")
    with pytest.raises(ValueError, match="H = 3 rows"):
        ms.forecast_series(y, u, 3, predictor="SS", future_inputs=np.zeros((2, 1)))


def _csv(path, header, columns):
    np.savetxt(path, np.column_stack(columns), delimiter=",", header=header, comments="")
    return str(path)


def _run(capsys, *argv):
    status = main(list(argv))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_cli_csv_and_json(capsys, tmp_path):
    y, _ = _series(6, 300)
    path = _csv(tmp_path / "series.csv", "y", [y[:, 0]])
    status, out, _ = _run(
        capsys, "forecast", "--data", path, "--H", str(H), "--N", str(N), "--predictor", "SS"
    )
    assert status == 0
    lines = out.splitlines()
    assert lines[0] == "step,output,mean,lower_80,upper_80,lower_95,upper_95"
    assert [line.split(",")[:2] for line in lines[1:]] == [["1", "y"], ["2", "y"], ["3", "y"]]
    expected = ms.forecast_series(y, horizon=H, length=N, predictor="SS")
    means = [float(line.split(",")[2]) for line in lines[1:]]
    np.testing.assert_allclose(means, expected.mean[:, 0])
    status, out, _ = _run(
        capsys, "forecast", "--data", path, "--H", str(H), "--N", str(N), "--predictor", "MS",
        "--json", "--level", "90",
    )  # fmt: skip
    report = json.loads(out)
    assert status == 0
    assert set(report) == {
        "predictor", "decided_by", "interval_method", "interval_errors", "N", "lags",
        "levels", "fit_converged", "forecasts",
    }  # fmt: skip
    assert report["predictor"] == "MS" and report["decided_by"] == "user"
    assert report["interval_method"] == "empirical"
    assert report["interval_errors"] == 80  # the latest of 238 forecast times, H rows apart
    assert report["levels"] == [90] and len(report["forecasts"]) == H
    entry = report["forecasts"][1]
    assert set(entry) == {"step", "output", "mean", "lower", "upper"}
    assert entry["step"] == 2 and entry["output"] == "y" and set(entry["lower"]) == {"90"}
    assert entry["lower"]["90"] < entry["upper"]["90"]


def _input_file(tmp_path, seed):
    """A CSV of the well-specified system: outputs y0, y1 and the input u."""
    y, u = _series(seed, 200, with_inputs=True)
    return y, u, _csv(tmp_path / "series.csv", "y0,y1,u", [y, u])


def test_cli_future_inputs(capsys, tmp_path):
    y, u, path = _input_file(tmp_path, 12)
    future = _csv(tmp_path / "future.csv", "u", [np.arange(3.0)])
    status, out, _ = _run(
        capsys, "forecast", "--data", path, "--inputs", "u", "--H", str(H), "--N", str(N),
        "--predictor", "MS", "--future-inputs", future, "--json",
    )  # fmt: skip
    assert status == 0
    expected = ms.forecast_series(y, u, H, N, "MS", future_inputs=np.arange(3.0)[:, None])
    forecasts = json.loads(out)["forecasts"]
    assert [e["output"] for e in forecasts[:2]] == ["y0", "y1"]
    assert [e["mean"] for e in forecasts] == pytest.approx(expected.mean.ravel().tolist())


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--inputs", "u", "--H", "3"], "--future-inputs is required"),
        (["--H", "3", "--level", "100"], "strictly between 0 and 100"),
        (["--H", "3", "--level", "80", "0"], "strictly between 0 and 100"),
        (["--H", "3", "--N", "201"], "exceeds the 200 rows"),
        (["--H", "0"], "H must be at least 1"),
        (["--H", "3", "--predictor", "AR"], "invalid choice"),
        (["--H", "3", "--lags", "11"], "--lags must be from 1 to 10 or auto"),
        (["--H", "3", "--lags", "two"], "--lags must be an integer"),
    ],
)
def test_cli_bad_input_is_one_line_and_status_2(capsys, tmp_path, extra, message):
    _, _, path = _input_file(tmp_path, 13)
    outputs = [] if "--inputs" in extra else ["--outputs", "y0,y1"]
    status, out, err = _run(capsys, "forecast", "--data", path, *outputs, *extra)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and message in err, err


@pytest.mark.checks("Forecast intervals")
def test_the_committed_coverage_is_of_this_code_and_in_its_bands():
    """``book/paper_scale/paper/forecast-coverage.json`` (``msbook reproduce forecast-coverage``):
    of this configuration, and at every step of every series (over its outputs) inside
    :data:`~msbook.experiments.forecasting.COVERAGE_BANDS`, with a standard error."""
    from pathlib import Path

    from msbook.run.chunk_store import config_hash

    path = Path(__file__).parents[1] / "book" / "paper_scale" / "paper" / "forecast-coverage.json"
    summary = json.loads(path.read_text())
    configuration = forecasting.coverage_config()
    assert summary["config"] == configuration
    assert summary["config_hash"] == config_hash(configuration)
    parts = {(part["series"], part["predictor"]): part for part in summary["parts"]}
    assert set(parts) == {(n, x) for n in configuration["series"] for x in ms.ESTIMATORS}
    for (name, _), part in parts.items():
        assert part["N"] == configuration["series"][name]["N"] and part["blocks"] >= 2
        for level, (low, high) in forecasting.COVERAGE_BANDS.items():
            entry = part["by_level"][str(level)]
            coverage = np.array(entry["coverage"])
            assert coverage.shape == (part["H"], len(part["outputs"]))
            by_step = coverage.mean(axis=1)
            assert np.all((low <= by_step) & (by_step <= high)), (name, level, by_step)
            assert np.all(np.array(entry["standard_error"]) > 0)


def _unconverged_fits(monkeypatch):
    """The fits of I report that none converged (the same fits otherwise)."""
    lagged_window_fits = forecasting.lagged_window_fits

    def unconverged(*args, **kwargs):
        G, converged = lagged_window_fits(*args, **kwargs)
        return G, np.zeros_like(converged) if args[4] == "I" else converged

    monkeypatch.setattr(forecasting, "lagged_window_fits", unconverged)


def test_an_unconverged_fit_of_i_reports_no_numbers_and_exits_3(capsys, tmp_path, monkeypatch):
    """A forecast of I whose last fit did not converge says so, in Python and on the command
    line (status 3, a one-line error, the rows without numbers), instead of printing them."""
    y, _ = _series(6, 300)
    assert ms.forecast_series(y, horizon=H, length=N, predictor="I").converged
    _unconverged_fits(monkeypatch)
    forecast = ms.forecast_series(y, horizon=H, length=N, predictor="I")
    assert not forecast.converged
    report = forecast.to_json()
    assert report["fit_converged"] is False
    assert all(entry["mean"] is None for entry in report["forecasts"])
    path = _csv(tmp_path / "series.csv", "y", [y[:, 0]])
    status, out, err = _run(
        capsys, "forecast", "--data", path, "--H", str(H), "--N", str(N), "--predictor", "I"
    )
    assert status == 3 and "did not converge" in err and len(err.splitlines()) == 1
    assert out.splitlines()[1] == "1,y,,,,,"


def test_the_fit_of_i_at_p_lags_lies_between_ss_and_ms_and_auto_lags_is_bics_order():
    """At p = 2 the forecast of I is that of the AR(2) fitted on the H-step loss: its in-window
    H-step loss is between MS's (the least) and SS's; lags "auto" forecasts at the order of
    least BIC (:func:`msbook.models.lags.bic_lag_order`) and says so in ``lags``."""
    from msbook.models.lags import bic_lag_order, lagged_window_fits, window_second_moments

    y, _ = _series(2, 300)
    window = (y[-N:] - y[-N:].mean(0))[None]
    none = np.zeros((1, N, 0))
    moment = window_second_moments(window, none, H, 2)[0]
    d_z = 2
    losses = {}
    for name in ("SS", "I", "MS"):
        G = lagged_window_fits(window, none, H, 2, name)[0][0]
        Q = np.hstack([-G, np.eye(H)])
        losses[name] = np.trace(Q @ moment @ Q.T)
    assert losses["MS"] <= losses["I"] * (1 + 1e-12)
    assert losses["I"] <= losses["SS"] * (1 + 1e-12)
    assert moment.shape == (d_z + H, d_z + H)
    auto = ms.forecast_series(y, horizon=H, length=N, predictor="SS", lags="auto")
    assert auto.lags == bic_lag_order(y)[0]
    np.testing.assert_allclose(
        auto.mean,
        ms.forecast_series(y, horizon=H, length=N, predictor="SS", lags=auto.lags).mean,
    )


@pytest.mark.parametrize("predictor", ["SS", "I", "MS"])
def test_every_predictor_forecasts_at_the_largest_lag_order(predictor):
    """p = 10, the largest: each predictor fits (I converges) and forecasts finite numbers."""
    y, _ = _series(5, 300)
    result = ms.forecast_series(y, horizon=H, length=N, predictor=predictor, lags=10)
    assert result.lags == 10 and result.converged and np.all(np.isfinite(result.mean))
    assert result.interval_method == "empirical"


def test_the_coverage_cells_flatten_the_summary_against_each_band():
    """One cell per part, level, step and output; each cell's band verdict, z and per-step
    average are those of the summary's numbers, read directly."""
    summary = {
        "parts": [
            {"series": "a", "predictor": "SS", "outputs": ["y0", "y1"], "by_level": {
                "80": {"coverage": [[0.80, 0.76], [0.82, 0.83]],
                       "standard_error": [[0.01, 0.02], [0.04, 0.01]]},
                "95": {"coverage": [[0.95, 0.99], [0.90, 0.94]],
                       "standard_error": [[0.01, 0.02], [0.05, 0.01]]}}},
        ]
    }  # fmt: skip
    cells = forecasting.coverage_cells(summary)
    assert len(cells.share) == 8
    assert cells.inside.tolist() == [True, False, True, True, True, False, False, True]
    np.testing.assert_allclose(cells.z[:2], [0.0, -2.0])
    np.testing.assert_allclose(cells.z[6], -1.0)
    # per step over the outputs: 80 %: 0.78, 0.825 (both in); 95 %: 0.97, 0.92 (in, out)
    assert cells.step_average_inside.tolist() == [True] * 4 + [True, True, False, False]
    assert cells.label(5) == "a, SS, y1, step 1, 95 %"
