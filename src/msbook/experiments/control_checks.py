"""Monte Carlo of the closed loops of the SS, I and MS controllers (Section V).

The closed-loop results of K(Ĝ_N) over datasets and N (:class:`ControlCurves`, the data of
Figs. 4 and 5), and the Monte Carlo constants lim N E[J(K(Ĝ_N)) - J(K(G*))] that check
:func:`msbook.theory.control_asymptotics.second_order_constants`.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import numpy as np

from msbook.experiments.montecarlo import (
    fit_predictors,
    mean_and_standard_error,
    over_chunks,
    scaled_limit,
)
from msbook.models.predictors import ESTIMATORS
from msbook.models.rollout import true_predictor
from msbook.models.simulation import dataset_keys
from msbook.models.systems import LinearSystem, well_specified_system
from msbook.theory.control import (
    CLIP_LEVEL,
    ClosedLoop,
    closed_loop,
    feedback_gain,
    rolled_out_feedback_gain,
)
from msbook.theory.control_asymptotics import second_order_constants

__all__ = [
    "ControlCurves",
    "constants_against_theory",
    "control_chunk",
    "control_curves",
    "monte_carlo_constants",
    "wilson_interval",
]


@dataclass
class ControlCurves:
    """Closed-loop results of the MPC controllers of SS, I and MS on a grid of N.

    Parameters
    ----------
    lengths : numpy.ndarray, shape (G,)
        Dataset lengths N.
    spectral_radius, cost, clipped_cost : dict of str to numpy.ndarray, shape (n_datasets, G)
        rho(A + B K C), J (inf if unstable) and J̃, keyed by "SS", "I", "MS".
    converged : numpy.ndarray of bool, shape (n_datasets, G)
        Whether the fit of I converged.
    horizon : int
        H of the predictors behind the gains.
    seed : int
        The seed of the datasets.
    """

    lengths: np.ndarray
    spectral_radius: dict[str, np.ndarray]
    cost: dict[str, np.ndarray]
    clipped_cost: dict[str, np.ndarray]
    converged: np.ndarray
    horizon: int
    seed: int

    @property
    def stabilizing(self) -> dict[str, np.ndarray]:
        """Whether each controller stabilises the true system (rho < 1)."""
        return {name: radius < 1 for name, radius in self.spectral_radius.items()}

    def band(self, field: str, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Mean over datasets of ``field`` and its standard error, per N.

        ``field`` is "spectral_radius" or "clipped_cost" (the bands of Figs. 4 and 5).
        """
        return mean_and_standard_error(getattr(self, field)[name])

    def stabilising_fraction(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Share of datasets whose controller has rho < 1, per N, with a 95 % interval.

        The interval is Wilson's score interval (scipy.stats.binomtest).

        Returns
        -------
        (fraction, low, high)
        """
        stable = self.stabilizing[name]
        low, high = wilson_interval(stable.sum(axis=0), stable.shape[0])
        return stable.mean(axis=0), low, high


def wilson_interval(
    successes: np.ndarray, trials: int, confidence: float = 0.95
) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score intervals for binomial proportions k / n, k in ``successes``.

    Parameters
    ----------
    successes : numpy.ndarray
        The counts k.
    trials : int
        n.
    confidence : float
        The intervals' coverage (0.95; 0.9973 for the 3-SE bound of a claim).

    Returns
    -------
    low, high : numpy.ndarray
        The bounds, one per count.

    Examples
    --------
    >>> import msbook as ms
    >>> low, high = ms.wilson_interval(np.array([3, 10]), 10)
    >>> np.round(low, 4), np.round(high, 4)
    (array([0.1078, 0.7225]), array([0.6032, 1.    ]))
    """
    from scipy.stats import binomtest  # here, not at import: scipy.stats is slow to import

    bounds = [
        binomtest(int(k), trials).proportion_ci(confidence, method="wilson") for k in successes
    ]
    return np.array([b.low for b in bounds]), np.array([b.high for b in bounds])


def control_curves(
    system: LinearSystem,
    horizon: int,
    lengths: np.ndarray,
    n_datasets: int,
    seed: int,
    chunk_size: int = 100,
    clip_level: float = CLIP_LEVEL,
    progress: bool = False,
) -> ControlCurves:
    """Monte Carlo of the closed loops of K(Ĝ^SS_N), K(Ĝ^I_N) and K(Ĝ^MS_N) against N.

    The predictors come from the same prefix-sum engine as
    :func:`msbook.experiments.montecarlo.loss_curves` (same seeds, same datasets); each gain is
    scored exactly by :func:`closed_loop`.

    Parameters
    ----------
    system : LinearSystem
        The true system of eq. (1), with inputs (d_u >= 1).
    horizon : int
        H.
    lengths : numpy.ndarray of int
        The dataset lengths N (sorted and deduplicated).
    n_datasets : int
        Number of independent datasets.
    seed : int
        Seed of ``jax.random.key``; dataset i is the same at every ``chunk_size``.
    chunk_size : int
        Datasets fitted at once.
    clip_level : float
        M of the clipped cost J̃.
    progress : bool
        Whether to show a progress bar.

    Returns
    -------
    ControlCurves
        rho(A + B K C), J and J̃ of each estimator's gain, per dataset and N.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.well_specified_system(0.5)
    >>> curves = ms.control_curves(system, 2, np.array([20, 30, 40]), n_datasets=5, seed=0)
    >>> curves.cost["MS"].shape, bool(curves.stabilizing["MS"].all())
    ((5, 3), True)
    """
    if system.input_dim == 0:
        raise ValueError("B: the control chapter needs a system with inputs")
    lengths = np.unique(np.asarray(lengths, dtype=int))
    keys = dataset_keys(jax.random.key(seed), n_datasets)
    loops, converged = over_chunks(
        keys,
        chunk_size,
        lambda chunk: control_chunk(system, chunk, lengths, horizon, clip_level),
        desc="control",
        progress=progress,
    )
    gather = lambda field: {name: getattr(loops[name], field) for name in ESTIMATORS}  # noqa: E731
    return ControlCurves(
        lengths=lengths,
        spectral_radius=gather("spectral_radius"),
        cost=gather("cost"),
        clipped_cost=gather("clipped_cost"),
        converged=converged,
        horizon=horizon,
        seed=seed,
    )


def control_chunk(
    system: LinearSystem,
    keys: jax.Array,
    lengths: np.ndarray,
    horizon: int,
    clip_level: float = CLIP_LEVEL,
) -> tuple[dict[str, ClosedLoop], np.ndarray]:
    """One chunk of :func:`control_curves`: the closed loops by estimator, and converged.

    Parameters
    ----------
    system : LinearSystem
        The true system, with inputs.
    keys : jax.Array, shape (n_keys,)
        One key per dataset.
    lengths : numpy.ndarray of int, shape (G,)
        The dataset lengths N.
    horizon : int
        H.
    clip_level : float
        M of the clipped cost J̃.

    Returns
    -------
    loops : dict of str to ClosedLoop
        The closed loop of each estimator's gain, keyed "SS", "I", "MS"; every array of shape
        (n_keys, G).
    converged : numpy.ndarray of bool, shape (n_keys, G)
        Whether the fit of I converged.
    """
    predictors, fit = fit_predictors(system, keys, lengths, horizon)
    d_y, d_u = system.output_dim, system.input_dim
    gains = {
        # SS and I are rolled-out models: their first block row is (G_y, G_u) exactly
        name: rolled_out_feedback_gain(G[..., :d_y, :d_y], G[..., :d_y, d_y : d_y + d_u], horizon)
        for name, G in predictors.items()
        if name != "MS"
    }
    gains["MS"] = feedback_gain(predictors["MS"], d_y, d_u)
    loops = {name: closed_loop(system, gains[name], clip_level) for name in predictors}
    return loops, np.asarray(fit.converged)


def monte_carlo_constants(
    curves: ControlCurves, system: LinearSystem, min_length: int
) -> dict[str, tuple[float, float]]:
    """Lim N E[J(K(Ĝ_N)) - J(K(G*))] from a Monte Carlo, with its standard error, per X.

    Each dataset's N (J(K(Ĝ_N)) - J(K(G*))) over N >= ``min_length`` is fitted by c + b / N
    (:func:`msbook.experiments.montecarlo.scaled_limit`); the unclipped cost is used, so every loop
    at those N must be stabilising (a ValueError says so otherwise).

    Parameters
    ----------
    curves : ControlCurves
        The Monte Carlo of :func:`control_curves` on ``system``.
    system : LinearSystem
        The true system, fully observed (C = I, D_v = 0) with inputs.
    min_length : int
        The smallest N of the fit.

    Returns
    -------
    dict of str to (float, float)
        The constant and its standard error, keyed "SS", "I" and "MS".

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.well_specified_system(0.5)
    >>> curves = ms.control_curves(system, 2, np.array([20, 30, 40]), n_datasets=5, seed=0)
    >>> constants = ms.monte_carlo_constants(curves, system, min_length=20)
    >>> sorted(constants), all(error > 0 for _, error in constants.values())
    (['I', 'MS', 'SS'], True)
    """
    G_star = true_predictor(system.A, system.B, curves.horizon)
    K_star = np.asarray(feedback_gain(G_star, system.state_dim, system.input_dim))
    reference = float(closed_loop(system, K_star).cost)
    return {
        name: scaled_limit(curves.lengths, curves.cost[name] - reference, min_length)
        for name in ESTIMATORS
    }


def constants_against_theory(summary: dict) -> dict[tuple[str, str], tuple[float, float]]:
    """A ``control_constants`` run's c_X against this code's, per (a, X).

    Parameters
    ----------
    summary : dict
        The summary of ``msbook reproduce control_constants``: its ``config`` (H) and, per a
        and estimator, the Monte Carlo constant with its standard error.

    Returns
    -------
    dict of (str, str) to (float, float)
        abs(Monte Carlo - c_X) in standard errors, and the standard error relative to c_X, with
        c_X from :func:`msbook.theory.control_asymptotics.second_order_constants` of the
        well-specified system at that a.

    Examples
    --------
    A hand-made summary of one system (a = 0.5) at H = 2, c_SS = 2.4883:

    >>> import msbook as ms
    >>> summary = {
    ...     "config": {"H": 2},
    ...     "constants": {"0.5": {"SS": {"monte_carlo": 2.6, "standard_error": 0.1}}},
    ... }
    >>> z, relative = ms.constants_against_theory(summary)[("0.5", "SS")]
    >>> round(z, 2), round(relative, 4)
    (1.12, 0.0402)
    """
    result = {}
    for a, entries in summary["constants"].items():
        theory = second_order_constants(well_specified_system(float(a)), summary["config"]["H"])
        for name, entry in entries.items():
            error = entry["standard_error"]
            result[(a, name)] = (
                abs(entry["monte_carlo"] - theory[name]) / error,
                error / theory[name],
            )
    return result
