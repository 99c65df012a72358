"""Checks of Section III beyond the loss curves: L(G) by rollouts, Adam's fits, Prop. III.4.

The well-specified chapter checks its closed forms against the Monte Carlo of the loss curves
(:mod:`msbook.experiments.montecarlo`) and, with the functions here, three more ways:

* :func:`loss_by_rollouts`: the population loss L(G) of a fixed predictor, measured as its
  mean squared H-step error on long stationary rollouts;
* :func:`adam_gap`: the paper fits I with Adam at a fixed step, which hovers around the
  minimiser of the multi-step loss instead of converging to it; the book fits it by
  Levenberg-Marquardt, exact to rounding. The gap abs(N excess(Adam) - N excess(LM)) between the
  two on the same datasets is set beside the standard error of N excess itself, the Monte
  Carlo error of the curves that Fig. 1 plots;
* :func:`ordering_on_random_systems`: Prop. III.4 (SS <= I <= MS) is a statement about every
  fully observed system, so its reducible errors are computed on systems drawn by
  :func:`random_fully_observed_system` (the test suite draws them with ``hypothesis``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from msbook.experiments.montecarlo import mean_and_standard_error
from msbook.fit.estimators import intermediate_model, intermediate_predictor, single_step_model
from msbook.models.grams import regression_grams
from msbook.models.loss import empirical_loss, excess_loss
from msbook.models.moments import regressor_covariance
from msbook.models.rollout import true_predictor
from msbook.models.simulation import simulate
from msbook.models.systems import LinearSystem
from msbook.theory.asymptotics import reducible_errors

__all__ = [
    "METHODS",
    "AdamGap",
    "adam_gap",
    "loss_by_rollouts",
    "ordering_on_random_systems",
    "random_fully_observed_system",
]

METHODS = ("levenberg-marquardt", "adam")
"""The two fits of I that :func:`adam_gap` compares, the exact one first."""


def loss_by_rollouts(
    system: LinearSystem, G: np.ndarray, horizon: int, key: jax.Array, n_datasets: int, length: int
) -> tuple[float, float]:
    """The mean squared H-step error of the predictor G on stationary rollouts, with its SE.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1).
    G : numpy.ndarray
        An H-step predictor, acting on z_t = [y_t; u_t; ...; u_{t+H-1}].
    horizon : int
        H.
    key : jax.Array
        The key of the rollouts (``msbook.random_key(seed)``).
    n_datasets, length : int
        The number of rollouts, each started at stationarity, and the length of each.

    Returns
    -------
    (mean, standard_error)
        The mean over rollouts of each rollout's mean squared error, an estimate of L(G).

    Examples
    --------
    The population limit of MS on the partially observed system of Section IV-B at H = 2,
    on five rollouts of 50 samples: an estimate of its loss B(MS).

    >>> import msbook as ms
    >>> system = ms.misspecified_system(0.5)
    >>> G = ms.system_limits(system, 2).multi_step
    >>> mean, error = ms.loss_by_rollouts(system, G, 2, ms.random_key(0), 5, 50)
    >>> bool(0 < error < mean)
    True
    """
    rollouts = simulate(system, key, n_datasets=n_datasets, length=length, stationary_start=True)
    grams = regression_grams(rollouts.outputs, rollouts.inputs, horizon, np.array([length]))
    return mean_and_standard_error(np.asarray(empirical_loss(G, grams))[:, 0])


class AdamGap(NamedTuple):
    """Adam's fits of I against Levenberg-Marquardt's on the same datasets, at each N.

    Parameters
    ----------
    lengths : numpy.ndarray
        The lengths N, shape (G,).
    converged, median_gradient_norm : dict of str to float
        Per method of :data:`METHODS`: the share of fits that met the gradient tolerance, and
        the median gradient norm of the fits.
    gap, gap_standard_error : numpy.ndarray
        The mean over datasets of abs(N excess(Adam) - N excess(LM)) and its standard error,
        shape (G,).
    scaled_excess, scaled_excess_standard_error : numpy.ndarray
        The mean over datasets of N excess(LM) and its standard error, shape (G,).
    """

    lengths: np.ndarray
    converged: dict[str, float]
    median_gradient_norm: dict[str, float]
    gap: np.ndarray
    gap_standard_error: np.ndarray
    scaled_excess: np.ndarray
    scaled_excess_standard_error: np.ndarray


def adam_gap(
    system: LinearSystem,
    horizon: int,
    lengths: np.ndarray,
    n_datasets: int,
    key: jax.Array,
    adam_steps: int | None = None,
) -> AdamGap:
    """Fit I by Levenberg-Marquardt and by Adam on the same datasets and compare the two.

    Parameters
    ----------
    system : LinearSystem
        A well-specified system (C = I, D_v = 0): the excess loss is measured against G*.
    horizon : int
        H.
    lengths : numpy.ndarray
        The lengths N, increasing; each dataset is one rollout of length max(lengths) from
        x_0 = 0, fitted on its first N samples.
    n_datasets : int
        Number of rollouts.
    key : jax.Array
        The key of the rollouts (``msbook.random_key(seed)``).
    adam_steps : int, optional
        Adam's steps (by default those of :func:`msbook.fit.estimators.intermediate_model`).

    Returns
    -------
    AdamGap
        The convergence of each fit, and at each N the gap with its standard error beside the
        scaled excess loss with its own.

    Examples
    --------
    Five datasets of a = 0.5 at H = 2, fitted on their first 20, 30 and 40 samples, Adam
    stopped after 50 steps:

    >>> import msbook as ms
    >>> system = ms.well_specified_system(0.5)
    >>> lengths = np.array([20, 30, 40])
    >>> gap = ms.adam_gap(system, 2, lengths, 5, ms.random_key(0), adam_steps=50)
    >>> list(gap.converged), gap.gap.shape, bool(np.all(gap.gap >= 0))
    (['levenberg-marquardt', 'adam'], (3,), True)
    """
    lengths = np.asarray(lengths)
    data = simulate(system, key, n_datasets=n_datasets, length=int(lengths.max()))
    # the fits need no S_YY: without it they are the compiled programs of fit_from_data
    single = regression_grams(data.outputs, data.inputs, 1, lengths, output_gram=False)
    multi = regression_grams(data.outputs, data.inputs, horizon, lengths, output_gram=False)
    G_y0, G_u0 = single_step_model(single)
    G_star = true_predictor(system.A, system.B, horizon)
    sigma_z = regressor_covariance(system, horizon)
    fits = {
        METHODS[0]: intermediate_model(multi, G_y0, G_u0, horizon),
        METHODS[1]: intermediate_model(
            multi, G_y0, G_u0, horizon, method="adam", max_steps=adam_steps
        ),
    }
    scaled = {
        method: lengths
        * np.asarray(excess_loss(intermediate_predictor(fit, horizon), G_star, sigma_z))
        for method, fit in fits.items()
    }
    exact = scaled[METHODS[0]]
    gap, gap_error = mean_and_standard_error(np.abs(scaled[METHODS[1]] - exact))
    level, level_error = mean_and_standard_error(exact)
    return AdamGap(
        lengths,
        {method: float(np.mean(fit.converged)) for method, fit in fits.items()},
        {method: float(np.median(fit.gradient_norm)) for method, fit in fits.items()},
        np.asarray(gap),
        np.asarray(gap_error),
        np.asarray(level),
        np.asarray(level_error),
    )


def random_fully_observed_system(rng: np.random.Generator) -> LinearSystem:
    """A random stable system with C = I and D_v = 0, drawn again until it is valid.

    d_x in {1, 2, 3} states, d_u in {0, 1, 2} inputs and d_w in {1, 2, 3} noises; A Gaussian,
    scaled to a spectral radius uniform on [0.05, 0.97]; B and B_w Gaussian. A draw that
    :class:`~msbook.models.systems.LinearSystem` refuses (not controllable) is replaced by the
    next one from the same generator.

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator drawn from (``msbook.random_generator(seed)``).

    Returns
    -------
    LinearSystem
        The fully observed system (y_t = x_t).

    Examples
    --------
    >>> import msbook as ms
    >>> system = random_fully_observed_system(ms.random_generator(4))
    >>> bool(system.is_well_specified), bool(np.max(np.abs(np.linalg.eigvals(system.A))) < 1)
    (True, True)
    """
    while True:
        d_x, d_u, d_w = int(rng.integers(1, 4)), int(rng.integers(0, 3)), int(rng.integers(1, 4))
        A = rng.standard_normal((d_x, d_x))
        A *= rng.uniform(0.05, 0.97) / np.max(np.abs(np.linalg.eigvals(A)))
        B, Bw = rng.standard_normal((d_x, d_u)), rng.standard_normal((d_x, d_w))
        try:
            return LinearSystem(A=A, B=B, Bw=Bw, C=np.eye(d_x), Dv=np.zeros((d_x, d_x)))
        except ValueError:
            continue


def ordering_on_random_systems(
    rng: np.random.Generator, n_systems: int, max_horizon: int = 7
) -> list[dict[str, float]]:
    """The reducible errors v_X of random fully observed systems, each at a random horizon.

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator of the systems (:func:`random_fully_observed_system`) and of each
        system's horizon, drawn after it.
    n_systems : int
        How many systems.
    max_horizon : int
        Each horizon is uniform on 1, ..., max_horizon.

    Returns
    -------
    list of dict of str to float
        :func:`msbook.theory.asymptotics.reducible_errors` of each system: SS <= I <= MS by
        Prop. III.4.

    Examples
    --------
    >>> import msbook as ms
    >>> rows = ms.ordering_on_random_systems(ms.random_generator(4), n_systems=3)
    >>> slack = 1 + 1e-9  # I is an optimiser's minimum: equal to rounding where H = 1
    >>> len(rows), all(v["SS"] <= v["I"] * slack and v["I"] <= v["MS"] * slack for v in rows)
    (3, True)
    """
    rows = []
    for _ in range(n_systems):
        system = random_fully_observed_system(rng)
        rows.append(reducible_errors(system, int(rng.integers(1, max_horizon + 1))))
    return rows
