"""Out-of-sample scores of SS, I and MS on a recorded series, by rolling forecast times.

A forecast at (0-based) row t by a window length N fits the predictors by the book's
estimators (:func:`msbook.experiments.montecarlo.fit_from_data`) on the window of rows
[t - N, t) (with its inputs), centred and scaled by that window's own statistics, and scores
them on the evaluation block of rows [t, t + ``evaluation_length``): the mean H-step loss
(1/n) sum_s ||Y_s - Ĝ z_s||^2 over the block (no row of which is in the window). The forecast
times are t_k = t_0 + k ``stride`` from t_0 = the largest N of the run to the last t with
t + ``evaluation_length`` <= T, the same for every N: every N is scored on the same evaluation
blocks, so the scores at different N are paired and differ in N alone, not in the period
they score.

Windows of neighbouring forecast times overlap, so the scores of one predictor are dependent
across forecast times, over as many rows as a window and its block span, which may be half
the series. A kernel (Newey-West) standard error with a bandwidth of the whole sample is then
about a third of the long-run variance (fixed-b theory: Kiefer and Vogelsang, 2005,
Econometric Theory 21(6):1130-1164), and "more than 3 SE" rejects a tie far more often than
its nominal level. The paired comparisons here are instead the t-test on q approximately
independent groups of Ibragimov and Müller (2010, "t-Statistic Based Correlation and
Heterogeneity Robust Inference", JBES 28(4):453-468): the span of the series is cut into q
contiguous segments, only forecast times whose window and evaluation block lie inside one
segment are kept, the values are averaged within each segment, and the q segment means are
compared by the t-statistic with Student's t_{q-1} critical values (:func:`paired_test`). The
segment means depend on disjoint stretches of the series, so they are about independent when
a segment is long against the series' memory; the test is then valid for any q >= 2, also
where the segment means have unequal variances (conservative at levels below 8.3 %, Bakirov
and Székely, 2006). q is at most half the disjoint (window, block) pairs that the span holds
(:func:`disjoint_windows`), so that each segment keeps about half its forecast times or more,
and at most :data:`MAX_BLOCKS`; where the span holds fewer than four disjoint pairs no test is
possible and no difference is significant.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from msbook.experiments.montecarlo import fit_from_data
from msbook.fit.estimators import multi_step_predictor, single_step_predictor
from msbook.models.grams import regression_grams
from msbook.models.lags import lagged_regression_vectors, lagged_window_fits
from msbook.models.loss import empirical_loss
from msbook.models.predictors import ESTIMATORS
from msbook.theory.advice import PAIRS, pair_key

__all__ = [
    "CLEAR_LEVEL",
    "MAX_BLOCKS",
    "PairedTest",
    "RollingOrigin",
    "disjoint_windows",
    "forecast_time_grid",
    "group_count",
    "least_squares_losses",
    "paired_test",
    "rolling_origin",
    "segment_groups",
]

CLEAR_LEVEL = 0.05
"""The level of the two-sided paired test by which a winner is *clear*: it beats every other
predictor at this level (:func:`paired_test`)."""
MAX_BLOCKS = 12
"""The most segments of the group t-test (Ibragimov and Müller's examples use 8 to 16: beyond
them the t_{q-1} critical value gains little)."""


def disjoint_windows(samples: int, length: int, evaluation_length: int) -> int:
    """How many disjoint (window, evaluation block) pairs ``samples`` rows hold.

    Parameters
    ----------
    samples : int
        Rows of the span.
    length : int
        The window length N.
    evaluation_length : int
        The rows of the evaluation block after each window.

    Returns
    -------
    int
        samples // (N + evaluation_length).
    """
    return int(samples) // (int(length) + int(evaluation_length))


def group_count(span: int, length: int, evaluation_length: int) -> int:
    """The segments q of the group t-test on a span of ``span`` rows.

    Half the disjoint (window, block) pairs of the span (:func:`disjoint_windows`), so that a
    forecast time straddles a segment's end for at most about half of the segment's forecast
    times, and at most :data:`MAX_BLOCKS`. A span of fewer than four pairs gets no test: with
    two segments of barely one window each, a segment mean is one skewed loss difference, and
    the test rejects a tie too often (the calibration in ``tools/calibrate_clear.py``).

    Parameters
    ----------
    span : int
        Rows from the first window's first row to the end of the series.
    length : int
        The window length N.
    evaluation_length : int
        The rows of each evaluation block.

    Returns
    -------
    int
        q; below 2 (no test possible) where the span holds fewer than four disjoint pairs.
    """
    pairs = disjoint_windows(span, length, evaluation_length)
    return min(MAX_BLOCKS, pairs // 2)


def segment_groups(
    forecast_times: np.ndarray,
    window_length: int,
    evaluation_length: int,
    samples: int,
    blocks: int | None = None,
) -> np.ndarray:
    """The segment of each forecast time in the group t-test, -1 for those not kept.

    The span, rows [min(t) - N, T), is cut into q contiguous segments of (nearly) equal
    length; a forecast time is kept in segment j when its window [t - N, t) and its evaluation
    block [t, t + ``evaluation_length``) both lie inside it. Segments that keep no forecast
    time are left out and the others numbered 0..q' - 1 in order.

    Parameters
    ----------
    forecast_times : numpy.ndarray of int, shape (K,)
        The forecast times t (0-based rows).
    window_length : int
        N.
    evaluation_length : int
        The rows of each evaluation block.
    samples : int
        T, the rows of the series.
    blocks : int, optional
        q (default :func:`group_count` of the span).

    Returns
    -------
    numpy.ndarray of int, shape (K,)
        The segment of each forecast time, or -1.
    """
    times = np.asarray(forecast_times, dtype=int)
    start = int(times.min()) - int(window_length)
    span = int(samples) - start
    count = group_count(span, window_length, evaluation_length) if blocks is None else blocks
    if count < 1:
        return np.full(times.shape, -1)
    bounds = start + (np.arange(count + 1) * span) // count
    segment = np.searchsorted(bounds, times - window_length, side="right") - 1
    inside = (segment >= 0) & (segment < count)
    inside &= times + evaluation_length <= bounds[np.minimum(segment + 1, count)]
    groups = np.where(inside, segment, -1)
    used = np.unique(groups[inside])
    return np.where(inside, np.searchsorted(used, groups), -1)


@dataclass(frozen=True)
class PairedTest:
    """A two-sided group t-test of a mean over forecast times (:func:`paired_test`).

    Floats for one series of values, arrays of the values' leading shape for a batch.

    Parameters
    ----------
    mean : float or numpy.ndarray
        The mean of the q segment means.
    standard_error : float or numpy.ndarray
        Their sample standard deviation over sqrt(q) (NaN where q < 2).
    statistic : float or numpy.ndarray
        (mean - null) / standard_error (NaN where q < 2).
    critical_value : float
        The (1 - level / 2) quantile of Student's t_{q-1} (NaN where q < 2).
    blocks : int
        q, the segments that keep a forecast time.
    significant : bool or numpy.ndarray of bool
        Whether abs(statistic) exceeds the critical value (False where q < 2).
    """

    mean: float | np.ndarray
    standard_error: float | np.ndarray
    statistic: float | np.ndarray
    critical_value: float
    blocks: int
    significant: bool | np.ndarray

    def to_json(self) -> dict:
        """The test's fields as a JSON-ready dict (one series of values).

        Returns
        -------
        dict
            "mean", "standard_error", "statistic", "critical_value", "blocks" and
            "significant".
        """
        return {
            "mean": float(self.mean),
            "standard_error": float(self.standard_error),
            "statistic": float(self.statistic),
            "critical_value": float(self.critical_value),
            "blocks": int(self.blocks),
            "significant": bool(self.significant),
        }


def paired_test(
    values: np.ndarray,
    forecast_times: np.ndarray,
    window_length: int,
    evaluation_length: int,
    samples: int | None = None,
    level: float = CLEAR_LEVEL,
    blocks: int | None = None,
    null: float | np.ndarray = 0.0,
) -> PairedTest:
    """Ibragimov and Müller's t-test on q segment means of values over forecast times.

    For a loss difference per forecast time (two predictors scored on the same blocks, or a
    policy against another), the test of "its expectation is ``null``" that stays at its level
    for windows that overlap over much of the series: the values whose window and evaluation
    block lie inside one of q contiguous segments of the series (:func:`segment_groups`) are
    averaged per segment, and the q means, about independent, are compared by the t-statistic
    with Student's t_{q-1} critical values (Ibragimov and Müller, 2010, JBES 28(4):453-468).

    Parameters
    ----------
    values : numpy.ndarray, shape (..., K)
        One value per forecast time (batched over leading axes: one test each).
    forecast_times : numpy.ndarray of int, shape (K,)
        The forecast times t (0-based rows): the window of each is rows [t - N, t), its
        evaluation block rows [t, t + ``evaluation_length``).
    window_length : int
        N.
    evaluation_length : int
        The rows of each evaluation block.
    samples : int, optional
        The end of the span (T, the rows of the series; default the last forecast time plus
        ``evaluation_length``, the rows the forecasts use).
    level : float
        The two-sided level.
    blocks : int, optional
        q (default :func:`group_count` of the span from the first window to the end).
    null : float or numpy.ndarray
        The expectation under the null (broadcast against the leading shape).

    Returns
    -------
    PairedTest
        The mean of the segment means, its standard error, the statistic, the critical value,
        q and whether the test rejects.
    """
    from scipy.special import stdtrit  # Student's t quantile (scipy.stats is slow to import)

    values = np.asarray(values, dtype=float)
    if samples is None:
        samples = int(np.max(forecast_times)) + int(evaluation_length)
    groups = segment_groups(forecast_times, window_length, evaluation_length, samples, blocks)
    count = int(groups.max()) + 1
    if count == 0:
        means = np.full((*values.shape[:-1], 1), np.nan)
    else:
        means = np.stack([values[..., groups == g].mean(axis=-1) for g in range(count)], -1)
    mean = means.mean(axis=-1)
    if count >= 2:
        error = means.std(axis=-1, ddof=1) / np.sqrt(count)
        critical = float(stdtrit(count - 1, 1 - level / 2))
    else:
        error, critical = np.full(mean.shape, np.nan), float("nan")
    with np.errstate(divide="ignore", invalid="ignore"):
        statistic = (mean - null) / error
    significant = np.abs(statistic) > critical  # False where NaN
    if values.ndim == 1:
        return PairedTest(
            float(mean), float(error), float(statistic), critical, count, bool(significant)
        )
    return PairedTest(mean, error, statistic, critical, count, significant)


@dataclass(frozen=True)
class RollingOrigin:
    """Out-of-sample H-step losses of the predictors at every forecast time and window length.

    Parameters
    ----------
    horizon : int
        H.
    lengths : numpy.ndarray of int, shape (G,)
        The window lengths N.
    forecast_times : numpy.ndarray of int, shape (K,)
        The (0-based) row t of each forecast: the window of N is rows [t - N, t), the
        evaluation block rows [t, t + ``evaluation_length``), the same for every N.
    evaluation_length : int
        The samples scored from each forecast time.
    samples : int
        T, the rows of the series.
    losses : dict of str to numpy.ndarray, shape (K, G)
        The mean H-step loss of each predictor fitted on its block.
    converged : numpy.ndarray of bool, shape (K, G)
        Whether the fit of I converged (True throughout where I is not fitted).
    """

    horizon: int
    lengths: np.ndarray
    forecast_times: np.ndarray
    evaluation_length: int
    samples: int
    losses: dict[str, np.ndarray]
    converged: np.ndarray

    @property
    def origins(self) -> np.ndarray:
        """The forecast times (the name kept for callers): the first row after each window."""
        return self.forecast_times

    @property
    def stride(self) -> int | None:
        """Samples between forecast times (None for a single one)."""
        times = self.forecast_times
        return int(times[1] - times[0]) if len(times) > 1 else None

    def subset(self, keep: np.ndarray) -> RollingOrigin:
        """The run on the forecast times ``keep`` selects, its span ending with their blocks.

        Parameters
        ----------
        keep : numpy.ndarray of bool, shape (K,)
            The forecast times kept (at least one).

        Returns
        -------
        RollingOrigin
            The same scores at the kept forecast times; ``samples`` is the last kept forecast
            time plus ``evaluation_length``, so that its tests cut only the rows they use.
        """
        keep = np.asarray(keep, dtype=bool)
        times = self.forecast_times[keep]
        return RollingOrigin(
            self.horizon,
            self.lengths,
            times,
            self.evaluation_length,
            int(times.max()) + self.evaluation_length,
            {x: v[keep] for x, v in self.losses.items()},
            self.converged[keep],
        )

    def test(self, values: np.ndarray, g: int, level: float = CLEAR_LEVEL) -> PairedTest:
        """The group t-test (:func:`paired_test`) of ``values`` (shape (K,)) at the g-th N.

        Parameters
        ----------
        values : numpy.ndarray, shape (K,)
            One value per forecast time (a loss, or a difference of two).
        g : int
            The index of N in ``lengths``.
        level : float
            The two-sided level.

        Returns
        -------
        PairedTest
            Its mean, standard error, statistic, critical value, q and verdict.
        """
        return paired_test(
            values,
            self.forecast_times,
            int(self.lengths[g]),
            self.evaluation_length,
            self.samples,
            level,
        )

    def summary(self) -> dict:
        """JSON-ready scores per N.

        Returns
        -------
        dict
            "H", "origins" (the number of forecast times), "first_forecast_time",
            "last_forecast_time", "stride", "evaluation_length", "samples", "clear_level" and
            "by_N", one entry per N with: "N"; "loss", per predictor its "mean" over every
            forecast time and the "standard_error" of the group t-test; "difference", per
            pair "A->B" of A's loss less B's, its "mean" over every forecast time and the
            test's "block_mean", "standard_error", "statistic", "critical_value", "blocks"
            and "significant"; "best", the predictor of least mean loss; "best_is_clear",
            whether it beats every other predictor by a significant test at
            :data:`CLEAR_LEVEL`; "effective_blocks", q; and "unconverged_I_fits". A
            standard error, statistic or critical value is NaN where q < 2.
        """
        names = [x for x in ESTIMATORS if x in self.losses]
        pairs = [p for p in PAIRS if p[0] in self.losses and p[1] in self.losses]
        rows = []
        for g, length in enumerate(self.lengths):
            losses = {x: self.losses[x][:, g] for x in names}
            scores = {
                x: {"mean": float(v.mean()), "standard_error": self.test(v, g).standard_error}
                for x, v in losses.items()
            }
            differences = {}
            for first, second in pairs:
                difference = losses[first] - losses[second]
                result = self.test(difference, g)
                differences[pair_key(first, second)] = {
                    "mean": float(difference.mean()),
                    "block_mean": result.mean,
                    "standard_error": result.standard_error,
                    "statistic": result.statistic,
                    "critical_value": result.critical_value,
                    "blocks": result.blocks,
                    "significant": result.significant,
                }
            best = min(names, key=lambda x: scores[x]["mean"])
            # the best's lead over each other predictor: the other's loss less the best's
            leads = [self.test(losses[x] - losses[best], g) for x in names if x != best]
            rows.append(
                {
                    "N": int(length),
                    "loss": scores,
                    "difference": differences,
                    "best": best,
                    "best_is_clear": all(t.significant and t.statistic > 0 for t in leads),
                    "effective_blocks": self.test(losses[best], g).blocks,
                    "unconverged_I_fits": int(np.sum(~self.converged[:, g])),
                }
            )
        return {
            "H": self.horizon,
            "origins": len(self.forecast_times),
            "first_forecast_time": int(self.forecast_times[0]),
            "last_forecast_time": int(self.forecast_times[-1]),
            "stride": self.stride,
            "evaluation_length": self.evaluation_length,
            "samples": self.samples,
            "clear_level": CLEAR_LEVEL,
            "by_N": rows,
        }


def forecast_time_grid(
    samples: int, largest_length: int, evaluation_length: int, stride: int
) -> np.ndarray:
    """t_0 = ``largest_length``, t_0 + stride, ... up to the last t with t + evaluation <= T.

    Parameters
    ----------
    samples : int
        T, the rows of the series.
    largest_length : int
        The largest window length N (its first window starts at row 0).
    evaluation_length : int
        The rows of each evaluation block.
    stride : int
        Rows between forecast times.

    Returns
    -------
    numpy.ndarray of int, shape (K,)
        The forecast times.

    Raises
    ------
    ValueError
        If the series is too short for one window of ``largest_length`` and its block.
    """
    last = int(samples) - int(evaluation_length)
    if last < largest_length:
        raise ValueError(
            f"the series has {samples} rows, fewer than N = {largest_length} plus "
            f"{evaluation_length} evaluation samples"
        )
    return np.arange(int(largest_length), last + 1, int(stride))


def _standardised(window: np.ndarray, block: np.ndarray, scale: bool):
    """Window and block centred by the window's means (and scaled by its SDs if ``scale``)."""
    mean = window.mean(axis=1, keepdims=True)
    sd = window.std(axis=1, keepdims=True) if scale else np.ones_like(mean)
    return (window - mean) / sd, (block - mean) / sd


def rolling_origin(
    outputs: np.ndarray,
    inputs: np.ndarray | None,
    horizon: int,
    lengths,
    evaluation_length: int,
    stride: int,
    progress: bool = False,
    largest_length: int | None = None,
    predictors: Sequence[str] = ESTIMATORS,
    batch_size: int | None = None,
    lags: int = 1,
) -> RollingOrigin:
    """Fit the predictors on rolling windows and score them on the samples that follow.

    Parameters
    ----------
    outputs : numpy.ndarray, shape (T, d_y)
        The series (as preprocessed; each window is centred by its own mean here).
    inputs : numpy.ndarray, shape (T, d_u), optional
        Its inputs (each window's scaled to unit variance, as eq. (1) has them).
    horizon : int
        H.
    lengths : array of int
        Window lengths N.
    evaluation_length : int
        Samples scored after each window (> H).
    stride : int
        Samples between forecast times.
    progress : bool
        A progress bar over the window lengths.
    largest_length : int, optional
        The window length that fixes the forecast times (default: the largest of
        ``lengths``); a run of some of a grid's lengths at the grid's largest has the grid's
        forecast times.
    predictors : sequence of str
        Which of "SS", "I" and "MS" to fit (without "I", no iterative fit runs).
    batch_size : int, optional
        Fit the windows in one batch of at least this many, padded with copies of the last
        window whose results are dropped: runs with different numbers of forecast times (and
        a Monte Carlo of as many datasets) then share their compiled fits of I.
    lags : int
        p: the predictors regress on y_t, ..., y_{t-p+1} (and the inputs), by
        :func:`msbook.models.lags.lagged_window_fits` where p > 1; the scored samples are
        those of p = 1 (their lagged regressors reach p - 1 rows back into the window).

    Returns
    -------
    RollingOrigin
        The out-of-sample loss of each predictor at every forecast time and window length.

    Raises
    ------
    ValueError
        If the series is too short for one window of the largest N and its evaluation block.

    Examples
    --------
    Windows of N = 20 rows of a white-noise series of 60 rows, each scored on the next 5:

    >>> import msbook as ms
    >>> outputs = ms.random_generator(0).standard_normal((60, 1))
    >>> scores = ms.rolling_origin(outputs, None, 2, [20], evaluation_length=5, stride=5)
    >>> scores.forecast_times.tolist(), scores.losses["MS"].shape
    ([20, 25, 30, 35, 40, 45, 50, 55], (8, 1))
    >>> sorted(scores.summary()["by_N"][0]["loss"])
    ['I', 'MS', 'SS']
    """
    outputs = np.asarray(outputs, dtype=float)
    if outputs.ndim == 1:
        outputs = outputs[:, None]
    samples = outputs.shape[0]
    inputs = np.zeros((samples, 0)) if inputs is None else np.asarray(inputs, float)
    lengths = np.asarray(lengths, dtype=int)
    if evaluation_length <= horizon:
        raise ValueError(f"the evaluation block must be longer than H = {horizon}")
    largest = int(lengths.max()) if largest_length is None else int(largest_length)
    if largest < lengths.max():
        raise ValueError(f"largest_length {largest} is below the largest N {lengths.max()}")
    times = forecast_time_grid(samples, largest, evaluation_length, stride)
    names = [x for x in ESTIMATORS if x in predictors]
    losses = {x: np.empty((len(times), len(lengths))) for x in names}
    converged = np.ones((len(times), len(lengths)), dtype=bool)
    padded = np.concatenate([times, np.repeat(times[-1:], max(0, (batch_size or 0) - len(times)))])
    kept = len(times)
    for g, length in enumerate(tqdm(lengths, desc="window lengths", disable=not progress)):
        if lags > 1:
            losses_g, converged[:, g] = _lagged_scores(
                outputs, inputs, padded, length, evaluation_length, horizon, lags, names, kept
            )
            for name in names:
                losses[name][:, g] = losses_g[name]
            continue
        rows = padded[:, None] + np.arange(-length, evaluation_length)
        y_window, y_block = _standardised(
            outputs[rows[:, :length]], outputs[rows[:, length:]], scale=False
        )
        u_window, u_block = _standardised(
            inputs[rows[:, :length]], inputs[rows[:, length:]], scale=True
        )
        y_window, u_window = jnp.asarray(y_window), jnp.asarray(u_window)
        if "I" in names:
            fitted, fit = fit_from_data(y_window, u_window, np.array([length]), horizon)
            converged[:, g] = np.asarray(fit.converged)[:kept, 0]
        else:
            fitted = {
                "SS": single_step_predictor(
                    regression_grams(y_window, u_window, 1, np.array([length]), False), horizon
                ),
                "MS": multi_step_predictor(
                    regression_grams(y_window, u_window, horizon, np.array([length]), False)
                ),
            }
        block_grams = regression_grams(
            jnp.asarray(y_block), jnp.asarray(u_block), horizon, np.array([evaluation_length])
        )
        for name in names:
            losses[name][:, g] = np.asarray(empirical_loss(fitted[name], block_grams))[:kept, 0]
    return RollingOrigin(horizon, lengths, times, evaluation_length, samples, losses, converged)


def _lagged_scores(outputs, inputs, times, length, evaluation_length, horizon, lags, names, kept):
    """:func:`rolling_origin`'s losses and convergence flags at one N, at p > 1 lags."""
    rows = times[:, None] + np.arange(-length, evaluation_length)
    y_window, y_block = _standardised(
        outputs[rows[:, :length]], outputs[rows[:, length - lags + 1 :]], scale=False
    )
    u_window, u_block = _standardised(
        inputs[rows[:, :length]], inputs[rows[:, length - lags + 1 :]], scale=True
    )
    vectors = lagged_regression_vectors(y_block, u_block, horizon, lags)
    d_z = lags * outputs.shape[1] + horizon * inputs.shape[1]
    z, Y = vectors[..., :d_z], vectors[..., d_z:]
    losses, converged = {}, np.ones(kept, dtype=bool)
    for name in names:
        G, flags = lagged_window_fits(y_window, u_window, horizon, lags, name)
        residual = Y - np.einsum("kij,ktj->kti", G, z)
        losses[name] = np.mean(np.sum(residual**2, axis=-1), axis=-1)[:kept]
        if name == "I":
            converged = flags[:kept]
    return losses, converged


def _centred_sums(prefix, totals, first, last, lag_a, lag_b, mean):
    """sum_{s in [first, last)} (y_{s+a} - m)(y_{s+b} - m)^T from the running sums."""
    if lag_a > lag_b:
        return np.swapaxes(_centred_sums(prefix, totals, first, last, lag_b, lag_a, mean), -1, -2)
    lag = lag_b - lag_a
    raw = prefix[:, lag, last + lag_a] - prefix[:, lag, first + lag_a]
    sum_a = totals[:, last + lag_a] - totals[:, first + lag_a]
    sum_b = totals[:, last + lag_b] - totals[:, first + lag_b]
    count = (last - first)[None, :, None, None]
    outer = mean[..., :, None] * mean[..., None, :]
    return (
        raw - sum_a[..., :, None] * mean[..., None, :] - mean[..., :, None] * sum_b[..., None, :]
    ) + count * outer


def least_squares_losses(
    outputs: np.ndarray,
    horizon: int,
    length: int,
    forecast_times: np.ndarray,
    evaluation_length: int,
) -> dict[str, np.ndarray]:
    """The out-of-sample losses of SS and MS at every forecast time, for a batch of series.

    What :func:`rolling_origin` gives for ``predictors=("SS", "MS")`` on series without
    inputs, from running sums of lagged products y_s y_{s+tau}^T (tau = 0..H) instead of
    Gram matrices per window: cheap enough for thousands of series.

    Parameters
    ----------
    outputs : numpy.ndarray, shape (M, T, d_y)
        M series.
    horizon : int
        H.
    length : int
        The window length N.
    forecast_times : numpy.ndarray of int, shape (K,)
        The forecast times t, with t >= N and t + ``evaluation_length`` <= T.
    evaluation_length : int
        The rows of each evaluation block (> H).

    Returns
    -------
    dict of str to numpy.ndarray, shape (M, K)
        "SS" and "MS": the mean H-step loss on each block of the fit on its window.
    """
    y = np.asarray(outputs, dtype=float)
    series, samples, d_y = y.shape
    padded = np.concatenate([y, np.zeros((series, horizon, d_y))], axis=1)
    products = np.stack(
        [
            np.einsum("mti,mtj->mtij", y, padded[:, tau : tau + samples])
            for tau in range(horizon + 1)
        ],
        axis=1,
    )
    zero = np.zeros((series, horizon + 1, 1, d_y, d_y))
    prefix = np.concatenate([zero, np.cumsum(products, axis=2)], axis=2)
    prefix = np.concatenate([prefix, np.repeat(prefix[:, :, -1:], horizon, axis=2)], axis=2)
    totals = np.concatenate([np.zeros((series, 1, d_y)), np.cumsum(y, axis=1)], axis=1)
    totals = np.concatenate([totals, np.repeat(totals[:, -1:], horizon, axis=1)], axis=1)
    times = np.asarray(forecast_times, dtype=int)
    start = times - length
    mean = (totals[:, times] - totals[:, start]) / length

    def sums(first, last, a, b):
        return _centred_sums(prefix, totals, first, last, a, b, mean)

    # SS: y_{s+1} on y_s for s in [t - N, t - 1); MS: y_{s+k} on y_s for s in [t - N, t - H)
    single = sums(start, times - 1, 1, 0) @ np.linalg.inv(sums(start, times - 1, 0, 0))
    gram = np.linalg.inv(sums(start, times - horizon, 0, 0))
    predictors = {
        "SS": [np.linalg.matrix_power(single, k) for k in range(1, horizon + 1)],
        "MS": [sums(start, times - horizon, k, 0) @ gram for k in range(1, horizon + 1)],
    }
    # the block: s in [t, t + evaluation - H), centred by the window's mean
    end = times + evaluation_length - horizon
    zz = sums(times, end, 0, 0)
    constant = sum(
        np.trace(sums(times, end, k, k), axis1=-2, axis2=-1) for k in range(1, 1 + horizon)
    )
    cross = [sums(times, end, k, 0) for k in range(1, horizon + 1)]
    losses = {}
    for name, G in predictors.items():
        total = constant + sum(
            np.trace(
                G_k @ zz @ np.swapaxes(G_k, -1, -2) - 2 * G_k @ np.swapaxes(Yz, -1, -2),
                axis1=-2,
                axis2=-1,
            )
            for G_k, Yz in zip(G, cross, strict=True)
        )
        losses[name] = total / (evaluation_length - horizon)
    return losses
