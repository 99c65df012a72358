"""msbook.forecast: SS, I and MS as an sktime forecaster, and the timing against make_reduction.

sktime's own estimator checks of the class (over a thousand checks of its forecaster contract,
on the instances of ``MultiStepForecaster.get_test_params``) run here too.
"""

import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

pytest.importorskip("sktime")

from sktime.forecasting.model_evaluation import evaluate  # noqa: E402
from sktime.split import SlidingWindowSplitter  # noqa: E402
from sktime.utils.estimator_checks import check_estimator  # noqa: E402

import msbook as ms  # noqa: E402
from msbook.forecast import MultiStepForecaster, time_against_reduction  # noqa: E402


def _series(rows=48, seed=0):
    """An AR(1) observed through noise: SS, I and MS differ on it."""
    rng = ms.random_generator(seed)
    state = np.zeros(rows)
    for t in range(1, rows):
        state[t] = 0.8 * state[t - 1] + rng.standard_normal()
    return state + 0.5 * rng.standard_normal(rows) + 3.0


def _own_forecast(window, horizon, predictor):
    """msbook's predictor fitted on the window centred by its mean, at its last row."""
    mean = window.mean()
    y = jnp.asarray((window - mean)[None, :, None])
    u = jnp.zeros((1, len(window), 0))
    length = np.array([len(window)])
    single = ms.regression_grams(y, u, 1, length, False)
    multi = ms.regression_grams(y, u, horizon, length, False)
    if predictor == "SS":
        G = ms.single_step_predictor(single, horizon)
    elif predictor == "MS":
        G = ms.multi_step_predictor(multi)
    else:
        fit = ms.intermediate_model(multi, *ms.single_step_model(single), horizon)
        G = ms.intermediate_predictor(fit, horizon)
    return np.asarray(G)[0, 0, :, 0] * (window[-1] - mean) + mean


@pytest.mark.parametrize(
    ("strategy", "predictor"), [("recursive", "SS"), ("intermediate", "I"), ("direct", "MS")]
)
def test_the_point_forecast_is_msbooks_predictor_on_the_window(strategy, predictor):
    y = pd.Series(_series())
    forecaster = MultiStepForecaster(strategy, window_length=30).fit(y)
    forecast = forecaster.predict(fh=[1, 2, 3]).to_numpy()
    own = _own_forecast(y.to_numpy()[-30:], 3, predictor)
    np.testing.assert_allclose(forecast, own, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("strategy", ["recursive", "intermediate", "direct"])
def test_a_lag_order_forecasts_with_the_lagged_predictor(strategy):
    """lags=p is msbook's predictor at p lags on the window (:func:`ms.forecast_series`)."""
    y = pd.Series(_series())
    forecaster = MultiStepForecaster(strategy, window_length=30, lags=3).fit(y)
    forecast = forecaster.predict(fh=[1, 2, 3]).to_numpy()
    predictor = {"recursive": "SS", "intermediate": "I", "direct": "MS"}[strategy]
    own = ms.forecast_series(y.to_numpy()[-30:], horizon=3, predictor=predictor, levels=(), lags=3)
    np.testing.assert_allclose(forecast, own.mean[:, 0], rtol=1e-12)
    one = MultiStepForecaster(strategy, window_length=30).fit(y).predict(fh=[1, 2, 3])
    assert not np.allclose(forecast, one.to_numpy())
    with pytest.raises(ValueError, match="lag order p"):
        MultiStepForecaster(strategy, lags=0).fit(y)


def test_the_strategies_give_different_forecasts():
    y = pd.Series(_series())
    forecasts = [
        MultiStepForecaster(s, window_length=30).fit(y).predict(fh=[3]).to_numpy()
        for s in ("recursive", "intermediate", "direct")
    ]
    assert not np.allclose(forecasts[0], forecasts[2])


def test_sliding_windows_of_evaluate_are_its_fits_on_each_window():
    y = pd.Series(_series())
    splitter = SlidingWindowSplitter(fh=[1, 2, 3], window_length=30, step_length=6)
    forecaster = MultiStepForecaster("recursive", window_length=30)
    results = evaluate(forecaster, splitter, y, return_data=True)
    assert len(results) == splitter.get_n_splits(y) == 3
    first = results.iloc[0]
    own = _own_forecast(first["y_train"].to_numpy(), 3, "SS")
    np.testing.assert_allclose(first["y_pred"].to_numpy(), own, rtol=1e-6)
    assert np.isfinite(results["test_MeanAbsolutePercentageError"]).all()


def test_predict_needs_the_future_inputs_of_every_step():
    values = _series(53)
    y = pd.Series(values[:48])
    X = pd.DataFrame({"u": np.cos(np.arange(53))})
    forecaster = MultiStepForecaster("direct").fit(y, X=X.iloc[:48])
    assert forecaster.predict(fh=[1, 3], X=X.iloc[48:]).shape == (2,)
    with pytest.raises(ValueError, match="future inputs"):
        forecaster.predict(fh=[1, 3], X=X.iloc[48:50])


def test_intervals_widen_with_coverage_and_hold_the_point_forecast():
    y = pd.Series(_series())
    forecaster = MultiStepForecaster("intermediate", window_length=30).fit(y)
    mean = forecaster.predict(fh=[1, 2]).to_numpy()
    intervals = forecaster.predict_interval(fh=[1, 2], coverage=[0.5, 0.9])
    narrow, wide = intervals[(0, 0.5)], intervals[(0, 0.9)]
    assert (wide["lower"] < narrow["lower"]).all() and (narrow["upper"] < wide["upper"]).all()
    assert ((narrow["lower"] < mean) & (mean < narrow["upper"])).all()


def test_the_timing_reports_both_wall_times_on_the_same_windows():
    timing = time_against_reduction(_series(40), horizon=2, length=20, stride=5, windows=2)
    assert timing["windows"] == 2
    assert timing["ratio"] == pytest.approx(timing["sktime_seconds"] / timing["msbook_seconds"])
    assert timing["largest_difference"] < 1.0


def test_import_msbook_does_not_import_sktime():
    probe = "import sys, msbook\nprint('sktime' in sys.modules, 'msbook.forecast' in sys.modules)"
    completed = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120
    )
    assert completed.stdout.split() == ["False", "False"]


def test_the_forecaster_passes_sktimes_estimator_checks():
    """Every check of sktime's forecaster contract passes (``raise_exceptions`` turns a failed
    one into this test's failure)."""
    results = check_estimator(MultiStepForecaster, raise_exceptions=True, verbose=False)
    assert results and all(value == "PASSED" for value in results.values())
