"""The population limits of SS, I and MS on the lifted system of Section VI, and its Bayes forecast.

The system of eq. (nonlinear), its lifting x̃_t = [p_t, q_t, p_t^2, 1], its stationary moments
and its simulation are :mod:`msbook.models.koopman`. Because E[x̃_{t+1} | x̃_t] = Ā x̃_t with
Ā = E A(w), the Bayes H-step forecast of the well-specified system (C = I, s_v = 0) is linear,
[Ā; Ā^2; ...; Ā^H], and each estimator tends to the minimiser of its population criterion on
the lifted process's stationary Gram matrices
(:func:`msbook.models.moments.population_grams`).

The system, its constructors, its moments and its simulator are importable from here for one
release: each name warns with ``DeprecationWarning`` and resolves to :mod:`msbook.models.koopman`
(``population_grams`` to :mod:`msbook.models.moments`).
"""

from __future__ import annotations

import importlib
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from msbook.models import koopman as _lifted
from msbook.models.loss import loss_from_grams
from msbook.models.moments import population_grams as _population_grams
from msbook.theory.limits import population_limits

if TYPE_CHECKING:
    from msbook.models.koopman import KoopmanSystem

__all__ = ["bayes_predictor", "limit_losses"]

_MOVED = {
    **{
        name: "msbook.models.koopman"
        for name in (
            "LIFTED_DIM",
            "NoiseParameter",
            "NOISE_PARAMETERS",
            "KoopmanSystem",
            "well_specified_koopman",
            "misspecified_koopman",
            "mean_dynamics",
            "second_moment_operator",
            "stationary_second_moment",
            "lagged_output_moments",
            "simulate_koopman",
        )
    },
    "population_grams": "msbook.models.moments",
}
"""The public names that :mod:`msbook.models` holds, and the module that holds each."""


def __getattr__(name: str) -> Any:
    """A name of ``_MOVED``, with a ``DeprecationWarning`` naming its module."""
    if name not in _MOVED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module = _MOVED[name]
    warnings.warn(
        f"msbook.theory.koopman.{name} is deprecated: use {module}.{name}",
        DeprecationWarning,
        stacklevel=2,
    )
    return getattr(importlib.import_module(module), name)


def bayes_predictor(system: KoopmanSystem, horizon: int) -> np.ndarray:
    """The well-specified Bayes forecast [Ā; Ā^2; ...; Ā^H] (C = I, s_v = 0).

    Parameters
    ----------
    system : KoopmanSystem
        The system of eq. (nonlinear).
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape (4 H, 4)
        The stacked powers of Ā (:func:`msbook.models.koopman.mean_dynamics`).
    """
    A_bar = _lifted.mean_dynamics(system)
    return np.concatenate([np.linalg.matrix_power(A_bar, h) for h in range(1, horizon + 1)])


def limit_losses(system: KoopmanSystem, horizon: int) -> dict[str, float]:
    """Population (N -> infinity) losses of SS, I and MS, and of the Bayes forecast.

    Each estimator tends to the minimiser of its population criterion: SS to the rolled-out
    population one-step regression, MS to the population H-step regression (the best linear
    predictor from y_t), I to the best rolled-out single-step model (multi-start
    Levenberg-Marquardt, :func:`msbook.theory.limits.rolled_out_minimum`). ``"Bayes"`` is
    E||y_{t+1:t+H} - E[y_{t+1:t+H} | x̃_t]||^2 for the well-specified system (NaN otherwise).

    Parameters
    ----------
    system : KoopmanSystem
        The system of eq. (nonlinear) and its observation model.
    horizon : int
        H >= 1.

    Returns
    -------
    dict of str to float
        The losses L of ``"SS"``, ``"I"``, ``"MS"`` and ``"Bayes"``.
    """
    single, multi = _population_grams(system, 1), _population_grams(system, horizon)
    limits = population_limits(single, multi, horizon)
    losses = limits.losses
    losses["Bayes"] = (
        float(loss_from_grams(bayes_predictor(system, horizon), limits.multi_grams))
        if system.is_well_specified
        else float("nan")
    )
    return losses
