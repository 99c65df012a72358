"""One predictor's lead over another at a few short lengths: the Monte Carlo against B + v/N.

Below the reliable length (:func:`msbook.theory.advice.reliable_length`) the 1/N expansion
E L(Ĝ^X_N) = B(X) + v_X / N can put two predictors in the wrong order. :func:`paired_lead`
measures E[L(Ĝ^X_N) - L(Ĝ^Y_N)] at a few lengths N by a Monte Carlo of paired differences on
the same datasets (:func:`msbook.experiments.finite_n_checks.monte_carlo_excess_curves`: one
rollout per dataset, each loss less its control variate) and sets it beside the expansion's
B(X) - B(Y) + (v_X - v_Y) / N.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from msbook.experiments.finite_n_checks import monte_carlo_excess_curves
from msbook.experiments.montecarlo import mean_and_standard_error
from msbook.models.systems import LinearSystem
from msbook.theory.advice import reliable_length
from msbook.theory.finite_sample import finite_sample_constants

__all__ = ["PairedLead", "paired_lead"]


class PairedLead(NamedTuple):
    """E[L(Ĝ^X_N) - L(Ĝ^Y_N)] at each length: the Monte Carlo's and the expansion's.

    Parameters
    ----------
    lengths : numpy.ndarray
        The lengths N, shape (G,).
    monte_carlo, standard_error : numpy.ndarray
        The Monte Carlo mean of the paired differences and its standard error, shape (G,):
        positive where Y is ahead (has the smaller loss).
    theory : numpy.ndarray
        B(X) - B(Y) + (v_X - v_Y) / N, shape (G,).
    reliable_length : int
        The length from which the expansion is taken as reliable at this horizon.
    """

    lengths: np.ndarray
    monte_carlo: np.ndarray
    standard_error: np.ndarray
    theory: np.ndarray
    reliable_length: int


def paired_lead(
    system: LinearSystem,
    horizon: int,
    lengths: np.ndarray,
    n_datasets: int,
    seed: int,
    pair: tuple[str, str] = ("SS", "I"),
    chunk_size: int = 1000,
) -> PairedLead:
    """Y's lead over X, E[L(Ĝ^X_N) - L(Ĝ^Y_N)], by Monte Carlo and by the 1/N expansion.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1); the rollouts start at x_0 = 0 and the mean is known.
    horizon : int
        H.
    lengths : numpy.ndarray
        The dataset lengths N, increasing.
    n_datasets : int
        Number of simulated rollouts.
    seed : int
        Seed of ``jax.random.key`` (as in
        :func:`~msbook.experiments.finite_n_checks.monte_carlo_excess_curves`).
    pair : tuple of str
        (X, Y), two of "SS", "I" and "MS".
    chunk_size : int
        Datasets per compiled call.

    Returns
    -------
    PairedLead
        The two leads at each N and the reliable length.

    Examples
    --------
    I's lead over SS on five datasets of the well-specified a = 0.5 at H = 2 and N = 20, 30,
    40: both biases vanish and v_SS < v_I, so the expansion has SS ahead (a negative lead).

    >>> import msbook as ms
    >>> system = ms.well_specified_system(0.5)
    >>> lead = ms.paired_lead(system, 2, np.array([20, 30, 40]), 5, seed=0)
    >>> lead.monte_carlo.shape, lead.standard_error.shape, bool(np.all(lead.theory < 0))
    ((3,), (3,), True)
    >>> lead.reliable_length
    260
    """
    first, second = pair
    constants = finite_sample_constants(system, horizon)
    curves = monte_carlo_excess_curves(
        system, horizon, lengths, n_datasets, seed, constants=constants, chunk_size=chunk_size
    )
    mean, standard_error = mean_and_standard_error(curves.paired_difference(first, second))
    expected = [constants.expected_loss(n) for n in lengths]
    theory = np.array([losses[first] - losses[second] for losses in expected])
    return PairedLead(
        np.asarray(lengths),
        np.asarray(mean),
        np.asarray(standard_error),
        theory,
        reliable_length(system, horizon),
    )
