"""Out-of-sample scores of SS, I and MS on a recorded series, by rolling origins.

At each origin o (every ``stride`` samples) and each window length N, the three predictors are
fitted by the book's estimators (:func:`msbook.experiments.montecarlo.fit_from_data`) on the window
y_{o+1..o+N} (with its inputs), centred and scaled by that window's own statistics, and scored
on the ``evaluation_length`` samples that follow it: the mean H-step loss
(1/n) sum_t ||Y_t - Ĝ z_t||^2 over the evaluation block (no sample of which is in the window).
The same origins serve every N, so the scores at different N are paired.

Windows of neighbouring origins overlap, so the scores of one predictor are autocorrelated
across origins. The standard error of a mean score, and of a mean difference of two scores
(the Diebold-Mariano statistic), is therefore Newey-West's (statsmodels' HAC covariance) with
as many lags as origins whose windows and evaluation blocks overlap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from msbook.experiments.montecarlo import fit_from_data
from msbook.fit.estimators import ESTIMATORS
from msbook.models.grams import regression_grams
from msbook.models.loss import empirical_loss
from msbook.theory.advice import PAIRS, pair_key


@dataclass(frozen=True)
class RollingOrigin:
    """Out-of-sample H-step losses of SS, I and MS at every origin and window length.

    Attributes
    ----------
    horizon : int
        H.
    lengths : numpy.ndarray of int, shape (G,)
        The window lengths N.
    origins : numpy.ndarray of int, shape (K,)
        The first (0-based) row of each window.
    evaluation_length : int
        The samples scored after each window.
    losses : dict of str to numpy.ndarray, shape (K, G)
        The mean H-step loss of each predictor on the block after each window.
    converged : numpy.ndarray of bool, shape (K, G)
        Whether the fit of I converged.
    """

    horizon: int
    lengths: np.ndarray
    origins: np.ndarray
    evaluation_length: int
    losses: dict[str, np.ndarray]
    converged: np.ndarray

    @property
    def stride(self) -> int | None:
        """Samples between origins (None for a single origin)."""
        return int(self.origins[1] - self.origins[0]) if len(self.origins) > 1 else None

    @property
    def overlap_lags(self) -> int:
        """Origins whose windows and evaluation blocks overlap: the Newey-West lags.

        Taken at the largest N (the most overlap), for every N alike.
        """
        span = int(self.lengths.max()) + self.evaluation_length
        return min(math.ceil(span / (self.stride or 1)), len(self.origins) - 1)

    def mean_and_standard_error(self, values: np.ndarray) -> tuple[float, float]:
        """The mean over origins of ``values`` (shape (K,)) and its Newey-West SE."""
        import statsmodels.api as sm

        values = np.asarray(values, dtype=float)
        fit = sm.OLS(values, np.ones_like(values)).fit(
            cov_type="HAC", cov_kwds={"maxlags": self.overlap_lags}
        )
        return float(fit.params[0]), float(fit.bse[0])

    def summary(self) -> dict:
        """JSON-ready scores per N.

        Each predictor's mean loss with SE, each pair's mean difference with SE, and the
        winner with whether it is ahead of the runner-up by more than 3 SE.
        """
        rows = []
        for g, length in enumerate(self.lengths):
            scores = {x: self.mean_and_standard_error(self.losses[x][:, g]) for x in ESTIMATORS}
            best, runner_up = sorted(ESTIMATORS, key=lambda x: scores[x][0])[:2]
            differences = {}
            for first, second in PAIRS:
                mean, error = self.mean_and_standard_error(
                    self.losses[first][:, g] - self.losses[second][:, g]
                )
                differences[pair_key(first, second)] = {"mean": mean, "standard_error": error}
            # PAIRS holds every pair once, so the best's lead is stored one way round or the other
            lead = differences.get(pair_key(runner_up, best))
            if lead is None:
                behind = differences[pair_key(best, runner_up)]
                lead = {"mean": -behind["mean"], "standard_error": behind["standard_error"]}
            gap, gap_error = lead["mean"], lead["standard_error"]
            rows.append(
                {
                    "N": int(length),
                    "loss": {x: {"mean": m, "standard_error": s} for x, (m, s) in scores.items()},
                    "difference": differences,
                    "best": best,
                    "best_is_clear": bool(gap > 3 * gap_error),
                    "unconverged_I_fits": int(np.sum(~self.converged[:, g])),
                }
            )
        return {
            "H": self.horizon,
            "origins": len(self.origins),
            "stride": self.stride,
            "evaluation_length": self.evaluation_length,
            "newey_west_lags": self.overlap_lags,
            "by_N": rows,
        }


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
) -> RollingOrigin:
    """Fit SS, I and MS on rolling windows and score them on the samples that follow.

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
        Samples between origins.
    progress : bool
        A progress bar over the window lengths.
    largest_length : int, optional
        The window length that fixes the origins (default: the largest of ``lengths``); a run
        of some of a grid's lengths at the grid's largest has the grid's origins.

    Returns
    -------
    RollingOrigin
        The out-of-sample loss of each predictor at every origin and window length.

    Raises
    ------
    ValueError
        If the series is too short for one window of the largest N and its evaluation block.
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
    last = samples - largest - evaluation_length
    if last < 0:
        raise ValueError(
            f"the series has {samples} rows, fewer than N = {largest} plus "
            f"{evaluation_length} evaluation samples"
        )
    origins = np.arange(0, last + 1, stride)
    losses = {x: np.empty((len(origins), len(lengths))) for x in ESTIMATORS}
    converged = np.empty((len(origins), len(lengths)), dtype=bool)
    for g, length in enumerate(tqdm(lengths, desc="window lengths", disable=not progress)):
        rows = origins[:, None] + np.arange(length + evaluation_length)
        y_window, y_block = _standardised(
            outputs[rows[:, :length]], outputs[rows[:, length:]], scale=False
        )
        u_window, u_block = _standardised(
            inputs[rows[:, :length]], inputs[rows[:, length:]], scale=True
        )
        predictors, fit = fit_from_data(
            jnp.asarray(y_window), jnp.asarray(u_window), np.array([length]), horizon
        )
        block_grams = regression_grams(
            jnp.asarray(y_block), jnp.asarray(u_block), horizon, np.array([evaluation_length])
        )
        for name, G in predictors.items():
            losses[name][:, g] = np.asarray(empirical_loss(G, block_grams))[:, 0]
        converged[:, g] = np.asarray(fit.converged)[:, 0]
    return RollingOrigin(horizon, lengths, origins, evaluation_length, losses, converged)
