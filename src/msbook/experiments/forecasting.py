"""``msbook forecast``: the next H values of a recorded series, with prediction intervals.

The chosen predictor (SS rolled out, MS direct, or I fitted on the H-step loss) is fitted on the
last N rows of the series, centred by their own mean (and each input scaled by its standard
deviation) as the backtest of ``msbook advise --data`` fits a window
(:func:`msbook.experiments.rolling_origin.rolling_origin`), and its forecast of the next H rows
is the window's mean plus Ĝ z_{T-1}, with z_{T-1} = [y_{T-1}; u_{T-1}; ...; u_{T+H-2}] (0-based
rows: the last row of the file and the inputs of the rows forecast). ``predictor="auto"`` takes
the decision of :func:`msbook.experiments.data_advice.advise_from_series`, the evidence of
``msbook advise --data``.

The intervals come from the same predictor's own k-step errors (k = 1..H, per output) on a
past-only rolling origin of the series: at each of the latest forecast times t, H rows apart
(so that the rows they forecast do not overlap) and at most
:data:`msbook.experiments.data_advice.BACKTEST_ORIGINS` - 1 of them, ending at the latest t
with t + H <= T, the predictor is fitted on rows [t - N, t) and its forecasts of rows t..t+H-1
are compared with what was recorded. The latest errors, not those of the whole past: where the
noise level drifts (the tree rings' does), the intervals follow it. Where there are at least
:data:`MIN_INTERVAL_ERRORS` such errors, the interval of level L at step k is the forecast plus
the split-conformal quantiles of the k-step errors, (1 - L) / 2 and (1 + L) / 2 with the
finite-sample correction (n + 1) / n (``interval_method="empirical"``); otherwise it is the
Gaussian interval of the predictor's in-sample k-step residual variance on the last window,
corrected for the regressors' degrees of freedom (``"gaussian"``). Nothing a forecast uses
comes from the rows it forecasts.

:func:`interval_coverage` scores the intervals out of sample: at every forecast time of a grid,
the interval is built from the errors of earlier forecast times only (those whose rows end
before it), and the share of the realised values inside it, per step and output, has a
standard error from the group means of
:func:`msbook.experiments.rolling_origin.paired_test`, calibrated for overlapping windows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import NamedTuple

import numpy as np

from msbook.experiments.data_advice import BACKTEST_ORIGINS, SIMULATION_DATASETS
from msbook.experiments.rolling_origin import _standardised, paired_test
from msbook.experiments.series_file import Series
from msbook.models.lags import (
    bic_lag_order,
    check_lags,
    lagged_regression_vectors,
    lagged_window_fits,
    minimum_lagged_length,
)
from msbook.models.predictors import ESTIMATORS

__all__ = [
    "COVERAGE_BANDS",
    "COVERAGE_FIGURE",
    "CoverageCells",
    "DEFAULT_LEVELS",
    "MIN_INTERVAL_ERRORS",
    "PREDICTOR_CHOICES",
    "Forecast",
    "IntervalCoverage",
    "backtest_errors",
    "coverage_cells",
    "coverage_config",
    "coverage_part",
    "forecast_series",
    "interval_coverage",
    "series_coverage",
    "window_forecasts",
]

DEFAULT_LEVELS = (80, 95)
"""The interval levels (percent) of ``msbook forecast`` by default."""
MIN_INTERVAL_ERRORS = 40
"""The fewest past k-step errors from which an interval is an empirical quantile."""
PREDICTOR_CHOICES = ("auto", *ESTIMATORS)
"""The values of ``predictor``: "auto" (the advice's decision), "SS", "I" or "MS"."""


@dataclass(frozen=True)
class Forecast:
    """The forecast of the next H rows of every output, with intervals.

    Parameters
    ----------
    mean : numpy.ndarray, shape (H, d_y)
        The point forecasts of rows T..T+H-1 (0-based; step k = 1..H in row k - 1).
    lower, upper : dict of int to numpy.ndarray, shape (H, d_y)
        The interval bounds at each level (percent).
    predictor : str
        "SS", "I" or "MS".
    decided_by : str
        "user" where the predictor was given, else the evidence that decided the advice
        ("backtest", "simulation" or "theory").
    interval_method : str
        "empirical" (split-conformal quantiles of the past k-step errors), "gaussian" (from
        the in-sample k-step residual variance), or "none" (no levels asked for).
    interval_errors : int
        The past k-step errors each empirical quantile rests on (0 for "gaussian").
    output_names : tuple of str
        The outputs' names.
    length : int
        N, the rows fitted.
    converged : bool
        Whether the fit on the last N rows converged (always for SS and MS); where it did not,
        ``to_json`` and ``to_csv`` report no numbers.
    lags : int
        p, the lag order of the predictor.
    """

    mean: np.ndarray
    lower: dict
    upper: dict
    predictor: str
    decided_by: str
    interval_method: str
    interval_errors: int
    output_names: tuple[str, ...]
    length: int = field(default=0)
    converged: bool = True
    lags: int = 1

    @property
    def levels(self) -> tuple:
        """The interval levels (percent), in increasing order."""
        return tuple(sorted(self.lower))

    def to_json(self) -> dict:
        """The JSON object of ``msbook forecast --json``.

        Returns
        -------
        dict
            "predictor", "decided_by", "interval_method", "interval_errors", "N", "lags", "levels",
            "fit_converged" and "forecasts": one entry per step and output, {"step": k,
            "output": name, "mean": ..., "lower": {"80": ..., ...}, "upper": {...}}, the
            numbers null where the fit did not converge.
        """
        entries = []
        for step in range(self.mean.shape[0]):
            for j, name in enumerate(self.output_names):
                entries.append(
                    {
                        "step": step + 1,
                        "output": name,
                        "mean": self._number(self.mean[step, j]),
                        "lower": {
                            str(a): self._number(self.lower[a][step, j]) for a in self.levels
                        },
                        "upper": {
                            str(a): self._number(self.upper[a][step, j]) for a in self.levels
                        },
                    }
                )
        return {
            "predictor": self.predictor,
            "decided_by": self.decided_by,
            "interval_method": self.interval_method,
            "interval_errors": int(self.interval_errors),
            "N": int(self.length),
            "lags": int(self.lags),
            "levels": list(self.levels),
            "fit_converged": bool(self.converged),
            "forecasts": entries,
        }

    def _number(self, value) -> float | None:
        """A reported number: None where the fit did not converge."""
        return float(value) if self.converged else None

    def to_csv(self) -> str:
        """The CSV of ``msbook forecast``: step,output,mean,lower_L,upper_L for each level L.

        Returns
        -------
        str
            A header and one line per step and output, newline-terminated; the numbers'
            cells are empty where the fit did not converge.
        """
        header = ["step", "output", "mean"]
        for level in self.levels:
            header += [f"lower_{level}", f"upper_{level}"]
        lines = [",".join(header)]
        for step in range(self.mean.shape[0]):
            for j, name in enumerate(self.output_names):
                numbers = [self.mean[step, j]]
                for level in self.levels:
                    numbers += [self.lower[level][step, j], self.upper[level][step, j]]
                cells = [str(step + 1), _csv_cell(name)]
                cells += [repr(float(x)) if self.converged else "" for x in numbers]
                lines.append(",".join(cells))
        return "\n".join(lines) + "\n"


def _csv_cell(text: str) -> str:
    """A CSV cell, quoted where it holds a comma, a quote or a line break."""
    if any(c in text for c in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def _level_key(level) -> int | float:
    """A level (percent) in (0, 100), as an int where it is whole."""
    value = float(level)
    if not 0 < value < 100:
        raise ValueError(f"an interval level must lie strictly between 0 and 100, got {level}")
    return int(value) if value.is_integer() else value


def _window_data(outputs, inputs, ends, length: int, horizon: int, lags: int = 1):
    """The centred windows [t - N, t), their regressors z_{t-1} and the windows' output means.

    z_{t-1} = [y_{t-1}; ...; y_{t-p}; u_{t-1}; ...; u_{t+H-2}], centred (and the inputs scaled)
    by the window's statistics.
    """
    rows = ends[:, None] + np.arange(-length, horizon - 1)
    y_window, y_last = _standardised(
        outputs[rows[:, :length]], outputs[rows[:, length - lags : length][:, ::-1]], scale=False
    )
    u_window, u_future = _standardised(
        inputs[rows[:, :length]], inputs[rows[:, length - 1 :]], scale=True
    )
    regressor = np.concatenate(
        [y_last.reshape(len(ends), -1), u_future.reshape(len(ends), -1)], axis=1
    )
    mean = outputs[rows[:, :length]].mean(axis=1)
    return y_window, u_window, regressor, mean


def window_forecasts(
    outputs: np.ndarray,
    inputs: np.ndarray | None,
    ends: np.ndarray,
    length: int,
    horizon: int,
    predictor: str,
    batch_size: int = SIMULATION_DATASETS,
    lags: int = 1,
) -> np.ndarray:
    """The forecasts of rows t..t+H-1 by ``predictor`` fitted on rows [t - N, t), for each t.

    Each window is centred by its outputs' mean and its inputs scaled by their standard
    deviations (as the backtest of ``advise --data`` fits it); the forecast is the window's
    mean plus Ĝ z_{t-1}, z_{t-1} = [y_{t-1}; ...; y_{t-p}; u_{t-1}; ...; u_{t+H-2}]. The
    windows are fitted in batches of ``batch_size`` (which bounds the memory), by
    :func:`msbook.models.lags.lagged_window_fits`.

    Parameters
    ----------
    outputs : numpy.ndarray, shape (T, d_y)
        The series.
    inputs : numpy.ndarray, shape (T', d_u), optional
        Its inputs, with T' >= max(t) + H - 1 (rows beyond T: the inputs of rows forecast).
    ends : numpy.ndarray of int, shape (K,)
        The forecast times t (the first row after each window), N <= t <= T.
    length : int
        N.
    horizon : int
        H.
    predictor : str
        "SS", "I" or "MS".
    batch_size : int
        Windows fitted at once.
    lags : int
        p: the predictors regress on y_{t-1}, ..., y_{t-p} (and the inputs); SS is the
        recursive AR(p), MS the direct one, I the AR(p) fitted on the H-step loss.

    Returns
    -------
    numpy.ndarray, shape (K, H, d_y)
        The forecast of row t + k - 1 at step k.
    """
    return _window_fits(outputs, inputs, ends, length, horizon, predictor, batch_size, lags)[0]


def _window_fits(outputs, inputs, ends, length, horizon, predictor, batch_size, lags=1):
    """:func:`window_forecasts`, the Ĝ of each window and whether each window's fit converged.

    Shapes (K, H, d_y), (K, H d_y, d_y + H d_u) and (K,).
    """
    outputs = np.asarray(outputs, dtype=float)
    ends = np.asarray(ends, dtype=int)
    d_y = outputs.shape[1]
    inputs = np.zeros((outputs.shape[0] + horizon, 0)) if inputs is None else inputs
    inputs = np.asarray(inputs, dtype=float)
    results, predictors, flags = [], [], []
    for start in range(0, len(ends), batch_size):
        chunk = ends[start : start + batch_size]
        y_window, u_window, regressor, mean = _window_data(
            outputs, inputs, chunk, length, horizon, lags
        )
        # NumPy (nothing to compile); at p = 1 these are the paper's fits, those of the
        # backtest of advise --data (SS and MS to rounding, I to its tolerance)
        G, converged = lagged_window_fits(y_window, u_window, horizon, lags, predictor)
        forecast = np.einsum("kij,kj->ki", G, regressor).reshape(len(chunk), horizon, d_y)
        results.append((forecast + mean[:, None, :])[: len(chunk)])
        predictors.append(G[: len(chunk)])
        flags.append(converged[: len(chunk)])
    return (
        np.concatenate(results, axis=0),
        np.concatenate(predictors, axis=0),
        np.concatenate(flags, axis=0),
    )


def backtest_errors(
    outputs: np.ndarray,
    inputs: np.ndarray | None,
    horizon: int,
    length: int,
    predictor: str,
    origins: int = BACKTEST_ORIGINS,
    end: int | None = None,
    lags: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """The predictor's k-step errors at past forecast times, for the intervals of a forecast.

    The latest ``origins`` forecast times t >= N, H rows apart, ending at the latest t with
    t + H <= ``end``: the fit on rows [t - N, t) forecasts rows t..t+H-1, and the error is
    the recorded value less the forecast. No row at or after ``end`` enters.

    Parameters
    ----------
    outputs : numpy.ndarray, shape (T, d_y)
        The series.
    inputs : numpy.ndarray, shape (T, d_u), optional
        Its inputs.
    horizon, length : int
        H and N.
    predictor : str
        "SS", "I" or "MS".
    origins : int
        The most forecast times.
    end : int, optional
        The first row not used (default T).
    lags : int
        p, as in :func:`window_forecasts`.

    Returns
    -------
    times : numpy.ndarray of int, shape (K,)
        The forecast times (K = 0 where the series holds none).
    errors : numpy.ndarray, shape (K, H, d_y)
        y_{t+k-1} less its forecast at step k.
    """
    outputs = np.asarray(outputs, dtype=float)
    end = outputs.shape[0] if end is None else int(end)
    times = _backtest_times(end, length, horizon, origins)
    if not len(times):
        return times, np.zeros((0, horizon, outputs.shape[1]))
    forecasts = window_forecasts(outputs, inputs, times, length, horizon, predictor, lags=lags)
    return times, _realised(outputs, times, horizon) - forecasts


def _backtest_times(end: int, length: int, horizon: int, origins: int) -> np.ndarray:
    """The latest ``origins`` forecast times H rows apart: t + H <= end, t >= N, increasing."""
    last = end - horizon
    if last < length or origins < 1:
        return np.zeros(0, int)
    return np.arange(last, length - 1, -horizon)[:origins][::-1]


def _realised(outputs: np.ndarray, times: np.ndarray, horizon: int) -> np.ndarray:
    """y_{t+k-1} at step k for each forecast time t: shape (K, H, d_y)."""
    return outputs[times[:, None] + np.arange(horizon)]


def _empirical_bounds(
    errors: np.ndarray, level: float, axis: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """The split-conformal (1 -+ L) / 2 quantiles of the n errors along ``axis``.

    The upper bound is the ceil((n + 1) (1 + L) / 2)-th smallest error, the lower one the
    mirror image: each tail holds at most (1 - L) / 2 of a new exchangeable error.
    """
    count = errors.shape[axis]
    upper = min(1.0, (1 + level / 100) / 2 * (count + 1) / count)
    lower = max(0.0, 1.0 - upper)
    return (
        np.quantile(errors, lower, axis=axis, method="lower"),
        np.quantile(errors, upper, axis=axis, method="higher"),
    )


def _residual_scale(
    outputs, inputs, length: int, horizon: int, G: np.ndarray, lags: int = 1
) -> np.ndarray:
    """The in-sample k-step residual SD of Ĝ, fitted on the last window: shape (H, d_y).

    The residuals Y_s - Ĝ z_s over the window's N - H samples, their sum of squares divided
    by n - d_z for the d_z regressors fitted.
    """
    samples, d_y = outputs.shape
    rows = np.arange(samples - length, samples)
    y_window, _ = _standardised(outputs[rows][None], outputs[rows][None], scale=False)
    u_window, _ = _standardised(inputs[rows][None], inputs[rows][None], scale=True)
    vectors = lagged_regression_vectors(y_window, u_window, horizon, lags)
    d_z = G.shape[1]
    z, Y = vectors[0, :, :d_z], vectors[0, :, d_z:]
    residual = Y - z @ G.T
    variance = np.sum(residual**2, axis=0) / max(residual.shape[0] - d_z, 1)
    return np.sqrt(variance).reshape(horizon, d_y)


def _gaussian_bounds(scale: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray]:
    """The Gaussian interval of level L (percent) about 0 for the standard deviations ``scale``."""
    quantile = NormalDist().inv_cdf((1 + level / 100) / 2)
    return -quantile * scale, quantile * scale


def _check_arguments(outputs, inputs, horizon, length, future_inputs, lags=1):
    """The arrays as (T, d_y), (T + H, d_u) (the future inputs appended) and N; ValueError."""
    outputs = np.asarray(outputs, dtype=float)
    if outputs.ndim == 1:
        outputs = outputs[:, None]
    if outputs.ndim != 2 or outputs.shape[1] == 0:
        raise ValueError(f"outputs must have shape (T, d_y), got {outputs.shape}")
    samples, d_y = outputs.shape
    if int(horizon) != horizon or horizon < 1:
        raise ValueError(f"H must be an integer of at least 1, got {horizon}")
    horizon = int(horizon)
    if inputs is None:
        inputs = np.zeros((samples, 0))
    inputs = np.asarray(inputs, dtype=float)
    if inputs.ndim == 1:
        inputs = inputs[:, None]
    if inputs.shape[0] != samples:
        raise ValueError(f"inputs have {inputs.shape[0]} rows, the outputs {samples}")
    d_u = inputs.shape[1]
    if d_u and future_inputs is None:
        raise ValueError(
            f"the series has {d_u} inputs: give their values at the {horizon} rows forecast "
            "(future_inputs, --future-inputs)"
        )
    if d_u:
        future = np.asarray(future_inputs, dtype=float)
        if future.ndim == 1 and d_u == 1:
            future = future[:, None]
        if future.shape != (horizon, d_u):
            raise ValueError(
                f"the future inputs must have H = {horizon} rows of {d_u} inputs, got shape "
                f"{future.shape}"
            )
        if not np.all(np.isfinite(future)):
            raise ValueError("the future inputs must be finite numbers")
    elif future_inputs is not None and np.asarray(future_inputs).size:
        raise ValueError("future inputs given, but the series has no inputs")
    else:
        future = np.zeros((horizon, 0))
    if not (np.all(np.isfinite(outputs)) and np.all(np.isfinite(inputs))):
        raise ValueError("the series must hold finite numbers only")
    length = samples if length is None else length
    if int(length) != length:
        raise ValueError(f"N must be an integer, got {length}")
    length = int(length)
    lags = check_lags(lags)
    smallest = minimum_lagged_length(d_y, d_u, horizon, lags)
    if length > samples:
        raise ValueError(f"N = {length} exceeds the {samples} rows of the data")
    if length < smallest:
        lag_text = "" if lags == 1 else f" at p = {lags} lags"
        raise ValueError(
            f"N must be at least {smallest} for H = {horizon} with {d_y} outputs and {d_u} "
            f"inputs{lag_text} (the Gram matrices are singular below), got {length}"
        )
    return outputs, np.concatenate([inputs, future], axis=0), horizon, length


def _advised_predictor(outputs, inputs, names, input_names, horizon, length, seed, lags=1):
    """The advice's predictor and the evidence that decided it (no bootstrap)."""
    from msbook.experiments.data_advice import advise_from_series

    series = Series(outputs, inputs, names, input_names)
    report = advise_from_series(series, horizon, length, bootstrap=0, seed=seed, lags=lags)
    return report["best"], report["decided_by"]


def forecast_series(
    outputs: np.ndarray,
    inputs: np.ndarray | None = None,
    horizon: int = 1,
    length: int | None = None,
    predictor: str = "auto",
    levels: Sequence[float] = DEFAULT_LEVELS,
    future_inputs: np.ndarray | None = None,
    seed: int = 0,
    output_names: Sequence[str] | None = None,
    input_names: Sequence[str] | None = None,
    lags: int | str = 1,
) -> Forecast:
    """The forecast of the next H rows of a series by SS, I or MS, with prediction intervals.

    The predictor is fitted on the last N rows, centred by their mean (the inputs scaled by
    their standard deviations), as ``advise --data``'s backtest fits a window; the intervals
    are split-conformal quantiles of its own k-step errors on a past-only rolling origin of
    the series with the same N (:func:`backtest_errors`) where there are at least
    :data:`MIN_INTERVAL_ERRORS` of them, else Gaussian from its in-sample k-step residual
    variance.

    Parameters
    ----------
    outputs : numpy.ndarray, shape (T, d_y)
        y_0..y_{T-1}.
    inputs : numpy.ndarray, shape (T, d_u), optional
        u_0..u_{T-1} (eq. (1): y_{t+1} depends on u_t).
    horizon : int
        H >= 1.
    length : int, optional
        N: fit on the last N rows (default all T).
    predictor : str
        "auto" (the decision of :func:`msbook.experiments.data_advice.advise_from_series`
        at H and N, without its bootstrap), "SS", "I" or "MS".
    levels : sequence of float
        The interval levels in percent, each in (0, 100); none gives the point forecast alone
        (``interval_method="none"``, no backtest).
    future_inputs : numpy.ndarray, shape (H, d_u), optional
        The inputs u_T..u_{T+H-1} of the rows forecast; required when there are inputs. The
        forecast of row T+k-1 regresses on u_{T-1}..u_{T+H-2}, so the last row enters none.
    seed : int
        Seed of the advice's simulation (``auto``).
    output_names, input_names : sequence of str, optional
        The columns' names (default y0, y1, ... and u0, u1, ...).
    lags : int or "auto"
        p in 1..:data:`msbook.models.lags.MAX_LAGS`: the predictors regress on y_{T-1}, ...,
        y_{T-p} (and the inputs); SS is the recursive AR(p)/ARX(p), MS the direct one, I the
        AR(p) fitted on the H-step loss (:mod:`msbook.models.lags`). "auto": the order of
        least BIC (:func:`msbook.models.lags.bic_lag_order`). A predictor "auto" takes the
        advice at p lags.

    Returns
    -------
    Forecast
        The point forecasts, the intervals, and how they were made.

    Raises
    ------
    ValueError
        One line: H < 1, N outside [d_y + H d_u + H + 1, T], a level outside (0, 100),
        missing or misshapen future inputs, an unknown predictor, or (``auto``) what
        :func:`msbook.experiments.data_advice.advise_from_series` refuses.

    Examples
    --------
    An AR(1) series of 400 rows, forecast 3 steps ahead by MS fitted on its last 200 rows:

    >>> import msbook as ms
    >>> y = np.zeros((400, 1))
    >>> noise = ms.random_generator(0).standard_normal(400)
    >>> for t in range(1, 400):
    ...     y[t] = 0.8 * y[t - 1] + noise[t]
    >>> forecast = ms.forecast_series(y, horizon=3, length=200, predictor="MS")
    >>> forecast.mean.shape, forecast.interval_method, forecast.interval_errors
    ((3, 1), 'empirical', 66)
    >>> bool(np.all(forecast.lower[95] <= forecast.lower[80]))
    True
    """
    if predictor not in PREDICTOR_CHOICES:
        raise ValueError(
            f"predictor must be one of {', '.join(PREDICTOR_CHOICES)}, got {predictor!r}"
        )
    keys = sorted({_level_key(level) for level in levels})
    order = bic_lag_order(outputs, inputs)[0] if lags == "auto" else lags
    outputs, extended, horizon, length = _check_arguments(
        outputs, inputs, horizon, length, future_inputs, order
    )
    order = check_lags(order)
    samples, d_y = outputs.shape
    d_u = extended.shape[1]
    names = tuple(f"y{j}" for j in range(d_y)) if output_names is None else tuple(output_names)
    if len(names) != d_y:
        raise ValueError(f"{len(names)} output names for {d_y} outputs")
    if predictor == "auto":
        in_names = tuple(f"u{j}" for j in range(d_u)) if input_names is None else input_names
        chosen, decided_by = _advised_predictor(
            outputs, extended[:samples], names, tuple(in_names), horizon, length, seed, order
        )
    else:
        chosen, decided_by = predictor, "user"
    # the backtest's windows and the last one in one batch: one fit serves both
    # without levels, the point forecast alone: no backtest
    times = (
        _backtest_times(samples, length, horizon, BACKTEST_ORIGINS - 1)
        if keys
        else np.zeros(0, dtype=int)
    )
    padded = np.concatenate([outputs, np.full((horizon, d_y), np.nan)])
    ends = np.concatenate([times, [samples]])
    batch = SIMULATION_DATASETS
    forecasts, G, converged = _window_fits(
        padded, extended, ends, length, horizon, chosen, batch, order
    )
    mean = forecasts[-1]
    errors = _realised(outputs, times, horizon) - forecasts[:-1]
    lower, upper = {}, {}
    if not keys:
        method, count = "none", 0
    elif len(times) >= MIN_INTERVAL_ERRORS:
        method, count = "empirical", len(times)
        for key in keys:
            low, high = _empirical_bounds(errors, key)
            lower[key], upper[key] = mean + low, mean + high
    else:
        method, count = "gaussian", 0
        scale = _residual_scale(outputs, extended[:samples], length, horizon, G[-1], order)
        for key in keys:
            low, high = _gaussian_bounds(scale, key)
            lower[key], upper[key] = mean + low, mean + high
    return Forecast(
        mean,
        lower,
        upper,
        chosen,
        decided_by,
        method,
        count,
        names,
        length,
        bool(converged[-1]),
        order,
    )


@dataclass(frozen=True)
class IntervalCoverage:
    """The share of realised values inside past-only intervals, per level, step and output.

    Parameters
    ----------
    predictor : str
        "SS", "I" or "MS".
    horizon, length : int
        H and N.
    forecast_times : numpy.ndarray of int, shape (K,)
        The forecast times scored (each with at least :data:`MIN_INTERVAL_ERRORS` earlier
        errors).
    coverage : dict of level to numpy.ndarray, shape (H, d_y)
        The share of the K realised values inside the interval at each step and output.
    standard_error : dict of level to numpy.ndarray, shape (H, d_y)
        Its standard error over the q segment means of
        :func:`msbook.experiments.rolling_origin.paired_test` (NaN where q < 2).
    blocks : int
        q, the segments of the standard error.
    output_names : tuple of str
        The outputs' names.
    inside : dict of level to numpy.ndarray of bool, shape (K, H, d_y)
        Whether each realised value is inside its interval.
    """

    predictor: str
    horizon: int
    length: int
    forecast_times: np.ndarray
    coverage: dict
    standard_error: dict
    blocks: int
    output_names: tuple[str, ...]
    inside: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """The coverage as a JSON-ready dict.

        Returns
        -------
        dict
            "predictor", "H", "N", "forecast_times" (K), "first_forecast_time",
            "last_forecast_time", "blocks", "outputs" and "by_level": per level (a string),
            "coverage" and "standard_error", lists over steps of lists over outputs.
        """
        return {
            "predictor": self.predictor,
            "H": int(self.horizon),
            "N": int(self.length),
            "forecast_times": len(self.forecast_times),
            "first_forecast_time": int(self.forecast_times[0]),
            "last_forecast_time": int(self.forecast_times[-1]),
            "blocks": int(self.blocks),
            "outputs": list(self.output_names),
            "by_level": {
                str(level): {
                    "coverage": self.coverage[level].tolist(),
                    "standard_error": [
                        [None if not np.isfinite(x) else float(x) for x in row]
                        for row in self.standard_error[level]
                    ],
                }
                for level in sorted(self.coverage)
            },
        }


def interval_coverage(
    outputs: np.ndarray,
    inputs: np.ndarray | None,
    horizon: int,
    length: int,
    predictor: str,
    levels: Sequence[float] = DEFAULT_LEVELS,
    stride: int = 1,
    output_names: Sequence[str] | None = None,
) -> IntervalCoverage:
    """Out-of-sample coverage of the empirical intervals over rolling forecast times.

    The predictor is fitted on rows [t - N, t) at every forecast time t = N, N + 1, ... (up to
    the last with t + H <= T) and its k-step errors on rows t..t+H-1 recorded. At every
    ``stride``-th of them that has at least :data:`MIN_INTERVAL_ERRORS` earlier errors, the
    interval of each level is the one :func:`forecast_series` gives on rows [0, t): the
    forecast plus the split-conformal quantiles of the errors of the latest 199 earlier
    forecast times s with s + H <= t, H rows apart (rows before t only); the realised value
    is inside it or not. The share inside has the standard error of the
    group t-test (:func:`msbook.experiments.rolling_origin.paired_test`): the means over q
    contiguous segments that each hold a forecast time's window and rows, about independent.

    Parameters
    ----------
    outputs : numpy.ndarray, shape (T, d_y)
        The series.
    inputs : numpy.ndarray, shape (T, d_u), optional
        Its inputs (the recorded ones serve as the future inputs).
    horizon, length : int
        H and N.
    predictor : str
        "SS", "I" or "MS".
    levels : sequence of float
        The levels in percent.
    stride : int
        Rows between the forecast times scored.
    output_names : sequence of str, optional
        The outputs' names.

    Returns
    -------
    IntervalCoverage
        The coverage per level, step and output, with standard errors.

    Raises
    ------
    ValueError
        If no forecast time has :data:`MIN_INTERVAL_ERRORS` earlier errors.

    Examples
    --------
    White noise of 400 rows, MS fitted on windows of 40, every 2 rows:

    >>> import msbook as ms
    >>> y = ms.random_generator(0).standard_normal((400, 1))
    >>> result = ms.interval_coverage(y, None, 2, 40, "MS", stride=2)
    >>> len(result.forecast_times), result.coverage[95].shape
    (140, (2, 1))
    """
    outputs = np.asarray(outputs, dtype=float)
    if outputs.ndim == 1:
        outputs = outputs[:, None]
    samples, d_y = outputs.shape
    keys = sorted({_level_key(level) for level in levels})
    every = np.arange(length, samples - horizon + 1)  # every forecast time with its H rows
    errors = _realised(outputs, every, horizon) - window_forecasts(
        outputs, inputs, every, length, horizon, predictor
    )
    # the rows of ``every`` whose errors each interval uses, grouped by their number
    pools: dict[int, list] = {}
    for t in np.arange(length, samples - horizon + 1, int(stride)):
        pool = _backtest_times(int(t), length, horizon, BACKTEST_ORIGINS - 1) - length
        if len(pool) >= MIN_INTERVAL_ERRORS:
            pools.setdefault(len(pool), []).append((int(t), pool))
    if not pools:
        raise ValueError(
            f"no forecast time has {MIN_INTERVAL_ERRORS} earlier errors: the series is too short"
        )
    scored = np.array(sorted(t for group in pools.values() for t, _ in group))
    inside = {key: np.empty((len(scored), horizon, d_y), dtype=bool) for key in keys}
    for group in pools.values():
        times = np.array([t for t, _ in group])
        rows = np.searchsorted(scored, times)
        past = errors[np.stack([pool for _, pool in group])]  # (G, n, H, d_y)
        realised = errors[times - length]
        for key in keys:
            low, high = _empirical_bounds(past, key, axis=1)
            inside[key][rows] = (low <= realised) & (realised <= high)
    coverage, standard_error = {}, {}
    blocks = 0
    for key in keys:
        values = np.moveaxis(inside[key].astype(float), 0, -1)  # (H, d_y, K)
        test = paired_test(values, scored, length, horizon, samples, null=key / 100)
        coverage[key] = values.mean(axis=-1)
        standard_error[key] = np.asarray(test.standard_error)
        blocks = test.blocks
    names = tuple(f"y{j}" for j in range(d_y)) if output_names is None else tuple(output_names)
    return IntervalCoverage(
        predictor, horizon, length, scored, coverage, standard_error, blocks, names, inside
    )


def series_coverage(
    name: str, predictor: str, length: int | None = None, stride: int = 1
) -> IntervalCoverage:
    """:func:`interval_coverage` on a recorded series of the chapter, at its setting's H.

    SS and MS take a few seconds on each series at ``stride`` 1; I, fitted iteratively on
    every window, about ten times as long.

    Parameters
    ----------
    name : str
        A key of :data:`msbook.experiments.recorded_series.SETTINGS`.
    predictor : str
        "SS", "I" or "MS".
    length : int, optional
        N (default: the middle of the setting's grid of window lengths).
    stride : int
        Rows between the forecast times scored.

    Returns
    -------
    IntervalCoverage
        The 80 % and 95 % coverage per step and output.
    """
    from msbook.experiments.recorded_series import SETTINGS, load_series

    setting = SETTINGS[name]
    series = load_series(name)
    if length is None:
        length = setting.lengths[len(setting.lengths) // 2]
    inputs = series.inputs if series.inputs.shape[1] else None
    return interval_coverage(
        series.outputs,
        inputs,
        setting.horizon,
        length,
        predictor,
        stride=stride,
        output_names=series.output_names,
    )


COVERAGE_FIGURE = "forecast-coverage"
"""The run's name (``msbook reproduce forecast-coverage``), its folder and its summary's."""
COVERAGE_BANDS = {80: (0.77, 0.83), 95: (0.93, 0.97)}
"""The coverage each level should reach at every step on the chapter's series (over outputs)."""


def coverage_config() -> dict:
    """The configuration of ``msbook reproduce forecast-coverage`` (hashed into its summary).

    Returns
    -------
    dict
        "series": per recorded series its "H", "N" (the middle of its grid) and "stride" (1);
        "predictors", "levels", "min_interval_errors" and "origins" (the most past errors an
        interval rests on).
    """
    from msbook.experiments.recorded_series import SETTINGS

    return {
        "series": {
            name: {
                "H": setting.horizon,
                "N": setting.lengths[len(setting.lengths) // 2],
                "stride": 1,
            }
            for name, setting in SETTINGS.items()
        },
        "predictors": list(ESTIMATORS),
        "levels": list(DEFAULT_LEVELS),
        "min_interval_errors": MIN_INTERVAL_ERRORS,
        "origins": BACKTEST_ORIGINS - 1,
    }


def coverage_part(name: str, predictor: str) -> dict:
    """One part of ``msbook reproduce forecast-coverage``: a series' coverage by a predictor.

    Parameters
    ----------
    name : str
        A key of :data:`msbook.experiments.recorded_series.SETTINGS`.
    predictor : str
        "SS", "I" or "MS".

    Returns
    -------
    dict
        :meth:`IntervalCoverage.to_json` with "series" and "seconds".
    """
    import time

    setting = coverage_config()["series"][name]
    start = time.perf_counter()
    result = series_coverage(name, predictor, setting["N"], setting["stride"])
    return {"series": name, **result.to_json(), "seconds": time.perf_counter() - start}


class CoverageCells(NamedTuple):
    """Every (series, predictor, output, step, level) cell of a coverage summary, flat.

    Each parameter is a field of the same name, an array with one entry per cell.

    Parameters
    ----------
    series, predictor, output : numpy.ndarray of str
        Where the cell is.
    step, level : numpy.ndarray of int
        k = 1..H and the level L in percent.
    share, standard_error : numpy.ndarray
        The coverage and its standard error.
    inside : numpy.ndarray of bool
        Whether the share lies in the level's band.
    z : numpy.ndarray
        (share - L / 100) / standard error.
    step_average_inside : numpy.ndarray of bool
        Whether the average over the outputs of the cell's series, predictor, step and level
        lies in the band (the band's criterion, per step).
    """

    series: np.ndarray
    predictor: np.ndarray
    output: np.ndarray
    step: np.ndarray
    level: np.ndarray
    share: np.ndarray
    standard_error: np.ndarray
    inside: np.ndarray
    z: np.ndarray
    step_average_inside: np.ndarray

    def label(self, index: int) -> str:
        """The label "series, predictor, output, step k, L %" of one cell.

        Parameters
        ----------
        index : int
            The cell.

        Returns
        -------
        str
            Its label.
        """
        return (
            f"{self.series[index]}, {self.predictor[index]}, {self.output[index]}, "
            f"step {self.step[index]}, {self.level[index]} %"
        )


def coverage_cells(summary: dict, bands: dict = COVERAGE_BANDS) -> CoverageCells:
    """The cells of a ``forecast-coverage`` summary, each against its level and band.

    Parameters
    ----------
    summary : dict
        The summary of ``msbook reproduce forecast-coverage`` (its "parts").
    bands : dict of int to (float, float)
        The band of each level, as shares (default :data:`COVERAGE_BANDS`).

    Returns
    -------
    CoverageCells
        One entry per part, level, step and output.

    Examples
    --------
    >>> import msbook as ms
    >>> from msbook.experiments.forecasting import coverage_cells
    >>> part = {"series": "s", "predictor": "SS", "outputs": ["y"], "by_level": {"80": {
    ...     "coverage": [[0.8], [0.7]], "standard_error": [[0.02], [0.05]]}}}
    >>> cells = coverage_cells({"parts": [part]})
    >>> cells.inside.tolist(), np.round(cells.z, 6).tolist(), cells.label(1)
    ([True, False], [0.0, -2.0], 's, SS, y, step 2, 80 %')
    """
    columns: dict[str, list] = {name: [] for name in CoverageCells._fields}
    for part in summary["parts"]:
        for key, entry in part["by_level"].items():
            level = int(key)
            low, high = bands[level]
            share = np.asarray(entry["coverage"], dtype=float)
            error = np.asarray(entry["standard_error"], dtype=float)
            average = share.mean(axis=1)
            for (k, j), value in np.ndenumerate(share):
                columns["series"].append(part["series"])
                columns["predictor"].append(part["predictor"])
                columns["output"].append(part["outputs"][j])
                columns["step"].append(k + 1)
                columns["level"].append(level)
                columns["share"].append(value)
                columns["standard_error"].append(error[k, j])
                columns["inside"].append(low <= value <= high)
                columns["z"].append((value - level / 100) / error[k, j])
                columns["step_average_inside"].append(bool(low <= average[k] <= high))
    return CoverageCells(**{name: np.asarray(values) for name, values in columns.items()})
