"""The next H values of a series and their prediction intervals, from SS, I or MS.

A window of the last N rows is centred by its own means, the chosen predictor is fitted on it
and applied to z_t = [y_t; u_t; ...; u_{t+H-1}] of its last row t; each interval is Gaussian,
its variance the predictor's own mean squared k-step error on the window.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np
from scipy.stats import norm

from msbook.fit.estimators import (
    intermediate_model,
    intermediate_predictor,
    multi_step_predictor,
    single_step_model,
    single_step_predictor,
)
from msbook.models.grams import regression_grams
from msbook.models.predictors import ESTIMATORS

__all__ = ["Forecast", "forecast_series"]

_AUTO_RULE = "the intermediate predictor I, between SS and MS"


@dataclass(frozen=True)
class Forecast:
    """The next H values of every output, with prediction intervals.

    Each parameter is a field of the same name.

    Parameters
    ----------
    mean : numpy.ndarray, shape (H, d_y)
        The point forecast of y_{t+1}, ..., y_{t+H}.
    lower, upper : dict of int to numpy.ndarray, shape (H, d_y)
        The interval ends at each level (in percent).
    predictor : str
        "SS", "I" or "MS": the predictor that forecast.
    decided_by : str
        What chose it: "user", or the evidence of ``predictor="auto"``.
    interval_method : str
        How the intervals are made.
    interval_errors : int
        The k-step errors behind each interval.
    output_names : tuple of str
        The outputs' names.
    """

    mean: np.ndarray
    lower: dict = field(default_factory=dict)
    upper: dict = field(default_factory=dict)
    predictor: str = "I"
    decided_by: str = "user"
    interval_method: str = "gaussian"
    interval_errors: int = 0
    output_names: tuple[str, ...] = ()


def _regressors(outputs: np.ndarray, inputs: np.ndarray, horizon: int) -> np.ndarray:
    """z_t = [y_t; u_t; ...; u_{t+H-1}] for t = 0..T-H, shape (T-H+1, d_y + H d_u)."""
    rows = outputs.shape[0] - horizon + 1
    blocks = [outputs[:rows]] + [inputs[k : k + rows] for k in range(horizon)]
    return np.concatenate(blocks, axis=1)


def _fitted(outputs: np.ndarray, inputs: np.ndarray, horizon: int, predictor: str) -> np.ndarray:
    """Ĝ of ``predictor`` on one centred window, shape (H d_y, d_y + H d_u)."""
    y, u = jnp.asarray(outputs[None]), jnp.asarray(inputs[None])
    length = np.array([outputs.shape[0]])
    single = regression_grams(y, u, 1, length, False)
    if predictor == "SS":
        return np.asarray(single_step_predictor(single, horizon))[0, 0]
    multi = regression_grams(y, u, horizon, length, False)
    if predictor == "MS":
        return np.asarray(multi_step_predictor(multi))[0, 0]
    G_y, G_u = single_step_model(single)
    fit = intermediate_model(multi, G_y, G_u, horizon)
    return np.asarray(intermediate_predictor(fit, horizon))[0, 0]


def forecast_series(
    outputs,
    inputs=None,
    *,
    horizon: int,
    length: int | None = None,
    predictor: str = "auto",
    levels=(80, 95),
    future_inputs=None,
    seed: int = 0,
    output_names=None,
) -> Forecast:
    """Fit a predictor on the last N rows and forecast the next H values, with intervals.

    Parameters
    ----------
    outputs : array_like, shape (T, d_y)
        y_1, ..., y_T.
    inputs : array_like, shape (T, d_u), optional
        u_1, ..., u_T.
    horizon : int
        H.
    length : int, optional
        N, the rows of the window (default: all).
    predictor : {"auto", "SS", "I", "MS"}
        The predictor ("auto": I).
    levels : sequence of float
        Interval levels in percent.
    future_inputs : array_like, shape (H, d_u), optional
        u_{T+1}, ..., u_{T+H}; required with ``inputs``.
    seed : int
        Unused: the intervals draw nothing.
    output_names : sequence of str, optional
        The outputs' names.

    Returns
    -------
    Forecast
        The point forecast and the intervals.

    Raises
    ------
    ValueError
        On an unknown predictor, missing future inputs or a window too short.
    """
    y = np.asarray(outputs, dtype=float)
    y = y[:, None] if y.ndim == 1 else y
    u = np.zeros((y.shape[0], 0)) if inputs is None else np.asarray(inputs, dtype=float)
    d_u = u.shape[1]
    if d_u and future_inputs is None:
        raise ValueError("inputs need future_inputs, shape (H, d_u)")
    future = np.zeros((horizon, d_u)) if not d_u else np.asarray(future_inputs, float)
    name = "I" if predictor == "auto" else predictor
    if name not in ESTIMATORS:
        raise ValueError(f"predictor must be auto, SS, I or MS, not {predictor!r}")
    rows = y.shape[0] if length is None else min(int(length), y.shape[0])
    y, u = y[-rows:], u[-rows:]
    if rows <= horizon + y.shape[1] + horizon * d_u:
        raise ValueError(f"{rows} rows are too few for H = {horizon}")
    m_y, m_u = y.mean(axis=0), u.mean(axis=0)
    s_u = np.where(u.std(axis=0) > 0, u.std(axis=0), 1.0)
    y_c, u_c = y - m_y, (u - m_u) / s_u
    G = _fitted(y_c, u_c, horizon, name)
    # the last row's regressor: y_T and u_T, u_{T+1}, ..., u_{T+H-1}
    u_ahead = np.concatenate([u_c, (future - m_u) / s_u])
    z = _regressors(np.concatenate([y_c, np.zeros((horizon, y.shape[1]))]), u_ahead, horizon)
    mean = (G @ z[rows - 1]).reshape(horizon, -1) + m_y
    # the k-step errors on the window
    z_in = _regressors(y_c, u_c, horizon)[:-1]
    targets = np.stack([y_c[k + 1 : k + 1 + z_in.shape[0]] for k in range(horizon)], axis=1)
    errors = targets - (z_in @ G.T).reshape(z_in.shape[0], horizon, -1)
    scale = np.sqrt(np.mean(errors**2, axis=0))
    lower, upper = {}, {}
    for level in levels:
        width = norm.ppf(0.5 + float(level) / 200) * scale
        lower[level], upper[level] = mean - width, mean + width
    names = tuple(output_names) if output_names else tuple(f"y{i}" for i in range(y.shape[1]))
    decided_by = _AUTO_RULE if predictor == "auto" else "user"
    return Forecast(
        mean, lower, upper, name, decided_by, "gaussian (window k-step errors)", len(z_in), names
    )
