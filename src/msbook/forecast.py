"""msbook's three predictors as an sktime forecaster, and its timing against ``make_reduction``.

:class:`MultiStepForecaster` is sktime's forecaster interface (``fit``, ``predict``,
``predict_interval``, exogenous X, cross-validation with sktime's splitters) over
:func:`msbook.experiments.forecasting.forecast_series`: strategy "recursive" is SS (the
single-step least-squares model rolled out), "direct" is MS (the multi-step least squares),
"intermediate" is I (the single-step model fitted on the H-step loss, between the two) and
"auto" takes msbook's advice on the series. :func:`time_against_reduction` times msbook's fits
against sktime's ``make_reduction`` on the same rolling windows.

sktime is an optional dependency (``pip install msbook[forecast]``): ``import msbook`` does not
import this module; ``from msbook.forecast import MultiStepForecaster`` does, and sktime with it.
"""

from __future__ import annotations

import time

import jax.numpy as jnp
import numpy as np
import pandas as pd
from sktime.forecasting.base import BaseForecaster, ForecastingHorizon

from msbook.experiments.forecasting import Forecast, forecast_series
from msbook.fit.estimators import multi_step_predictor, single_step_predictor
from msbook.models.grams import regression_grams
from msbook.models.lags import check_lags

__all__ = ["STRATEGIES", "MultiStepForecaster", "time_against_reduction"]

STRATEGIES = {"recursive": "SS", "direct": "MS", "intermediate": "I", "auto": "auto"}
"""Each strategy of :class:`MultiStepForecaster` and the predictor of
:func:`~msbook.experiments.forecasting.forecast_series` it names."""


class MultiStepForecaster(BaseForecaster):
    """SS, I or MS as an sktime forecaster: the in-between predictor beside recursive and direct.

    On ``predict`` with horizon steps fh (out of sample, H = max fh), the predictor of the
    strategy is fitted on the last N rows of y (centred by their means) at that H and applied
    to the last row; ``predict_interval`` gives the intervals of
    :func:`~msbook.experiments.forecasting.forecast_series` at the requested coverages. X in
    ``fit`` is the past inputs u_t, aligned with y; X in ``predict`` holds the future inputs of
    steps 1, ..., H after the cutoff.

    Parameters
    ----------
    strategy : {"recursive", "direct", "intermediate", "auto"}
        "recursive": SS, the single-step least-squares model rolled out; "direct": MS, one least
        squares per step; "intermediate": I, the single-step model fitted on the H-step loss;
        "auto": the predictor msbook's advice names for the series at N and H.
    window_length : int, optional
        N, the rows fitted (default: all of y; at most all of y).
    lags : int or "auto"
        p in 1..10: the predictors regress on the last p rows of y (and X): "recursive" is
        the AR(p)/ARX(p) rolled out, "direct" the direct AR(p), "intermediate" the AR(p)
        fitted on the H-step loss; "auto": the order of least BIC.
    seed : int
        The seed of any random draw behind the advice or the intervals.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> from msbook.forecast import MultiStepForecaster
    >>> y = pd.Series(np.sin(np.arange(60) / 3) + 0.1 * np.cos(np.arange(60)))
    >>> forecaster = MultiStepForecaster("intermediate", window_length=40).fit(y)
    >>> forecaster.predict(fh=[1, 2, 3]).shape
    (3,)
    >>> forecaster.predict_interval(fh=[1, 2], coverage=0.9).shape
    (2, 2)
    """

    _tags = {
        "y_inner_mtype": "pd.DataFrame",
        "X_inner_mtype": "pd.DataFrame",
        "capability:multivariate": True,
        "capability:exogenous": True,
        "requires-fh-in-fit": False,
        "X-y-must-have-same-index": True,
        "capability:missing_values": False,
        "capability:insample": False,
        "capability:pred_int": True,
        "capability:pred_int:insample": False,
        "capability:non_contiguous_X": False,
        "authors": ["msbook"],
        "python_dependencies": "sktime",
    }

    def __init__(
        self,
        strategy: str = "auto",
        window_length: int | None = None,
        lags: int | str = 1,
        seed: int = 0,
    ):
        self.strategy = strategy
        self.window_length = window_length
        self.lags = lags
        self.seed = seed
        super().__init__()

    def _fit(self, y: pd.DataFrame, X: pd.DataFrame | None = None, fh=None):
        """Keep the series: each prediction fits at its own horizon.

        Parameters
        ----------
        y : pandas.DataFrame
            The outputs y_t, one column each.
        X : pandas.DataFrame, optional
            The inputs u_t on the index of y.
        fh : ForecastingHorizon, optional
            Unused: the horizon comes with ``predict``.

        Returns
        -------
        MultiStepForecaster
            self.

        Raises
        ------
        ValueError
            On an unknown strategy, a window length below 2 or a lag order outside 1..10.
        """
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {sorted(STRATEGIES)}, not {self.strategy!r}")
        if self.window_length is not None and int(self.window_length) < 2:
            raise ValueError(f"window_length must be at least 2, not {self.window_length}")
        if self.lags != "auto":
            check_lags(self.lags)
        self._outputs = y.to_numpy(dtype=float)
        self._output_columns = y.columns
        self._inputs = None if X is None else X.to_numpy(dtype=float)
        return self

    def forecast(self, fh, X: pd.DataFrame | None = None, levels=()) -> Forecast:
        """The forecast of steps 1, ..., max fh by msbook, with what chose the predictor.

        Parameters
        ----------
        fh : ForecastingHorizon or int or array of int
            Out-of-sample steps after the cutoff.
        X : pandas.DataFrame, optional
            The future inputs of steps 1, ..., H (required where ``fit`` had X).
        levels : sequence of float
            Interval levels in percent.

        Returns
        -------
        Forecast
            The point forecast of every step up to H, its intervals, ``predictor`` and
            ``decided_by``.

        Raises
        ------
        ValueError
            If the forecaster had inputs and X lacks a future step.
        """
        self.check_is_fitted()
        fh = fh if isinstance(fh, ForecastingHorizon) else ForecastingHorizon(fh)
        horizon = int(np.max(fh.to_relative(self.cutoff).to_numpy()))
        future = None
        if self._inputs is not None:
            ahead = ForecastingHorizon(np.arange(1, horizon + 1), is_relative=True)
            index = ahead.to_absolute_index(self.cutoff)
            if X is None or not index.isin(X.index).all():
                raise ValueError(f"X must hold the future inputs of steps 1..{horizon}")
            future = X.loc[index].to_numpy(dtype=float)
        rows = len(self._outputs)
        length = None if self.window_length is None else min(int(self.window_length), rows)
        return forecast_series(
            self._outputs,
            self._inputs,
            horizon=horizon,
            length=length,
            predictor=STRATEGIES[self.strategy],
            levels=tuple(levels),
            future_inputs=future,
            seed=self.seed,
            output_names=tuple(str(c) for c in self._output_columns),
            lags=self.lags,
        )

    def _predict(self, fh: ForecastingHorizon, X: pd.DataFrame | None = None) -> pd.DataFrame:
        """The point forecast at the steps of fh.

        Parameters
        ----------
        fh : ForecastingHorizon
            Out-of-sample steps after the cutoff.
        X : pandas.DataFrame, optional
            The future inputs of steps 1, ..., max fh.

        Returns
        -------
        pandas.DataFrame
            One row per step of fh, one column per output.
        """
        forecast = self.forecast(fh, X)
        steps = fh.to_relative(self.cutoff).to_numpy().astype(int) - 1
        return pd.DataFrame(
            forecast.mean[steps],
            index=fh.to_absolute_index(self.cutoff),
            columns=self._output_columns,
        )

    def _predict_interval(
        self, fh: ForecastingHorizon, X: pd.DataFrame | None, coverage: list[float]
    ) -> pd.DataFrame:
        """The prediction intervals at the steps of fh, one pair per coverage.

        Parameters
        ----------
        fh : ForecastingHorizon
            Out-of-sample steps after the cutoff.
        X : pandas.DataFrame, optional
            The future inputs of steps 1, ..., max fh.
        coverage : list of float
            Nominal coverages in [0, 1].

        Returns
        -------
        pandas.DataFrame
            Columns (output, coverage, "lower" | "upper"), one row per step of fh.
        """
        levels = {c: _level(c) for c in coverage}
        forecast = self.forecast(fh, X, [v for v in levels.values() if 0 < v < 100])
        steps = fh.to_relative(self.cutoff).to_numpy().astype(int) - 1
        columns, values = [], []
        for j, name in enumerate(self._output_columns):
            for c, level in levels.items():
                lower, upper = _ends(forecast, level)
                columns += [(name, c, "lower"), (name, c, "upper")]
                values += [lower[steps, j], upper[steps, j]]
        return pd.DataFrame(
            np.column_stack(values),
            index=fh.to_absolute_index(self.cutoff),
            columns=pd.MultiIndex.from_tuples(columns),
        )

    @classmethod
    def get_test_params(cls, parameter_set: str = "default") -> list[dict]:
        """The settings of sktime's estimator checks: I at one lag and SS at two, 20 rows.

        Two instances, the fewest the checks accept (each runs the whole suite again): the
        in-between predictor at the default lag order, and the recursive AR(2), so that the
        lagged regressors are checked too; the fixed window keeps the series' shapes few.

        Parameters
        ----------
        parameter_set : str
            sktime's name of a set of settings (one set here).

        Returns
        -------
        list of dict
            Keyword arguments of the two instances.
        """
        return [
            {"strategy": "intermediate", "window_length": 20},
            {"strategy": "recursive", "window_length": 20, "lags": 2},
        ]


def _level(coverage: float) -> float:
    """A coverage in [0, 1] in percent, an int where it is one."""
    level = round(100 * float(coverage), 10)
    return int(level) if level == int(level) else level


def _ends(forecast: Forecast, level: float) -> tuple[np.ndarray, np.ndarray]:
    """The interval ends at ``level`` percent: the mean at 0, unbounded at 100."""
    if level <= 0:
        return forecast.mean, forecast.mean
    if level >= 100:
        return np.full_like(forecast.mean, -np.inf), np.full_like(forecast.mean, np.inf)
    return forecast.lower[level], forecast.upper[level]


def _window_forecasts(
    outputs: np.ndarray, horizon: int, length: int, times: np.ndarray
) -> dict[str, np.ndarray]:
    """SS and MS fitted on every window y_{t-N}..y_{t-1} (centred) and applied at its last row."""
    rows = times[:, None] + np.arange(-length, 0)
    windows = outputs[rows]
    mean = windows.mean(axis=1, keepdims=True)
    centred = jnp.asarray(windows - mean)
    inputs = jnp.zeros((*centred.shape[:2], 0))
    counts = np.array([length])
    predictors = {
        "recursive": single_step_predictor(
            regression_grams(centred, inputs, 1, counts, False), horizon
        ),
        "direct": multi_step_predictor(regression_grams(centred, inputs, horizon, counts, False)),
    }
    last = np.asarray(centred[:, -1])
    return {
        name: np.einsum("kij,kj->ki", np.asarray(G)[:, 0], last).reshape(len(times), horizon, -1)
        + mean
        for name, G in predictors.items()
    }


def _reduction_forecasts(
    outputs: np.ndarray, horizon: int, length: int, times: np.ndarray, strategy: str
) -> np.ndarray:
    """The forecasts of ``make_reduction`` (LinearRegression, window_length 1) on every window."""
    from sklearn.linear_model import LinearRegression
    from sktime.forecasting.compose import make_reduction

    fh = np.arange(1, horizon + 1)
    forecasts = []
    for t in times:
        forecaster = make_reduction(LinearRegression(), window_length=1, strategy=strategy)
        forecaster.fit(pd.Series(outputs[t - length : t, 0]), fh=fh)
        forecasts.append(forecaster.predict(fh).to_numpy())
    return np.stack(forecasts)[..., None]


def time_against_reduction(
    outputs, horizon: int, length: int, stride: int = 1, windows: int | None = None
) -> dict:
    """Wall times of msbook's SS and MS and of sktime's ``make_reduction``, on the same windows.

    Both forecast steps 1..H from the last row of every window of N rows, t = N, N + stride,
    ...: msbook's recursive (SS) and direct (MS) least squares fitted on all windows at once
    (timed warm, after one untimed run compiles them), and ``make_reduction`` with a
    ``LinearRegression`` and window_length = 1, strategies "recursive" and "direct", fitted
    window by window, one after the other in the same run.

    Parameters
    ----------
    outputs : array_like, shape (T,) or (T, 1)
        A univariate series.
    horizon : int
        H.
    length : int
        N, the rows of each window.
    stride : int
        Rows between the windows' ends.
    windows : int, optional
        Time only the first this many windows (default: every window).

    Returns
    -------
    dict
        "windows", "msbook_seconds", "sktime_seconds", "ratio" (sktime's time over msbook's)
        and "largest_difference", the largest absolute difference between the two forecasts
        (each window's mean is the one constant of msbook's fits, the regression's intercept
        that of ``make_reduction``).

    Raises
    ------
    ValueError
        If the series is not univariate or too short for one window.
    """
    y = np.asarray(outputs, dtype=float)
    y = y[:, None] if y.ndim == 1 else y
    if y.shape[1] != 1:
        raise ValueError("make_reduction's comparison takes one output")
    times = np.arange(length, y.shape[0] - horizon + 1, stride)
    times = times if windows is None else times[:windows]
    if times.size == 0:
        raise ValueError(f"{y.shape[0]} rows are too few for N = {length} and H = {horizon}")
    _window_forecasts(y, horizon, length, times)  # compiles
    start = time.perf_counter()
    ours = _window_forecasts(y, horizon, length, times)
    msbook_seconds = time.perf_counter() - start
    start = time.perf_counter()
    theirs = {s: _reduction_forecasts(y, horizon, length, times, s) for s in ours}
    sktime_seconds = time.perf_counter() - start
    difference = max(float(np.max(np.abs(ours[s] - theirs[s]))) for s in ours)
    return {
        "windows": int(times.size),
        "msbook_seconds": msbook_seconds,
        "sktime_seconds": sktime_seconds,
        "ratio": sktime_seconds / msbook_seconds,
        "largest_difference": difference,
    }
