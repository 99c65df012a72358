"""Data of the chapters' "vary a and H" explorers, computed once and drawn by ``plotting``.

Each chapter shows its explorer twice: precomputed on a grid of (a, H) for the static HTML
book (:mod:`msbook.book.static_explorer`), and live under ``ipywidgets`` in Jupyter. Both call the
functions here, which return plain data (closed forms, population limits, or a small Monte
Carlo) and memoize the expensive parts, so that neighbouring grid points and the live
slider's first value reuse what was already computed. The figures are drawn by
``msbook.experiments.plotting.plot_*_explorer`` from these results.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from msbook.experiments.montecarlo import horizon_curves
from msbook.models.koopman import misspecified_koopman, well_specified_koopman
from msbook.models.predictors import ESTIMATORS
from msbook.models.systems import (
    check_horizon,
    misspecified_controlled_system,
    misspecified_system,
    scalar_system,
    well_specified_system,
)
from msbook.theory.advice import reliable_length
from msbook.theory.asymptotics import (
    multi_step_reducible_error,
    reducible_errors_by_horizon,
    single_step_reducible_error,
)
from msbook.theory.control import closed_loop, population_gains
from msbook.theory.finite_sample import finite_sample_constants
from msbook.theory.limits import biases_by_horizon, single_step_spectral_radius

__all__ = [
    "CONTROL_A_VALUES",
    "CONTROL_HORIZONS",
    "ControlExplorer",
    "MisspecifiedExplorer",
    "NonlinearExplorer",
    "RATIO_A_VALUES",
    "SLIDER_MAX_HORIZON",
    "WHICH_LENGTHS",
    "WellSpecifiedExplorer",
    "WhichPredictorExplorer",
    "control_explorer",
    "efficiency_ratio_by_a",
    "misspecified_explorer",
    "nonlinear_explorer",
    "well_specified_explorer",
    "which_predictor_explorer",
]

SLIDER_MAX_HORIZON = 20
"""Largest H of the closed-form explorers (the live sliders' maximum)."""
RATIO_A_VALUES = np.linspace(0.0, 0.98, 50)
"""The a axis of the efficiency-ratio and single-step spectral-radius panels."""
CONTROL_A_VALUES = np.round(np.linspace(0.3, 0.85, 12), 6)
"""The a axis of the control explorer's right panel (steps of 0.05)."""
CONTROL_HORIZONS = (2, 3, 4, 5, 6, 8, 10, 12, 15, 20)
"""The H axis of the control explorer's left panel."""
WHICH_LENGTHS = np.unique(np.geomspace(10, 10_000, 25).round())
"""The N axis of the which-predictor explorer's left panel (10 to 10,000, geometric)."""


def _key(a: float) -> float:
    """A hashable, rounding-free cache key for a grid value."""
    return round(float(a), 9)


def _as_horizon(horizon: float) -> int:
    """A slider's H (an integral float such as 10.0 passes) through ``check_horizon``."""
    if isinstance(horizon, (float, np.floating)) and float(horizon).is_integer():
        horizon = int(horizon)
    return check_horizon(horizon)


def _check(horizon: int, smallest: int = 1) -> int:
    if _as_horizon(horizon) < smallest:
        raise ValueError(f"H must be an integer >= {smallest}, got {horizon!r}")
    if horizon > SLIDER_MAX_HORIZON:
        raise ValueError(f"H must be at most {SLIDER_MAX_HORIZON} in the explorers, got {horizon}")
    return int(horizon)


@dataclass(frozen=True)
class WellSpecifiedExplorer:
    """Closed forms of Section III for the well-specified explorer.

    Parameters
    ----------
    a, horizon : float, int
        The chosen pole and horizon.
    by_horizon : dict of numpy.ndarray
        lim N E[L(Ĝ_N) - L(G*)] of "SS", "I", "MS" for H = 1..horizon (2-D system).
    a_values : numpy.ndarray
        The a axis of the ratio panel.
    ratios : dict of numpy.ndarray
        SS / MS reducible-error ratio at ``horizon`` against ``a_values``, "scalar" and "2-D".
    """

    a: float
    horizon: int
    by_horizon: dict[str, np.ndarray]
    a_values: np.ndarray
    ratios: dict[str, np.ndarray]


@lru_cache(maxsize=256)
def _reducible_by_horizon(a: float) -> dict[str, np.ndarray]:
    return reducible_errors_by_horizon(well_specified_system(a), SLIDER_MAX_HORIZON)


def efficiency_ratio_by_a(a_values: np.ndarray, horizon: int) -> dict[str, np.ndarray]:
    """SS / MS reducible-error ratio against a, for the scalar and the 2-D paper system.

    Parameters
    ----------
    a_values : numpy.ndarray
        The values of a, each with abs(a) < 1.
    horizon : int
        H.

    Returns
    -------
    dict of str to numpy.ndarray
        The ratio against ``a_values``, keyed "scalar" (:func:`scalar_system`) and "2-D"
        (:func:`well_specified_system`).
    """
    ratios: dict[str, list[float]] = {"scalar": [], "2-D": []}
    for a in a_values:
        for label, system in (("scalar", scalar_system(a)), ("2-D", well_specified_system(a))):
            ratio = single_step_reducible_error(system, horizon) / multi_step_reducible_error(
                system, horizon
            )
            ratios[label].append(ratio)
    return {label: np.array(values) for label, values in ratios.items()}


@lru_cache(maxsize=64)
def _ratio_curves(horizon: int) -> dict[str, np.ndarray]:
    return efficiency_ratio_by_a(RATIO_A_VALUES, horizon)


def well_specified_explorer(a: float, horizon: int) -> WellSpecifiedExplorer:
    """The data of the well-specified chapter's explorer at (a, H), 1 <= H <= 20.

    Parameters
    ----------
    a : float
        The entry a of A of :func:`well_specified_system`.
    horizon : int
        H, 1 <= H <= 20 (an integral float from a slider passes).

    Returns
    -------
    WellSpecifiedExplorer
        The reducible errors for H = 1..horizon and the efficiency ratios against a.
    """
    horizon = _check(horizon)
    by_horizon = {name: v[:horizon] for name, v in _reducible_by_horizon(_key(a)).items()}
    return WellSpecifiedExplorer(a, horizon, by_horizon, RATIO_A_VALUES, _ratio_curves(horizon))


@dataclass(frozen=True)
class MisspecifiedExplorer:
    """Population biases of Section IV for the misspecified explorer.

    Parameters
    ----------
    a, horizon : float, int
        The chosen pole and horizon.
    gaps : dict of numpy.ndarray
        B(SS) - B(MS) and B(I) - B(MS) ("SS", "I") for H = 1..horizon.
    a_values : numpy.ndarray
        The a axis of the spectral-radius panel.
    single_step_radius, state_radius : numpy.ndarray
        rho of the population single-step model G_y, and rho(A), against ``a_values``.
    """

    a: float
    horizon: int
    gaps: dict[str, np.ndarray]
    a_values: np.ndarray
    single_step_radius: np.ndarray
    state_radius: np.ndarray


@lru_cache(maxsize=256)
def _biases_by_horizon(a: float) -> dict[str, np.ndarray]:
    return biases_by_horizon(misspecified_system(a), SLIDER_MAX_HORIZON)


@lru_cache(maxsize=1)
def _single_step_radii() -> tuple[np.ndarray, np.ndarray]:
    radii = [single_step_spectral_radius(misspecified_system(a)) for a in RATIO_A_VALUES]
    state_radii = [misspecified_system(a).spectral_radius for a in RATIO_A_VALUES]
    return np.array(radii), np.array(state_radii)


def misspecified_explorer(a: float, horizon: int) -> MisspecifiedExplorer:
    """The data of the misspecified chapter's explorer at (a, H), 1 <= H <= 20.

    Parameters
    ----------
    a : float
        The entry a of A of :func:`misspecified_system`.
    horizon : int
        H, 1 <= H <= 20 (an integral float from a slider passes).

    Returns
    -------
    MisspecifiedExplorer
        The bias gaps for H = 1..horizon and the spectral radii against a.
    """
    horizon = _check(horizon)
    table = _biases_by_horizon(_key(a))
    gaps = {name: (table[name] - table["MS"])[:horizon] for name in ("SS", "I")}
    radii, state_radii = _single_step_radii()
    return MisspecifiedExplorer(a, horizon, gaps, RATIO_A_VALUES, radii, state_radii)


@dataclass(frozen=True)
class ControlExplorer:
    """Closed-loop spectral radii of the population-limit controllers (Section V-B system).

    Parameters
    ----------
    a, horizon : float, int
        The chosen pole and horizon.
    horizons : numpy.ndarray
        The H axis of the left panel (the values of ``CONTROL_HORIZONS`` up to ``horizon``).
    by_horizon : dict of numpy.ndarray
        rho(A + B K C) of "SS", "I", "MS" at ``a`` against ``horizons``.
    a_values : numpy.ndarray
        The a axis of the right panel.
    by_a : dict of numpy.ndarray
        The same at ``horizon`` against ``a_values``.
    """

    a: float
    horizon: int
    horizons: np.ndarray
    by_horizon: dict[str, np.ndarray]
    a_values: np.ndarray
    by_a: dict[str, np.ndarray]


@lru_cache(maxsize=1024)
def _population_spectral_radii(a: float, horizon: int) -> dict[str, float]:
    """rho(A + B K C) of the population-limit controllers of SS, I, MS on the V-B system."""
    system = misspecified_controlled_system(a)
    gains = population_gains(system, horizon)
    return {name: float(closed_loop(system, K).spectral_radius) for name, K in gains.items()}


def control_explorer(a: float, horizon: int) -> ControlExplorer:
    """The data of the control chapter's explorer at (a, H), 2 <= H <= 20.

    Parameters
    ----------
    a : float
        The entry a of A of :func:`misspecified_controlled_system`.
    horizon : int
        H, 2 <= H <= 20 (an integral float from a slider passes).

    Returns
    -------
    ControlExplorer
        rho(A + B K C) against H at ``a`` and against a at ``horizon``.
    """
    horizon = _check(horizon, smallest=2)
    horizons = np.array([h for h in CONTROL_HORIZONS if h <= horizon])
    if horizons[-1] != horizon:
        horizons = np.append(horizons, horizon)
    left = [_population_spectral_radii(_key(a), int(h)) for h in horizons]
    right = [_population_spectral_radii(_key(v), horizon) for v in CONTROL_A_VALUES]
    return ControlExplorer(
        a,
        horizon,
        horizons,
        {name: np.array([r[name] for r in left]) for name in ESTIMATORS},
        CONTROL_A_VALUES,
        {name: np.array([r[name] for r in right]) for name in ESTIMATORS},
    )


@dataclass(frozen=True)
class NonlinearExplorer:
    """Paired loss differences to SS on the Koopman system at one (mu = lambda, H).

    Parameters
    ----------
    mu, horizon, length, n_datasets : float, int, int, int
        The system's pole, the horizon, N and the number of datasets.
    settings : dict
        For "well-specified" and "misspecified": {name: (mean, standard error, N -> infinity
        limit)} of L(Ĝ^name) - L(Ĝ^SS) for name in "I", "MS".
    """

    mu: float
    horizon: int
    length: int
    n_datasets: int
    settings: dict[str, dict[str, tuple[float, float, float]]]


@lru_cache(maxsize=128)
def _nonlinear_differences(mu, horizons, n_datasets, length, seed):
    """{H: settings} of :class:`NonlinearExplorer` for every H of ``horizons``.

    One Monte Carlo per setting over all of them: the same datasets for every H.
    """
    systems = {
        "well-specified": well_specified_koopman(mu),
        "misspecified": misspecified_koopman(mu),
    }
    by_horizon: dict[int, dict] = {int(h): {} for h in horizons}
    for title, system in systems.items():
        curves = horizon_curves(system, list(horizons), n_datasets, length, seed)
        for column, horizon in enumerate(curves.horizons):
            by_horizon[int(horizon)][title] = {}
            for name in ("I", "MS"):
                mean, error = curves.paired_difference(name, "SS")
                limit = curves.limits[name] - curves.limits["SS"]
                by_horizon[int(horizon)][title][name] = (
                    float(mean[column]),
                    float(error[column]),
                    float(limit[column]),
                )
    return by_horizon


def nonlinear_explorer(
    mu: float,
    horizon: int,
    n_datasets: int = 40,
    length: int = 300,
    seed: int = 0,
    sweep: Sequence[int] = (),
) -> NonlinearExplorer:
    """A small Monte Carlo of both Fig. 6 settings at (mu = lambda, H) (memoized).

    Parameters
    ----------
    mu : float
        mu = lambda of both Koopman systems.
    horizon : int
        H (an integral float from a slider passes).
    n_datasets : int
        Number of datasets of each Monte Carlo.
    length : int
        N.
    seed : int
        Seed of the datasets.
    sweep : sequence of int
        Horizons to compute together with H, as a static slider grid does: one Monte Carlo of
        :func:`msbook.experiments.montecarlo.horizon_curves` over all of them (one simulation,
        every fit at the shapes of the largest H). The numbers at H agree with those of an
        empty sweep up to the rounding of the padded fit; a call without a sweep reuses the
        numbers of any earlier call that computed its H.

    Returns
    -------
    NonlinearExplorer
        The paired differences I - SS and MS - SS of both settings and their N -> infinity
        limits.
    """
    horizon = _as_horizon(horizon)
    run = (_key(mu), n_datasets, length, seed)
    if sweep or (*run, horizon) not in _COMPUTED_SETTINGS:
        horizons = tuple(sorted({int(horizon), *(_as_horizon(h) for h in sweep)}))
        by_horizon = _nonlinear_differences(run[0], horizons, *run[1:])
        for h, computed in by_horizon.items():
            _COMPUTED_SETTINGS.setdefault((*run, h), computed)
        settings = by_horizon[horizon]
    else:
        settings = _COMPUTED_SETTINGS[(*run, horizon)]
    return NonlinearExplorer(mu, int(horizon), length, n_datasets, settings)


_COMPUTED_SETTINGS: dict[tuple, dict] = {}
"""Every (mu, n_datasets, N, seed, H) that :func:`nonlinear_explorer` has computed, in a sweep or
alone: a later call for one of them without a sweep (the live slider on a grid point) reuses it."""


@dataclass(frozen=True)
class WhichPredictorExplorer:
    """Finite-N expected losses B(X) + v_X / N of the paper's misspecified system at one a.

    Parameters
    ----------
    a, horizon : float, int
        The chosen pole and horizon.
    lengths : numpy.ndarray
        The N axis (:data:`WHICH_LENGTHS`).
    excess : dict of numpy.ndarray
        E L(Ĝ^X_N) - B(MS) at ``horizon`` against ``lengths``, for X in "SS", "I", "MS".
    horizons : numpy.ndarray
        1, ..., SLIDER_MAX_HORIZON.
    bias, reducible_error : dict of numpy.ndarray
        B(X) and the reducible error v_X against ``horizons``.
    reliable : int
        :func:`msbook.theory.advice.reliable_length` at ``horizon``.
    crossovers : dict of (str, str) to float
        N*(X, Y) at ``horizon``.
    """

    a: float
    horizon: int
    lengths: np.ndarray
    excess: dict[str, np.ndarray]
    horizons: np.ndarray
    bias: dict[str, np.ndarray]
    reducible_error: dict[str, np.ndarray]
    reliable: int
    crossovers: dict[tuple[str, str], float]

    @property
    def variance(self) -> dict[str, np.ndarray]:
        """Deprecated: :attr:`reducible_error`, the reducible error v_X against ``horizons``."""
        warnings.warn(
            "WhichPredictorExplorer.variance is deprecated: use "
            "WhichPredictorExplorer.reducible_error (the reducible error v_X)",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.reducible_error

    def relative_regret(self, length: float) -> dict[str, np.ndarray]:
        """(E L(Ĝ^X_N) - min_Y E L(Ĝ^Y_N)) / min_Y E L(Ĝ^Y_N) in %, against ``horizons``."""
        expected = {n: self.bias[n] + self.reducible_error[n] / length for n in ESTIMATORS}
        best = np.min(np.stack(list(expected.values())), axis=0)
        return {name: 100 * (expected[name] - best) / best for name in ESTIMATORS}


@lru_cache(maxsize=64)
def _which_constants(a: float) -> tuple:
    system = misspecified_system(a)
    rows = [finite_sample_constants(system, h) for h in range(1, SLIDER_MAX_HORIZON + 1)]
    return tuple(rows)


@lru_cache(maxsize=64)
def _reliable(a: float, horizon: int) -> int:
    return reliable_length(misspecified_system(a), horizon)


def which_predictor_explorer(a: float, horizon: int) -> WhichPredictorExplorer:
    """The data of the which-predictor chapter's explorer at (a, H), 1 <= H <= 20.

    Parameters
    ----------
    a : float
        The entry a of A of :func:`misspecified_system`.
    horizon : int
        H, 1 <= H <= 20 (an integral float from a slider passes).

    Returns
    -------
    WhichPredictorExplorer
        B(X) + v_X / N - B(MS) against N at ``horizon``, and B(X) and the reducible error v_X
        against H.
    """
    horizon = _check(horizon)
    rows = _which_constants(_key(a))
    chosen = rows[horizon - 1]
    expected = chosen.expected_loss(WHICH_LENGTHS)
    excess = {name: expected[name] - chosen.bias["MS"] for name in ESTIMATORS}
    return WhichPredictorExplorer(
        a,
        horizon,
        WHICH_LENGTHS,
        excess,
        np.arange(1, SLIDER_MAX_HORIZON + 1),
        {name: np.array([row.bias[name] for row in rows]) for name in ESTIMATORS},
        {name: np.array([row.reducible_error[name] for row in rows]) for name in ESTIMATORS},
        _reliable(_key(a), horizon),
        chosen.crossovers(),
    )
