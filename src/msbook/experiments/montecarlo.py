"""Monte Carlo of the loss of SS, I and MS against N (Figs. 1 and 2) and against H (Fig. 6).

For each dataset (one rollout of length N_max) the Gram matrices at every N of a grid come
from one prefix sum; SS, MS and I are fitted from them and scored exactly, with no evaluation
rollouts: in the well-specified setting by the excess loss ||(Ĝ - G*) Sigma_z^{1/2}||_F^2
(Section III), otherwise by the population loss L(Ĝ) from stationary second moments
(Section IV). Datasets are processed
in chunks (bounded memory) and dataset i always uses the i-th key of
``jax.random.split(jax.random.key(seed), n_datasets)``, so results do not depend on the
chunk size.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Literal, NamedTuple, overload

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from msbook.fit.estimators import (
    IntermediateFit,
    IntermediateMethod,
    intermediate_model,
    intermediate_predictor,
    multi_step_predictor,
    single_step_model,
    single_step_predictor,
)
from msbook.models.grams import RegressionGrams, regression_grams
from msbook.models.koopman import KoopmanSystem, simulate_koopman
from msbook.models.loss import empirical_loss, excess_loss
from msbook.models.moments import population_grams, regressor_covariance
from msbook.models.predictors import ESTIMATORS
from msbook.models.rollout import true_predictor
from msbook.models.simulation import Trajectories, dataset_keys, simulate, simulate_from_keys
from msbook.models.systems import LinearSystem, check_horizon, minimum_length
from msbook.theory.estimated_mean import check_mean
from msbook.theory.koopman import limit_losses

__all__ = [
    "HorizonCurves",
    "LossCurves",
    "WindowMeans",
    "balanced_chunk_size",
    "centred_grams",
    "checked_lengths",
    "chunk_bounds",
    "chunk_losses",
    "fit_from_data",
    "fit_predictors",
    "horizon_chunk",
    "horizon_curves",
    "length_grid",
    "loss_curves",
    "mean_and_standard_error",
    "over_chunks",
    "residual_loss_from_simulation",
    "scaled_limit",
    "trajectory_losses",
]


def mean_and_standard_error(values: np.ndarray, axis: int = 0) -> tuple[Any, Any]:
    """The mean of ``values`` along ``axis`` (the datasets) and its standard error.

    Standard error: the sample standard deviation (ddof = 1) over sqrt(number of datasets).
    Every Monte Carlo average of the package and the book uses it.

    Parameters
    ----------
    values : numpy.ndarray
        The per-dataset values.
    axis : int
        The axis of the datasets.

    Returns
    -------
    mean : numpy.ndarray or float
        The mean along ``axis``.
    standard_error : numpy.ndarray or float
        Its standard error.

    Examples
    --------
    >>> import msbook as ms
    >>> mean, error = ms.mean_and_standard_error(np.array([1.0, 2.0, 3.0, 6.0]))
    >>> float(mean), round(float(error), 6)
    (3.0, 1.080123)
    """
    values = np.asarray(values)
    spread = values.std(axis=axis, ddof=1) / np.sqrt(values.shape[axis])
    return values.mean(axis=axis), spread


class _DatasetAverages:
    """Means over datasets of ``values[name]`` (axis 0), shared by the Monte Carlo results."""

    values: dict[str, np.ndarray]
    converged: np.ndarray

    @property
    def n_datasets(self) -> int:
        """Number of datasets."""
        return self.converged.shape[0]

    def mean(self, name: str) -> np.ndarray:
        """The mean of ``values[name]`` over datasets (E L or E excess, per grid point)."""
        return mean_and_standard_error(self.values[name])[0]

    def standard_error(self, name: str) -> np.ndarray:
        """Standard error of :meth:`mean` over datasets."""
        return mean_and_standard_error(self.values[name])[1]


@dataclass
class LossCurves(_DatasetAverages):
    """Losses of SS, I and MS on a grid of dataset lengths (:func:`loss_curves`).

    Parameters
    ----------
    lengths : numpy.ndarray, shape (G,)
        The dataset lengths N.
    values : dict of str to numpy.ndarray, shape (n_datasets, G)
        Per dataset and N, keyed by "SS", "I", "MS": the excess loss L(Ĝ_N) - L(G*) for a
        well-specified system, the loss L(Ĝ_N) otherwise (see ``quantity``).
    converged : numpy.ndarray of bool, shape (n_datasets, G)
        Whether the fit of I converged.
    horizon : int
        H.
    seed : int
        The seed of the datasets.
    intermediate_method : str
        How I is fitted.
    gradient_norm : numpy.ndarray, shape (n_datasets, G)
        The gradient norm of each fit of I where it stops (empty when not recorded).
    quantity : str
        "excess loss" (well-specified) or "loss" (misspecified): what ``values`` holds.
    """

    lengths: np.ndarray
    values: dict[str, np.ndarray]
    converged: np.ndarray
    horizon: int
    seed: int
    intermediate_method: str = "levenberg-marquardt"
    gradient_norm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    quantity: str = "excess loss"

    def scaled_mean(self, name: str) -> np.ndarray:
        """N E[value] at each N (the y-axis of Fig. 1)."""
        return self.lengths * self.mean(name)

    def scaled_standard_error(self, name: str) -> np.ndarray:
        """Standard error of :meth:`scaled_mean` over datasets."""
        return self.lengths * self.standard_error(name)

    def extrapolated(self, name: str, min_length: int) -> tuple[float, float]:
        """Lim N E[excess] by a fit of N * excess = c + b / N over N >= ``min_length``.

        See :func:`scaled_limit`.

        Returns
        -------
        (estimate, standard_error)
        """
        return scaled_limit(self.lengths, self.values[name], min_length)

    def extrapolated_limit(self, name: str) -> tuple[float, float]:
        """Lim N->inf E[value] by a fit of value = B + v / N over every length of the grid.

        E L(Ĝ_N) = B + v / N + o(1/N), so the intercept B is a fixed linear combination of
        each dataset's curve (at two lengths N_1 < N_2: (N_2 L_2 - N_1 L_1) / (N_2 - N_1)).
        Unlike the mean at the largest N, which is >= B for MS and I by construction, the
        estimate can fall on either side of B, so a check of it can fail both ways.

        Returns
        -------
        (estimate, standard_error)
        """
        if self.lengths.size < 2:
            raise ValueError(f"need at least 2 lengths, have {self.lengths.size}")
        design = np.column_stack([np.ones(self.lengths.size), 1.0 / self.lengths])
        intercepts = self.values[name] @ np.linalg.pinv(design)[0]
        return float(intercepts.mean()), float(intercepts.std(ddof=1) / np.sqrt(intercepts.size))


def scaled_limit(lengths: np.ndarray, values: np.ndarray, min_length: int) -> tuple[float, float]:
    """Lim N E[value] by a fit of N * value = c + b / N over the lengths N >= ``min_length``.

    The intercept c is a fixed linear combination of each dataset's curve, so it is computed
    per dataset and its standard error comes from the spread over independent datasets
    (the correlation between N values of one trajectory is accounted for).

    Parameters
    ----------
    lengths : array of int, shape (G,)
        Dataset lengths N.
    values : array, shape (n_datasets, G)
        One value (an excess loss or cost) per dataset and N.
    min_length : int
        Smallest N used.

    Returns
    -------
    estimate : float
        The intercept c, averaged over datasets.
    standard_error : float
        Its standard error over the datasets.
    """
    lengths = np.asarray(lengths)
    use = lengths >= min_length
    if use.sum() < 3:
        raise ValueError(f"need at least 3 lengths >= {min_length}, have {use.sum()}")
    if not np.all(np.isfinite(values[:, use])):
        raise ValueError("values: some are not finite (an unstable loop or a failed fit)")
    design = np.column_stack([np.ones(use.sum()), 1.0 / lengths[use]])
    weights = np.linalg.pinv(design)[0]
    intercepts = (lengths[use] * values[:, use]) @ weights
    return float(intercepts.mean()), float(intercepts.std(ddof=1) / np.sqrt(intercepts.size))


def residual_loss_from_simulation(
    system: LinearSystem, horizon: int, n_datasets: int, length: int, seed: int
) -> tuple[float, float]:
    """B(MS) at H estimated from simulated autocovariances, with its standard error.

    Each of ``n_datasets`` stationary rollouts of length N gives sample Gram matrices; the
    in-sample residual (1/n) sum_t ||Y_t - Ĝ z_t||^2 of their least-squares fit, i.e.
    tr(S_YY - S_Yz S_zz^{-1} S_zY) / n, estimates min_G L(G) = B(MS) (= B(SS) at H = 1)
    without the closed-form moments. It is biased low by a relative O(d_z / n) (the fitted
    degrees of freedom); the standard error is the spread over rollouts.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H.
    n_datasets : int
        Number of independent rollouts, each started at stationarity.
    length : int
        N, the length of each rollout.
    seed : int
        Seed of ``jax.random.key``.

    Returns
    -------
    mean : float
        The in-sample residual, averaged over rollouts: the estimate of B(MS).
    standard_error : float
        Its standard error over the rollouts.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.misspecified_system(0.5)
    >>> mean, error = ms.residual_loss_from_simulation(system, 2, 5, 50, seed=0)
    >>> bool(0 < mean), bool(0 < error < mean)
    (True, True)
    """
    data = simulate(system, jax.random.key(seed), n_datasets, length, stationary_start=True)
    grams = regression_grams(data.outputs, data.inputs, horizon, np.array([length]))
    residual = np.asarray(empirical_loss(multi_step_predictor(grams), grams))[:, 0]
    return float(residual.mean()), float(residual.std(ddof=1) / np.sqrt(n_datasets))


def length_grid(min_length: int, max_length: int, n_points: int) -> np.ndarray:
    """About ``n_points`` distinct, geometrically spaced integer lengths in [min, max].

    Parameters
    ----------
    min_length, max_length : int
        The smallest and the largest N, 1 <= min_length <= max_length.
    n_points : int
        The points of the geometric grid before rounding (duplicates are dropped).

    Returns
    -------
    numpy.ndarray of int
        The sorted distinct lengths N.
    """
    if not 1 <= min_length <= max_length:
        raise ValueError(f"need 1 <= min_length <= max_length, got {min_length}, {max_length}")
    return np.unique(np.geomspace(min_length, max_length, n_points).round().astype(int))


def chunk_bounds(n_datasets: int, chunk_size: int) -> list[tuple[int, int]]:
    """[(start, stop), ...]: datasets start..stop-1 form one chunk (the last may be shorter).

    Parameters
    ----------
    n_datasets : int
        The number of datasets (at least 1).
    chunk_size : int
        The most datasets of a chunk (at least 1).

    Returns
    -------
    list of (int, int)
        The chunks' bounds, in order.
    """
    if n_datasets < 1 or chunk_size < 1:
        raise ValueError(
            f"need n_datasets >= 1 and chunk_size >= 1, got {n_datasets}, {chunk_size}"
        )
    return [(a, min(a + chunk_size, n_datasets)) for a in range(0, n_datasets, chunk_size)]


def balanced_chunk_size(n_datasets: int, chunk_size: int) -> int:
    """The common size of the fewest equal chunks of at most ``chunk_size`` datasets.

    As many chunks as :func:`chunk_bounds` makes, of equal size (the last one padded up to it):
    400 datasets in chunks of at most 250 are two chunks of 200.

    Parameters
    ----------
    n_datasets : int
        The number of datasets (at least 1).
    chunk_size : int
        The most datasets of a chunk (at least 1).

    Returns
    -------
    int
        The datasets of each chunk.
    """
    n_chunks = len(chunk_bounds(n_datasets, chunk_size))
    return -(-n_datasets // n_chunks)


def over_chunks(
    keys: jax.Array,
    chunk_size: int,
    compute: Callable[[jax.Array], Any],
    desc: str = "Monte Carlo",
    progress: bool = False,
) -> Any:
    """The one chunked Monte Carlo loop: ``compute`` per chunk of keys, joined by dataset.

    ``compute`` maps a chunk of per-dataset keys to a pytree (dicts, tuples, NamedTuples) of
    arrays whose first axis is the dataset; the chunks' leaves are concatenated along it.

    Every chunk has the same number of keys (:func:`balanced_chunk_size`, at most
    ``chunk_size``): the last one is padded with copies of its last key, whose results are
    dropped. So ``compute`` sees one batch shape and compiles its programs once. Each
    dataset's numbers depend only on its own key, so the chunk size bounds memory and changes
    nothing else (to rounding: XLA does not promise bitwise equality across batch shapes).

    Parameters
    ----------
    keys : jax.Array, shape (n_datasets,)
        One key per dataset (:func:`msbook.models.simulation.dataset_keys`).
    chunk_size : int
        The most keys handed to ``compute`` at once.
    compute : callable
        Maps a chunk of keys to a pytree of arrays whose first axis is the dataset.
    desc : str
        The progress bar's label.
    progress : bool
        Show a progress bar over chunks.

    Returns
    -------
    pytree
        The chunks' results joined along the dataset axis, one entry per key.
    """
    n_datasets = keys.shape[0]
    size = balanced_chunk_size(n_datasets, chunk_size)
    parts = []
    for start in tqdm(range(0, n_datasets, size), desc=desc, disable=not progress):
        chunk = keys[start : start + size]
        n_keys = chunk.shape[0]
        if n_keys < size:
            chunk = jnp.concatenate([chunk, jnp.repeat(chunk[-1:], size - n_keys, axis=0)])
        parts.append(jax.tree.map(lambda leaf, n=n_keys: np.asarray(leaf)[:n], compute(chunk)))
    return jax.tree.map(lambda *leaves: np.concatenate(leaves), *parts)


def fit_predictors(
    system: LinearSystem,
    keys: jax.Array,
    lengths: np.ndarray,
    horizon: int,
    intermediate_method: IntermediateMethod = "levenberg-marquardt",
    stationary_start: bool = False,
) -> tuple[dict[str, jax.Array], IntermediateFit]:
    """Simulate one dataset per key and fit SS, I and MS at every N in ``lengths``.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1) to simulate.
    keys : jax.Array, shape (n_keys,)
        One key per dataset.
    lengths : numpy.ndarray of int, shape (G,)
        Dataset lengths N; each dataset is a rollout of length max(lengths).
    horizon : int
        H.
    intermediate_method : {"levenberg-marquardt", "adam"}
        How to fit I.
    stationary_start : bool
        Start each rollout from the stationary distribution instead of x_0 = 0.

    Returns
    -------
    predictors : dict of str to jax.Array
        ``predictors[name]`` has shape (n_keys, G, H d_y, d_y + H d_u), keyed "SS", "I", "MS".
    fit : IntermediateFit
        The intermediate fit (with its convergence flags).
    """
    trajectories = simulate_from_keys(system, keys, int(lengths.max()), stationary_start)
    return fit_from_data(
        trajectories.outputs, trajectories.inputs, lengths, horizon, intermediate_method
    )


class WindowMeans(NamedTuple):
    """The means of each dataset's window y_1..y_N, u_1..u_N, at every N of a grid.

    Parameters
    ----------
    outputs : jax.Array, shape (n_datasets, G, d_y)
        ȳ.
    inputs : jax.Array, shape (n_datasets, G, d_u)
        ū.
    """

    outputs: jax.Array
    inputs: jax.Array

    def stacked(self, horizon: int) -> tuple[jax.Array, jax.Array]:
        """(m_z, m_Y) = ([ȳ; 1_H ⊗ ū], 1_H ⊗ ȳ), in the layout of z_t and Y_t."""
        m_z = jnp.concatenate([self.outputs] + [self.inputs] * horizon, axis=-1)
        return m_z, jnp.concatenate([self.outputs] * horizon, axis=-1)


@partial(jax.jit, static_argnames="horizon")
def centred_grams(
    grams: RegressionGrams,
    outputs: jax.Array,
    inputs: jax.Array,
    horizon: int,
    lengths: jax.Array,
) -> tuple[RegressionGrams, WindowMeans]:
    """The H-step Grams of the windows centred by their own means, from the uncentred ones.

    sum_t (w_t - m_w)(w_t - m_w)^T = S - s m_w^T - m_w s^T + n m_w m_w^T over t = 1..n
    (n = N - H), with s = sum_t w_t and m_w = [ȳ; 1_H ⊗ ū; 1_H ⊗ ȳ] the means over the
    whole window 1..N: both from one prefix sum P(p) = sum_{s <= p} x_s of x = [y; u], an
    entry of offset o summing to P(n + o) - P(o). No re-centring of the data per N.

    Parameters
    ----------
    grams : RegressionGrams
        :func:`msbook.models.grams.regression_grams` of the same data at ``lengths`` (S_YY
        may be absent: it stays so).
    outputs, inputs : jax.Array, shapes (n_datasets, T, d_y) and (n_datasets, T, d_u)
        The datasets.
    horizon : int
        H of ``grams``.
    lengths : jax.Array of int, shape (G,)
        The dataset lengths N of ``grams``.

    Returns
    -------
    grams : RegressionGrams
        The centred Grams (same shapes and counts).
    means : WindowMeans
        The window means.
    """
    d_y = outputs.shape[-1]
    x = jnp.concatenate([outputs, inputs], axis=-1)
    prefix = jnp.pad(jnp.cumsum(x, axis=1), ((0, 0), (1, 0), (0, 0)))  # P(p), p = 0..T

    def window_sum(offset: int) -> jax.Array:
        """sum_{t=1}^{n} x_{t+offset} at every N: shape (n_datasets, G, d_y + d_u)."""
        return prefix[:, lengths - horizon + offset] - prefix[:, offset][:, None]

    means = prefix[:, lengths] / lengths[None, :, None].astype(float)
    window = WindowMeans(means[..., :d_y], means[..., d_y:])
    m_z, m_Y = window.stacked(horizon)
    s_z = jnp.concatenate(
        [window_sum(0)[..., :d_y]] + [window_sum(i)[..., d_y:] for i in range(horizon)], axis=-1
    )
    s_Y = jnp.concatenate([window_sum(k)[..., :d_y] for k in range(1, horizon + 1)], axis=-1)
    count = (lengths - horizon).astype(float)[None, :, None, None]

    def centred(S, s_a, m_a, s_b, m_b):
        outer = lambda p, q: p[..., :, None] * q[..., None, :]  # noqa: E731
        return S - outer(s_a, m_b) - outer(m_a, s_b) + count * outer(m_a, m_b)

    YY = grams.YY
    if YY.shape[-1]:
        YY = centred(YY, s_Y, m_Y, s_Y, m_Y)
    return (
        RegressionGrams(
            centred(grams.zz, s_z, m_z, s_z, m_z),
            centred(grams.Yz, s_Y, m_Y, s_z, m_z),
            YY,
            grams.count,
        ),
        window,
    )


@overload
def fit_from_data(
    outputs: jax.Array,
    inputs: jax.Array,
    lengths: np.ndarray,
    horizon: int,
    intermediate_method: IntermediateMethod = ...,
    padded_horizon: int | None = ...,
    centred: Literal[False] = ...,
) -> tuple[dict[str, jax.Array], IntermediateFit]: ...


@overload
def fit_from_data(
    outputs: jax.Array,
    inputs: jax.Array,
    lengths: np.ndarray,
    horizon: int,
    intermediate_method: IntermediateMethod = ...,
    padded_horizon: int | None = ...,
    *,
    centred: Literal[True],
) -> tuple[dict[str, jax.Array], IntermediateFit, WindowMeans]: ...


def fit_from_data(
    outputs: jax.Array,
    inputs: jax.Array,
    lengths: np.ndarray,
    horizon: int,
    intermediate_method: IntermediateMethod = "levenberg-marquardt",
    padded_horizon: int | None = None,
    centred: bool = False,
) -> (
    tuple[dict[str, jax.Array], IntermediateFit]
    | tuple[dict[str, jax.Array], IntermediateFit, WindowMeans]
):
    """Fit SS, I and MS on the first N samples of each dataset, for every N in ``lengths``.

    Parameters
    ----------
    outputs, inputs : jax.Array, shapes (n_datasets, T, d_y) and (n_datasets, T, d_u)
        The datasets (d_u may be 0).
    lengths : array of int
        Dataset lengths N <= T.
    horizon : int
        H.
    intermediate_method : {"levenberg-marquardt", "adam"}
        How to fit I (initialised at SS).
    padded_horizon : int, optional
        Fit I at the shapes of this longer horizon (see
        :func:`msbook.fit.estimators.intermediate_model`): a sweep over H then compiles the fit
        once.
    centred : bool
        Centre each window y_1..y_N, u_1..u_N by its own means before the fits
        (:func:`centred_grams`): the forecast of such a fit is m_Y + Ĝ (z - m_z).

    Returns
    -------
    predictors : dict of str to jax.Array
        Ĝ of "SS", "I" and "MS", each of shape (n_datasets, G, H d_y, d_y + H d_u).
    fit : IntermediateFit
        The fit of I (its convergence flags and gradient norms).
    means : WindowMeans
        Only with ``centred=True``: the window means m_z, m_Y of each fit.

    Examples
    --------
    Five series of a system with d_y = 2 and d_u = 1, each fitted on its first 20, 30 and 40
    samples at H = 2 (Ĝ of shape (H d_y, d_y + H d_u) = (4, 4)):

    >>> import msbook as ms
    >>> data = ms.simulate(ms.well_specified_system(0.5), ms.random_key(0), 5, 40)
    >>> lengths = np.array([20, 30, 40])
    >>> predictors, fit = ms.fit_from_data(data.outputs, data.inputs, lengths, 2)
    >>> sorted(predictors), predictors["MS"].shape
    (['I', 'MS', 'SS'], (5, 3, 4, 4))
    >>> bool(fit.converged.all())
    True
    """
    single_grams = regression_grams(outputs, inputs, 1, lengths, output_gram=False)
    multi_grams = regression_grams(outputs, inputs, horizon, lengths, output_gram=False)
    means = None
    if centred:
        grid = jnp.asarray(np.asarray(lengths, dtype=int).ravel())
        single_grams, means = centred_grams(single_grams, outputs, inputs, 1, grid)
        multi_grams, _ = centred_grams(multi_grams, outputs, inputs, horizon, grid)
    G_y, G_u = single_step_model(single_grams)
    fit = intermediate_model(
        multi_grams, G_y, G_u, horizon, method=intermediate_method, padded_horizon=padded_horizon
    )
    predictors = {
        "SS": single_step_predictor(single_grams, horizon),
        "I": intermediate_predictor(fit, horizon),
        "MS": multi_step_predictor(multi_grams),
    }
    if means is None:
        return predictors, fit
    return predictors, fit, means


@jax.jit
def _offset_losses(predictor: jax.Array, m_z: jax.Array, m_Y: jax.Array) -> jax.Array:
    """m_w^T Q(Ĝ) m_w = ‖m_Y - Ĝ m_z‖²: what the forecast m_Y + Ĝ (z - m_z) adds to L(Ĝ).

    Exact for a test pair (z, Y) of mean zero independent of the window.

    Parameters
    ----------
    predictor : jax.Array, shape (..., H d_y, d_z)
        Ĝ.
    m_z, m_Y : jax.Array, shapes (..., d_z) and (..., H d_y)
        The window means in the layouts of z and Y (:meth:`WindowMeans.stacked`).

    Returns
    -------
    jax.Array, shape (...)
        ‖m_Y - Ĝ m_z‖².
    """
    offset = m_Y - jnp.einsum("...ij,...j->...i", predictor, m_z)
    return jnp.sum(offset**2, axis=-1)


def chunk_losses(
    system: LinearSystem,
    keys: jax.Array,
    lengths: np.ndarray,
    horizon: int,
    intermediate_method: IntermediateMethod,
    stationary_start: bool,
    mean: str = "known",
) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Scored fits of one chunk of datasets: (values by estimator, converged, gradient norm).

    Parameters
    ----------
    system : LinearSystem
        The system to simulate; it defines the exact loss.
    keys : jax.Array, shape (n_keys,)
        One key per dataset.
    lengths : numpy.ndarray of int, shape (G,)
        Dataset lengths N.
    horizon : int
        H.
    intermediate_method : {"levenberg-marquardt", "adam"}
        How to fit I.
    stationary_start : bool
        Start each rollout from the stationary distribution instead of x_0 = 0.
    mean : {"known", "estimated"}
        As :func:`trajectory_losses`.

    Returns
    -------
    values : dict of str to numpy.ndarray, shape (n_keys, G)
        The scores of "SS", "I" and "MS" (see :func:`loss_curves` for what they are).
    converged, gradient_norm : numpy.ndarray, shape (n_keys, G)
        I's convergence flags and gradient norms.
    """
    trajectories = simulate_from_keys(system, keys, int(lengths.max()), stationary_start)
    return trajectory_losses(system, trajectories, lengths, horizon, intermediate_method, mean)


def trajectory_losses(
    system: LinearSystem,
    trajectories: Trajectories,
    lengths: np.ndarray,
    horizon: int,
    intermediate_method: IntermediateMethod = "levenberg-marquardt",
    mean: str = "known",
) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """:func:`chunk_losses` on given rollouts of ``system`` (each at least max(lengths) long).

    Parameters
    ----------
    system : LinearSystem
        The system that generated ``trajectories``: it defines the exact loss.
    trajectories : Trajectories
        The datasets.
    lengths : array of int
        Dataset lengths N.
    horizon : int
        H.
    intermediate_method : {"levenberg-marquardt", "adam"}
        How to fit I.
    mean : {"known", "estimated"}
        "known": fit the raw windows (the mean is known to be zero). "estimated": centre each
        window by its own means (:func:`fit_from_data` with ``centred=True``) and add the
        exact offset term ‖m_Y - Ĝ m_z‖² (:func:`_offset_losses`) to each value.

    Returns
    -------
    values : dict of str to numpy.ndarray, shape (n, G)
        The scores of "SS", "I" and "MS".
    converged, gradient_norm : numpy.ndarray, shape (n, G)
        I's convergence flags and gradient norms.
    """
    offsets: dict[str, jax.Array] = {}
    if check_mean(mean) == "estimated":
        predictors, fit, means = fit_from_data(
            trajectories.outputs,
            trajectories.inputs,
            lengths,
            horizon,
            intermediate_method,
            centred=True,
        )
        m_z, m_Y = means.stacked(horizon)
        offsets = {name: _offset_losses(G, m_z, m_Y) for name, G in predictors.items()}
    else:
        predictors, fit = fit_from_data(
            trajectories.outputs, trajectories.inputs, lengths, horizon, intermediate_method
        )
    if system.is_well_specified:
        G_star = jnp.asarray(true_predictor(system.A, system.B, horizon))
        sigma_z = jnp.asarray(regressor_covariance(system, horizon))
        score = lambda G: excess_loss(G, G_star, sigma_z)  # noqa: E731
    else:
        grams = population_grams(system, horizon)
        score = lambda G: empirical_loss(G, grams)  # noqa: E731
    values = {name: np.asarray(score(G)) for name, G in predictors.items()}
    for name, offset in offsets.items():
        values[name] = values[name] + np.asarray(offset)
    return values, np.asarray(fit.converged), np.asarray(fit.gradient_norm)


def checked_lengths(
    system: LinearSystem, horizon: int, lengths: np.ndarray, n_datasets: int, chunk_size: int
) -> np.ndarray:
    """The sorted distinct N of ``lengths``, after checking a Monte Carlo's arguments.

    Parameters
    ----------
    system : LinearSystem
        The system to simulate.
    horizon : int
        H.
    lengths : array of int
        Dataset lengths N.
    n_datasets : int
        Number of datasets (at least 2).
    chunk_size : int
        Datasets processed at once (at least 1).

    Returns
    -------
    numpy.ndarray of int
        ``np.unique(lengths)``.

    Raises
    ------
    ValueError
        For a bad H, an N below :func:`minimum_length` (singular Gram matrices), fewer than 2
        datasets or a chunk size below 1.
    """
    check_horizon(horizon)
    lengths = np.unique(np.asarray(lengths, dtype=int))
    if lengths.min() < minimum_length(system, horizon):
        raise ValueError(
            f"lengths: N must be >= {minimum_length(system, horizon)} for H = {horizon} "
            f"(the Gram matrices are singular below), got {lengths.min()}"
        )
    if n_datasets < 2 or chunk_size < 1:
        raise ValueError(
            f"need n_datasets >= 2 and chunk_size >= 1, got {n_datasets}, {chunk_size}"
        )
    return lengths


def loss_curves(
    system: LinearSystem,
    horizon: int,
    lengths: np.ndarray,
    n_datasets: int,
    seed: int,
    intermediate_method: IntermediateMethod = "levenberg-marquardt",
    stationary_start: bool = False,
    chunk_size: int = 250,
    progress: bool = False,
    mean: str = "known",
) -> LossCurves:
    """Monte Carlo losses of SS, I and MS at every N in ``lengths``.

    Parameters
    ----------
    system : LinearSystem
        Any system. Well-specified (C = I, D_v = 0): the values are exact excess losses
        L(Ĝ_N) - L(G*); otherwise exact population losses L(Ĝ_N).
    horizon : int
        H.
    lengths : array of int
        Dataset lengths N; each must be >= :func:`minimum_length`.
    n_datasets : int
        Number of independent datasets (each a rollout of length max(lengths)).
    seed : int
        Seed of ``jax.random.key``; the same seed gives the same numbers.
    intermediate_method : {"levenberg-marquardt", "adam"}
        How to fit I.
    stationary_start : bool
        Start each rollout from the stationary distribution instead of x_0 = 0.
    chunk_size : int
        Datasets processed at once (bounds memory; does not change the numbers).
    progress : bool
        Show a progress bar over chunks.
    mean : {"known", "estimated"}
        Whether each fit centres its window by its own means and the values include the
        forecast's offset term (:func:`trajectory_losses`).

    Returns
    -------
    LossCurves
        The values of SS, I and MS per dataset and N, with I's convergence flags.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.well_specified_system(0.5)
    >>> curves = ms.loss_curves(system, 2, np.array([20, 30, 40]), n_datasets=5, seed=0)
    >>> curves.quantity, curves.values["MS"].shape
    ('excess loss', (5, 3))
    >>> bool(np.all(curves.mean("MS") > 0))
    True
    """
    lengths = checked_lengths(system, horizon, lengths, n_datasets, chunk_size)
    check_mean(mean)
    keys = dataset_keys(jax.random.key(seed), n_datasets)
    values, converged, gradient_norm = over_chunks(
        keys,
        chunk_size,
        lambda chunk: chunk_losses(
            system, chunk, lengths, horizon, intermediate_method, stationary_start, mean
        ),
        desc=f"Monte Carlo H={horizon}",
        progress=progress,
    )
    return LossCurves(
        lengths=lengths,
        values=values,
        converged=converged,
        horizon=horizon,
        seed=seed,
        intermediate_method=intermediate_method,
        gradient_norm=gradient_norm,
        quantity="excess loss" if system.is_well_specified else "loss",
    )


@dataclass
class HorizonCurves(_DatasetAverages):
    """Losses of SS, I and MS at one dataset length N across horizons H (Fig. 6).

    Parameters
    ----------
    horizons : numpy.ndarray, shape (K,)
        The horizons H.
    values : dict of str to numpy.ndarray, shape (n_datasets, K)
        Exact population loss L(Ĝ_N) of each dataset's fit, keyed by "SS", "I", "MS".
    converged : numpy.ndarray of bool, shape (n_datasets, K)
        Whether the fit of I converged.
    length : int
        N.
    seed : int
        The seed of the datasets.
    limits : dict of str to numpy.ndarray, shape (K,)
        N -> infinity losses of "SS", "I", "MS" and the "Bayes" forecast (NaN when the
        system is misspecified).
    """

    horizons: np.ndarray
    values: dict[str, np.ndarray]
    converged: np.ndarray
    length: int
    seed: int
    limits: dict[str, np.ndarray]

    def paired_difference(self, first: str, second: str) -> tuple[np.ndarray, np.ndarray]:
        """Mean and standard error of L(Ĝ^first) - L(Ĝ^second) over the same datasets.

        Pairing removes the dataset-to-dataset variation the two losses share, so the
        ordering is judged far more sharply than by comparing the two bands.
        """
        difference = self.values[first] - self.values[second]
        return difference.mean(axis=0), difference.std(axis=0, ddof=1) / np.sqrt(self.n_datasets)


def horizon_curves(
    system: KoopmanSystem,
    horizons: np.ndarray,
    n_datasets: int,
    length: int,
    seed: int,
    chunk_size: int = 250,
    progress: bool = False,
) -> HorizonCurves:
    """Monte Carlo of Fig. 6: fit SS, I, MS on datasets of length N, score exactly, per H.

    Every dataset is one rollout of eq. (nonlinear) from x_0 = 0 (dataset i uses the i-th
    key of ``jax.random.split(jax.random.key(seed), n_datasets)``); each horizon reuses the
    same datasets, so differences across H and between estimators are paired. Losses are
    exact population losses from the lifted process's stationary moments
    (:func:`msbook.models.moments.population_grams`), not evaluation rollouts.

    Parameters
    ----------
    system : KoopmanSystem
        The nonlinear system and its observation model.
    horizons : array of int
        The horizons H (each >= 1).
    n_datasets : int
        Number of independent datasets (>= 2).
    length : int
        N, the length of every dataset (the paper's 300).
    seed : int
        Seed of ``jax.random.key``.
    chunk_size : int
        Datasets processed at once (bounds memory; does not change the numbers).
    progress : bool
        Show a progress bar over chunks.

    Returns
    -------
    HorizonCurves
        The losses of SS, I and MS per dataset and H, with their N -> infinity limits.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.well_specified_koopman()
    >>> curves = ms.horizon_curves(system, np.array([2]), n_datasets=5, length=40, seed=0)
    >>> curves.values["SS"].shape, sorted(curves.limits)
    ((5, 1), ['Bayes', 'I', 'MS', 'SS'])
    """
    horizons = np.unique(np.asarray(horizons, dtype=int))
    if horizons.size == 0 or horizons.min() < 1:
        raise ValueError(f"horizons must be integers >= 1, got {horizons}")
    if length < system.output_dim + horizons.max() + 2:
        raise ValueError(
            f"N = {length} is too short for H = {horizons.max()} (need N >= "
            f"{system.output_dim + horizons.max() + 2})"
        )
    if n_datasets < 2 or chunk_size < 1:
        raise ValueError(
            f"need n_datasets >= 2 and chunk_size >= 1, got {n_datasets}, {chunk_size}"
        )
    keys = dataset_keys(jax.random.key(seed), n_datasets)
    values, converged = over_chunks(
        keys,
        chunk_size,
        lambda chunk: horizon_chunk(system, chunk, horizons, length),
        desc="Fig. 6",
        progress=progress,
    )
    limits = [limit_losses(system, int(h)) for h in horizons]
    return HorizonCurves(
        horizons=horizons,
        values=values,
        converged=converged,
        length=length,
        seed=seed,
        limits={name: np.array([lim[name] for lim in limits]) for name in limits[0]},
    )


def horizon_chunk(
    system: KoopmanSystem, keys: jax.Array, horizons: np.ndarray, length: int
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """One chunk of :func:`horizon_curves`: (losses by estimator, converged), shape (n_keys, K).

    Parameters
    ----------
    system : KoopmanSystem
        The nonlinear system and its observation model.
    keys : jax.Array, shape (n_keys,)
        One key per dataset.
    horizons : numpy.ndarray of int, shape (K,)
        The horizons H; every H fits I at the shapes of the largest.
    length : int
        N, the length of every dataset.

    Returns
    -------
    values : dict of str to numpy.ndarray, shape (n_keys, K)
        The exact population loss L(Ĝ_N) of "SS", "I" and "MS".
    converged : numpy.ndarray of bool, shape (n_keys, K)
        Whether the fit of I converged.
    """
    data = simulate_koopman(system, keys, length)
    values = {name: np.zeros((keys.shape[0], len(horizons))) for name in ESTIMATORS}
    converged = np.zeros((keys.shape[0], len(horizons)), dtype=bool)
    for column, horizon in enumerate(horizons):
        # every H fits I at the shapes of the largest: one compilation for the whole sweep
        predictors, fit = fit_from_data(
            data.outputs,
            data.inputs,
            np.array([length]),
            int(horizon),
            padded_horizon=int(max(horizons)),
        )
        grams = population_grams(system, int(horizon))
        for name, G in predictors.items():
            values[name][:, column] = np.asarray(empirical_loss(G, grams))[:, 0]
        converged[:, column] = np.asarray(fit.converged)[:, 0]
    return values, converged
