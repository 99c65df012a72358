"""The paper's figures as plain functions of their configuration.

Each figure of ``msbook reproduce`` is a JSON-serialisable configuration
(:func:`figure_config`, from :mod:`msbook.experiments.figure_settings`) and three functions of it:

* :func:`chunk_arrays` ``(config, keys)``: the Monte Carlo of one chunk of datasets, as flat
  arrays keyed by ``"a=0.5/SS/cost"``-style paths (what the chunk store saves), built by
  :func:`flatten` from the typed results (``LossCurves`` values, ``ClosedLoop``,
  ``HorizonCurves`` values) and read back by :func:`unflatten`;
* :func:`closed_form_arrays` ``(config)``: the arrays of a figure without datasets (Fig. 3);
* :func:`finish` ``(config, arrays)``: the typed curves, the summary and a function that draws
  the matplotlib figure.

The runner (:mod:`msbook.run.reproduce`) chunks, stores and resumes; it knows no figure.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from functools import partial
from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import numpy as np

from msbook.experiments import control_checks, finite_n_checks, plotting
from msbook.experiments.control_checks import ControlCurves, control_chunk
from msbook.experiments.figure_settings import (
    FIGURE_SETTINGS,
    FINITE_N_MAX_LENGTH,
    NOISY_SENSOR,
    PAPER_MAX_LENGTH,
)
from msbook.experiments.montecarlo import (
    HorizonCurves,
    LossCurves,
    chunk_losses,
    horizon_chunk,
    length_grid,
    mean_and_standard_error,
)
from msbook.experiments.plotting import CrossoverPanel
from msbook.models.koopman import KoopmanSystem, misspecified_koopman, well_specified_koopman
from msbook.models.predictors import ESTIMATORS
from msbook.models.systems import (
    LinearSystem,
    example_system,
    minimum_length,
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.theory import advice, control_asymptotics, finite_sample, koopman, limits
from msbook.theory.advice import PAIRS
from msbook.theory.control import ClosedLoop, closed_loop, lqr, population_gains
from msbook.theory.limits import system_limits

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "FINITE_N_DEPRECATED_KEYS",
    "ReliableLengthCalibration",
    "chunk_arrays",
    "closed_form_arrays",
    "figure_config",
    "finish",
    "finite_n_panels",
    "finite_n_systems",
    "flatten",
    "reliable_length_calibration",
    "summary_arrays",
    "unflatten",
]

_CLOSED_LOOP_FIELDS = ("spectral_radius", "cost", "clipped_cost")


def flatten(prefix: str, tree: Any) -> dict[str, np.ndarray]:
    """Typed results (dicts and NamedTuples of arrays) as flat arrays keyed by their path.

    ``flatten("a=0.5", {"SS": ClosedLoop(...)})`` gives ``"a=0.5/SS/spectral_radius"`` etc.

    Parameters
    ----------
    prefix : str
        The path of ``tree`` ("" for none).
    tree : dict, NamedTuple or array_like
        The results: dicts and NamedTuples nest, anything else is a leaf.

    Returns
    -------
    dict of str to numpy.ndarray
        Each leaf as an array, keyed by its path ("/"-separated).
    """
    items: Iterable[tuple[Any, Any]]
    if isinstance(tree, dict):
        items = tree.items()
    elif hasattr(tree, "_fields"):
        items = ((name, getattr(tree, name)) for name in tree._fields)
    else:
        return {prefix: np.asarray(tree)}
    flat: dict[str, np.ndarray] = {}
    for key, value in items:
        flat.update(flatten(f"{prefix}/{key}" if prefix else str(key), value))
    return flat


def unflatten(arrays: dict[str, np.ndarray], prefix: str, names=ESTIMATORS) -> dict:
    """``{name: arrays[prefix/name]}`` for each estimator name (the inverse of one level).

    Parameters
    ----------
    arrays : dict of str to numpy.ndarray
        Flat arrays, as :func:`flatten` gives them.
    prefix : str
        The path above the names.
    names : sequence of str
        The names under ``prefix`` (by default "SS", "I", "MS").

    Returns
    -------
    dict of str to numpy.ndarray
        The arrays of ``prefix``, keyed by name.
    """
    return {name: arrays[f"{prefix}/{name}"] for name in names}


def _sweep_system(figure: str):
    """The system family a of a sweep figure."""
    return {
        "fig1": well_specified_system,
        "fig2": misspecified_system,
        "fig4": well_specified_system,
        "fig5": misspecified_controlled_system,
        "control_constants": well_specified_system,
    }[figure]


def figure_config(
    figure: str, scale: str, seed: int, every_integer: bool = False, datasets: int | None = None
) -> dict[str, Any]:
    """The configuration of ``figure`` at ``scale`` (what the chunk store's hash covers).

    Parameters
    ----------
    figure : str
        A key of :data:`msbook.experiments.figure_settings.FIGURE_SETTINGS`.
    scale : str
        "chapter", "reduced" or "paper".
    seed : int
        The seed of the datasets.
    every_integer : bool
        At paper scale, every integer N instead of the geometric grid.
    datasets : int, optional
        The number of datasets (default: the setting's at ``scale``).

    Returns
    -------
    dict
        JSON-serialisable: the figure, scale and seed, and its a, H, N grid and datasets.
    """
    setting = FIGURE_SETTINGS[figure]
    if figure == "fig3":
        return {"figure": "fig3", "scale": scale, "seed": seed, "max_H": setting.horizon}
    n_datasets = datasets or setting.datasets[scale]
    if figure == "fig6":
        misspecified = misspecified_koopman()
        return {
            "figure": "fig6",
            "scale": scale,
            "seed": seed,
            "H": setting.horizons(scale).tolist(),
            "N": setting.min_length,
            "n_datasets": n_datasets,
            "mu": setting.parameters[0],
            "sigma_w": 0.1,
            "sigma_v": 0.4,
            "noise_parameter": misspecified.noise_parameter,
        }
    if figure == "finite_n":
        return {
            "figure": figure,
            "scale": scale,
            "seed": seed,
            "a": setting.parameters,
            "noisy_sensor": NOISY_SENSOR,
            "H": setting.horizon,
            "lengths": length_grid(
                setting.min_length, FINITE_N_MAX_LENGTH, setting.grid_points[scale]
            ).tolist(),
            "n_datasets": n_datasets,
        }
    lengths: list | dict
    if figure == "crossovers":  # one grid per system, around its theory N*
        lengths = {
            str(a): _crossover_lengths(a, setting.horizon, setting.grid_points[scale]).tolist()
            for a in setting.parameters
        }
    elif figure == "control_constants":  # N from 1,000 on: every loop stabilising
        lengths = length_grid(
            setting.min_length, PAPER_MAX_LENGTH, setting.grid_points[scale]
        ).tolist()
    elif figure in ("fig4", "fig5"):
        first = _sweep_system(figure)(setting.parameters[0])
        start = max(minimum_length(first, setting.horizon) + 20, setting.min_length)
        lengths = setting.lengths(scale, start, every_integer).tolist()
    else:
        lengths = setting.lengths(scale, every_integer=every_integer).tolist()
    return {
        "figure": figure,
        "scale": scale,
        "seed": seed,
        "a": setting.parameters,
        "H": setting.horizon,
        "lengths": lengths,
        "n_datasets": n_datasets,
    }


def _crossover_lengths(a: float, horizon: int, points: int) -> np.ndarray:
    """The lengths of the crossover run at ``a``: around the theory's N* of the paper's system."""
    system = misspecified_system(a)
    constants = finite_sample.finite_sample_constants(system, horizon)
    return finite_n_checks.crossover_grid(system, horizon, constants, points)


def _koopman_systems() -> dict[str, KoopmanSystem]:
    return {
        "well-specified": well_specified_koopman(),
        "misspecified": misspecified_koopman(),
    }


def chunk_arrays(config: dict[str, Any], keys: jax.Array) -> dict[str, np.ndarray]:
    """One chunk's Monte Carlo of ``config["figure"]`` as flat arrays (first axis: datasets).

    Parameters
    ----------
    config : dict
        The figure's configuration (:func:`figure_config`).
    keys : jax.Array, shape (n_keys,)
        One key per dataset of the chunk.

    Returns
    -------
    dict of str to numpy.ndarray
        The chunk's arrays keyed by path (:func:`flatten`), each with n_keys rows.
    """
    figure = config["figure"]
    arrays: dict[str, np.ndarray] = {}
    if figure == "fig6":
        horizons = np.asarray(config["H"])
        for setting, koopman_system in _koopman_systems().items():
            values, converged = horizon_chunk(koopman_system, keys, horizons, config["N"])
            arrays.update(flatten(setting, {**values, "converged": converged}))
        return arrays
    if figure == "crossovers":
        for a in config["a"]:
            lengths = np.asarray(config["lengths"][str(a)])
            arrays.update(
                _excess_chunk(f"a={a}", misspecified_system(a), keys, lengths, config["H"])
            )
        return arrays
    if figure == "finite_n":
        lengths = np.asarray(config["lengths"])
        for label, system in finite_n_systems(config).items():
            arrays.update(_excess_chunk(label, system, keys, lengths, config["H"]))
        return arrays
    make, lengths, horizon = _sweep_system(figure), np.asarray(config["lengths"]), config["H"]
    for a in config["a"]:
        if figure in ("fig1", "fig2"):
            values, converged, _ = chunk_losses(
                make(a), keys, lengths, horizon, "levenberg-marquardt", False
            )
            arrays.update(flatten(f"a={a}", {**values, "converged": converged}))
        else:
            loops, converged = control_chunk(make(a), keys, lengths, horizon)
            arrays.update(flatten(f"a={a}", {**loops, "converged": converged}))
    return arrays


def _excess_chunk(
    prefix: str, system: LinearSystem, keys: jax.Array, lengths: np.ndarray, horizon: int
) -> dict[str, np.ndarray]:
    """One chunk's losses, first-order control variates and I's convergence, as flat arrays.

    What :class:`msbook.experiments.finite_n_checks.MonteCarloCurves` holds, for the datasets of
    ``keys``.
    """
    losses, controls, converged = finite_n_checks.losses_and_controls(
        system, keys, lengths, horizon, False, system_limits(system, horizon)
    )
    return flatten(prefix, {"loss": losses, "control": controls, "converged": converged})


def finite_n_systems(config: dict[str, Any]) -> dict[str, LinearSystem]:
    """The ``finite_n`` run's systems by label: the paper's at each a, and the noisy sensor.

    Parameters
    ----------
    config : dict
        The ``finite_n`` run's configuration, with the values a under ``"a"`` and the
        :func:`msbook.models.systems.misspecified_system` arguments (a, D_v, (B_w)_22) under
        ``"noisy_sensor"``.

    Returns
    -------
    dict of str to LinearSystem
        The systems, keyed ``"a = ..."`` and ``"noisy sensor"``.

    Examples
    --------
    >>> import msbook as ms
    >>> systems = ms.finite_n_systems({"a": [0.5, 0.9], "noisy_sensor": ms.NOISY_SENSOR})
    >>> list(systems), systems["noisy sensor"].state_dim
    (['a = 0.5', 'a = 0.9', 'noisy sensor'], 2)
    """
    systems = {f"a = {a}": misspecified_system(a) for a in config["a"]}
    systems["noisy sensor"] = misspecified_system(*config["noisy_sensor"])
    return systems


def closed_form_arrays(config: dict[str, Any]) -> dict[str, np.ndarray]:
    """Fig. 3's arrays: B(SS), B(I), B(MS) and Prop IV.2 as printed, for H = 1..max_H.

    Parameters
    ----------
    config : dict
        Fig. 3's configuration (:func:`figure_config`), with ``"max_H"``.

    Returns
    -------
    dict of str to numpy.ndarray
        :func:`msbook.theory.limits.biases_by_horizon` of the example of Section IV.
    """
    table = limits.biases_by_horizon(example_system(), config["max_H"], True)
    return {name: np.asarray(values) for name, values in table.items()}


def finish(
    config: dict[str, Any], arrays: dict[str, np.ndarray]
) -> tuple[dict[str, Any], Callable[[], Figure]]:
    """The summary of ``config["figure"]`` from all its arrays, and a function that draws it.

    The drawing is deferred: a run that writes no figure (``execute(..., figures=False)``)
    does not plot.

    Parameters
    ----------
    config : dict
        The figure's configuration (:func:`figure_config`).
    arrays : dict of str to numpy.ndarray
        Every chunk's arrays (:func:`chunk_arrays`), joined along the datasets.

    Returns
    -------
    summary : dict
        JSON-ready: the references of the theory, the Monte Carlo estimates and the fits of I
        that did not converge.
    draw : callable
        Draws the matplotlib figure when called, and returns it.
    """
    figure = config["figure"]
    if figure in ("fig1", "fig2"):
        return _finish_loss_sweep(config, arrays)
    if figure == "fig3":
        summary = {
            "references": {name: values.tolist() for name, values in arrays.items()},
            "note": "closed form; no Monte Carlo, the same at every scale",
        }
        return summary, partial(
            plotting.bias_gaps_by_horizon, arrays, title="Example of Section IV"
        )
    if figure in ("fig4", "fig5"):
        return _finish_control(config, arrays)
    if figure == "control_constants":
        return _finish_control_constants(config, arrays)
    if figure == "crossovers":
        return _finish_crossovers(config, arrays)
    if figure == "finite_n":
        return _finish_finite_n(config, arrays)
    return _finish_nonlinear(config, arrays)


def _excess_curves(
    arrays: dict[str, np.ndarray],
    prefix: str,
    lengths: np.ndarray,
    constants: finite_sample.FiniteSampleConstants,
) -> finite_n_checks.MonteCarloCurves:
    """The curves of one system (stored under ``prefix`` by :func:`_excess_chunk`)."""
    return finite_n_checks.MonteCarloCurves(
        lengths=np.asarray(lengths),
        losses=unflatten(arrays, f"{prefix}/loss"),
        controls=unflatten(arrays, f"{prefix}/control"),
        bias=dict(constants.bias),
        unconverged=np.sum(~np.asarray(arrays[f"{prefix}/converged"], bool), axis=0),
    )


def _crossover_curves(
    config: dict[str, Any], arrays: dict[str, np.ndarray], a: float
) -> tuple[finite_n_checks.MonteCarloCurves, finite_sample.FiniteSampleConstants]:
    """The crossover run's curves at ``a`` (from its stored arrays) and the theory's constants."""
    constants = finite_sample.finite_sample_constants(misspecified_system(a), config["H"])
    curves = _excess_curves(arrays, f"a={a}", config["lengths"][str(a)], constants)
    return curves, constants


def _mean_and_error_json(pair: tuple[np.ndarray, np.ndarray]) -> dict[str, list[float]]:
    """A mean and its standard error at each N, as JSON lists."""
    mean, error = pair
    return {"mean": np.asarray(mean).tolist(), "standard_error": np.asarray(error).tolist()}


def summary_arrays(entry: dict[str, list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """A summary's mean and standard error at each N (:func:`_mean_and_error_json`), as arrays.

    Parameters
    ----------
    entry : dict
        ``{"mean": [...], "standard_error": [...]}``.

    Returns
    -------
    mean, standard_error : numpy.ndarray
        The means and their standard errors.

    Examples
    --------
    >>> import msbook as ms
    >>> mean, error = ms.summary_arrays({"mean": [1.5, 1.2], "standard_error": [0.1, 0.05]})
    >>> mean, error
    (array([1.5, 1.2]), array([0.1 , 0.05]))
    """
    return np.asarray(entry["mean"]), np.asarray(entry["standard_error"])


def _roots_json(roots: dict[str, tuple[float, float, float]]) -> dict[str, dict[str, float]]:
    """:func:`msbook.experiments.finite_n_checks.monte_carlo_crossovers` as JSON."""
    return {
        key: {"theory": star, "monte_carlo": estimate, "standard_error": error}
        for key, (star, estimate, error) in roots.items()
    }


def finite_n_panels(
    systems: dict[str, dict],
    lengths: np.ndarray,
    constants: dict[str, finite_sample.FiniteSampleConstants],
) -> list[CrossoverPanel]:
    """The crossover panels of a ``finite_n`` summary, one per system.

    Parameters
    ----------
    systems : dict
        The summary's ``"systems"``: per label its ``paired_difference`` and ``crossovers``.
    lengths : numpy.ndarray
        The run's N.
    constants : dict of str to FiniteSampleConstants
        The theory of each system, by label.

    Returns
    -------
    list of CrossoverPanel
        One panel per system, in the order of ``systems``, with the crossing pairs' differences.

    Examples
    --------
    A hand-made summary of one system, a = 0.5 at H = 2, where I and MS cross:

    >>> import msbook as ms
    >>> constants = {"a = 0.5": ms.finite_sample_constants(ms.misspecified_system(0.5), 2)}
    >>> pairs = ("SS->I", "SS->MS", "I->MS")
    >>> difference = {"mean": [0.004, -0.001], "standard_error": [0.001, 0.001]}
    >>> root = {"theory": 98.0, "monte_carlo": 95.0, "standard_error": 10.0}
    >>> systems = {
    ...     "a = 0.5": {
    ...         "paired_difference": {key: difference for key in pairs},
    ...         "crossovers": {"I->MS": root},
    ...     }
    ... }
    >>> [panel] = ms.finite_n_panels(systems, np.array([50, 200]), constants)
    >>> panel.title, list(panel.differences), panel.roots
    ('a = 0.5', ['I->MS'], {'I->MS': (95.0, 10.0)})
    """
    panels = []
    for label, system in systems.items():
        differences = {
            key: summary_arrays(entry) for key, entry in system["paired_difference"].items()
        }
        roots = {
            key: (entry["theory"], entry["monte_carlo"], entry["standard_error"])
            for key, entry in system["crossovers"].items()
        }
        panels.append(_crossover_panel(label, lengths, constants[label], differences, roots))
    return panels


def _estimate(pair: tuple[float, float]) -> dict[str, float]:
    estimate, error = pair
    return {"estimate": float(estimate), "standard_error": float(error)}


FINITE_N_DEPRECATED_KEYS = {"systems.<label>.variance": "systems.<label>.reducible_error"}
"""Old key of the ``finite_n`` summary -> its new name (<label> a system), kept one release."""


def _finish_finite_n(config, arrays):
    """v_X and N* of four systems against the Monte Carlo, over N = 15 .. 4,000.

    Per system: the theory's B(X), reducible error v_X (``reducible_error``; also as
    ``variance``, deprecated, :data:`FINITE_N_DEPRECATED_KEYS`) and reliable length; per
    estimator the extrapolated v_X
    (:meth:`~msbook.experiments.finite_n_checks.MonteCarloCurves.extrapolated_constant` from the
    reliable length on) and N (E L - B) at each N; per pair of estimators the paired difference
    E[L_X - L_Y] at each N; and the Monte Carlo roots of the crossing pairs
    (:func:`msbook.experiments.finite_n_checks.monte_carlo_crossovers`). Every mean with its
    standard error.
    """
    summary: dict[str, Any] = {"systems": {}, "unconverged_I_fits": {}}
    summary["deprecated_keys"] = dict(FINITE_N_DEPRECATED_KEYS)
    theory = {}
    for label, system in finite_n_systems(config).items():
        constants = theory[label] = finite_sample.finite_sample_constants(system, config["H"])
        curves = _excess_curves(arrays, label, config["lengths"], constants)
        reliable = advice.reliable_length(system, config["H"])
        roots = finite_n_checks.monte_carlo_crossovers(curves, constants)
        differences = {
            advice.pair_key(*pair): mean_and_standard_error(curves.paired_difference(*pair))
            for pair in PAIRS
        }
        summary["systems"][label] = {
            "bias": dict(constants.bias),
            "reducible_error": dict(constants.reducible_error),
            "variance": dict(constants.reducible_error),  # deprecated (FINITE_N_DEPRECATED_KEYS)
            "reliable_length": reliable,
            "extrapolated_constant": {
                name: _estimate(curves.extrapolated_constant(name, reliable)) for name in ESTIMATORS
            },
            "scaled_excess": {
                name: _mean_and_error_json(curves.scaled_excess(name)) for name in ESTIMATORS
            },
            "paired_difference": {
                key: _mean_and_error_json(pair) for key, pair in differences.items()
            },
            "crossovers": _roots_json(roots),
        }
        summary["unconverged_I_fits"][label] = int(curves.unconverged.sum())
    panels = finite_n_panels(summary["systems"], np.asarray(config["lengths"]), theory)
    note = f"{config['n_datasets']} datasets per system, H = {config['H']}"
    return summary, partial(plotting.crossover_checks, panels, note=note)


def _finish_crossovers(config, arrays):
    """The crossovers N* of the paper's misspecified system: theory against Monte Carlo.

    Per a: each crossing pair's theory N*, Monte Carlo root and its standard error
    (:func:`msbook.experiments.finite_n_checks.monte_carlo_crossovers`), and per estimator the ratio
    N (E L - B) / v_X with its standard error at every N of the grid (how close the 1/N
    expansion is), with q / d_z (:func:`msbook.theory.advice.gram_error_constant`), so that the
    reliable length's factor can be checked against it.
    """
    summary: dict[str, Any] = {
        "crossovers": {},
        "reliable_length": {},
        "gram_error_constant": {},
        "scaled_excess_ratio": {},
        "unconverged_I_fits": {},
    }
    panels = []
    for a in config["a"]:
        curves, constants = _crossover_curves(config, arrays, a)
        roots = finite_n_checks.monte_carlo_crossovers(curves, constants)
        summary["crossovers"][str(a)] = _roots_json(roots)
        system = misspecified_system(a)
        summary["reliable_length"][str(a)] = advice.reliable_length(system, config["H"])
        summary["gram_error_constant"][str(a)] = advice.gram_error_constant(system, config["H"])
        summary["unconverged_I_fits"][str(a)] = int(curves.unconverged.sum())
        ratios = {}
        for name in ESTIMATORS:
            mean, error = curves.scaled_excess(name)
            reducible = constants.reducible_error[name]
            ratios[name] = {
                "lengths": curves.lengths.tolist(),
                "ratio": (mean / reducible).tolist(),
                "standard_error": (error / reducible).tolist(),
            }
        summary["scaled_excess_ratio"][str(a)] = ratios
        differences = {
            advice.pair_key(*pair): mean_and_standard_error(curves.paired_difference(*pair))
            for pair in constants.crossovers()
        }
        panels.append(_crossover_panel(f"a = {a}", curves.lengths, constants, differences, roots))
    note = f"{config['n_datasets']} datasets per system, H = {config['H']}"
    return summary, partial(plotting.crossover_checks, panels, note=note)


def _crossover_panel(
    title: str,
    lengths: np.ndarray,
    constants: finite_sample.FiniteSampleConstants,
    differences: dict[str, tuple[np.ndarray, np.ndarray]],
    roots: dict[str, tuple[float, float, float]],
) -> CrossoverPanel:
    """The :class:`~msbook.experiments.plotting.CrossoverPanel` of one system's paired differences.

    ``differences[key]`` is E[L_X - L_Y] at each N with its standard error, ``roots[key]``
    (theory N*, Monte Carlo root, its standard error) as
    :func:`msbook.experiments.finite_n_checks.monte_carlo_crossovers` gives them.

    Parameters
    ----------
    title : str
        The panel's title.
    lengths : numpy.ndarray
        The N of the Monte Carlo.
    constants : FiniteSampleConstants
        B(X) and v_X of the system, which give the theory's N*.
    differences : dict of str to (numpy.ndarray, numpy.ndarray)
        Per pair key: E[L_X - L_Y] at each N and its standard error.
    roots : dict of str to (float, float, float)
        Per pair key: the theory's N*, the Monte Carlo root and its standard error.

    Returns
    -------
    CrossoverPanel
        The panel, with the differences of the crossing pairs only.
    """
    crossing = {advice.pair_key(*pair): star for pair, star in constants.crossovers().items()}
    gaps = {
        advice.pair_key(first, second): constants.bias[first] - constants.bias[second]
        for first, second in PAIRS
    }
    return CrossoverPanel(
        title,
        np.asarray(lengths),
        {key: differences[key] for key in crossing},
        gaps,
        crossing,
        {key: (estimate, error) for key, (_, estimate, error) in roots.items()},
    )


class ReliableLengthCalibration(NamedTuple):
    """How a crossover summary's ratios N (E L - B) / v_X bear on the reliable length.

    Parameters
    ----------
    worst : tuple
        (a, estimator, N, ratio, standard error) of the ratio farthest from 1 among the N at
        or above each system's reliable length.
    largest_standard_error : float
        The largest standard error of a ratio there.
    factor_needed : float
        The smallest factor c such that every ratio at an N above c q / d_z (q / d_z:
        :func:`msbook.theory.advice.gram_error_constant`) is within the tolerance of 1: the largest
        N / (q / d_z) among the ratios outside it (0 when none is).
    """

    worst: tuple[str, str, int, float, float]
    largest_standard_error: float
    factor_needed: float


def reliable_length_calibration(
    summary: dict[str, Any], tolerance: float
) -> ReliableLengthCalibration:
    """The reliable length's factor checked on a crossover run's summary.

    Parameters
    ----------
    summary : dict
        A ``crossovers`` summary (``msbook reproduce crossovers``): its
        ``scaled_excess_ratio``, ``reliable_length`` and ``gram_error_constant`` per system.
    tolerance : float
        The relative error of v_X / N allowed from the reliable length on
        (:data:`msbook.theory.advice.RELIABLE_TOLERANCE`).

    Returns
    -------
    ReliableLengthCalibration
        The worst ratio at or above the reliable length, the largest standard error there and
        the factor the reliable length would need.

    Examples
    --------
    A hand-made summary of one system whose reliable length is 100 (q / d_z = 10):

    >>> import msbook as ms
    >>> ratio = {"lengths": [50, 100, 200], "ratio": [1.3, 1.08, 1.02],
    ...          "standard_error": [0.02, 0.01, 0.01]}
    >>> summary = {
    ...     "scaled_excess_ratio": {"0.5": {"SS": ratio}},
    ...     "reliable_length": {"0.5": 100},
    ...     "gram_error_constant": {"0.5": 10.0},
    ... }
    >>> calibration = ms.reliable_length_calibration(summary, tolerance=0.1)
    >>> calibration.worst, calibration.factor_needed
    (('0.5', 'SS', 100, 1.08, 0.01), 5.0)
    """
    rows = [
        (label, name, length, ratio, error)
        for label, ratios in summary["scaled_excess_ratio"].items()
        for name, entry in ratios.items()
        for length, ratio, error in zip(
            entry["lengths"], entry["ratio"], entry["standard_error"], strict=True
        )
    ]
    reliable = [row for row in rows if row[2] >= summary["reliable_length"][row[0]]]
    outside = [
        length / summary["gram_error_constant"][label]
        for label, _, length, ratio, _ in rows
        if abs(ratio - 1) >= tolerance
    ]
    return ReliableLengthCalibration(
        worst=max(reliable, key=lambda row: abs(row[3] - 1)),
        largest_standard_error=max(row[4] for row in reliable),
        factor_needed=max(outside, default=0.0),
    )


def _note(config: dict[str, Any]) -> str:
    lengths = config["lengths"]
    return f"{config['n_datasets']} datasets, {len(lengths)} values of N up to {max(lengths)}"


def _finish_loss_sweep(config, arrays):
    """Fig. 1 (well-specified) or Fig. 2 (misspecified): E loss against N for three a."""
    well = config["figure"] == "fig1"
    lengths, horizon = np.asarray(config["lengths"]), config["H"]
    panels, summary = [], {"references": {}, "monte_carlo": {}, "unconverged_I_fits": {}}
    for a in config["a"]:
        curves = LossCurves(
            lengths=lengths,
            values=unflatten(arrays, f"a={a}"),
            converged=arrays[f"a={a}/converged"],
            horizon=horizon,
            seed=config["seed"],
            quantity="excess loss" if well else "loss",
        )
        system: LinearSystem = _sweep_system(config["figure"])(a)
        if well:
            reference = finite_sample.finite_sample_constants(system, horizon).reducible_error
            extrapolated = {name: curves.extrapolated(name, 300) for name in ESTIMATORS}
            summary["monte_carlo"][str(a)] = {
                name: {"N_times_excess_limit": value, "standard_error": error}
                for name, (value, error) in extrapolated.items()
            }
        else:
            reference = system_limits(system, horizon).losses
            summary["monte_carlo"][str(a)] = {
                name: {"mean_at_max_N": float(curves.mean(name)[-1])} for name in ESTIMATORS
            }
        summary["references"][str(a)] = reference
        summary["unconverged_I_fits"][str(a)] = int((~curves.converged).sum())
        panels.append((a, curves, reference))
    plot = plotting.reducible_error_convergence if well else plotting.bias_convergence
    return summary, partial(plot, panels, note=_note(config))


def _control_curves(config, arrays, a) -> ControlCurves:
    loops = {
        name: ClosedLoop(*(arrays[f"a={a}/{name}/{field}"] for field in _CLOSED_LOOP_FIELDS))
        for name in ESTIMATORS
    }
    by_field = {f: {n: getattr(loops[n], f) for n in ESTIMATORS} for f in _CLOSED_LOOP_FIELDS}
    return ControlCurves(
        lengths=np.asarray(config["lengths"]),
        **by_field,
        converged=arrays[f"a={a}/converged"],
        horizon=config["H"],
        seed=config["seed"],
    )


def _finish_control(config, arrays):
    """Fig. 4 (well-specified LQR cost) or Fig. 5 (misspecified spectral radius)."""
    make, horizon = _sweep_system(config["figure"]), config["H"]
    curves = {a: _control_curves(config, arrays, a) for a in config["a"]}
    summary: dict[str, Any] = {"monte_carlo": {}, "unconverged_I_fits": {}}
    for a, c in curves.items():
        summary["unconverged_I_fits"][str(a)] = int((~np.asarray(c.converged, bool)).sum())
        summary["monte_carlo"][str(a)] = {
            name: {
                "stabilising_fraction_at_min_N": float(c.stabilizing[name][:, 0].mean()),
                "stabilising_fraction_at_max_N": float(c.stabilizing[name][:, -1].mean()),
                "mean_clipped_cost_at_max_N": float(c.clipped_cost[name][:, -1].mean()),
            }
            for name in ESTIMATORS
        }
    first = config["a"][0]
    if config["figure"] == "fig4":
        _, lqr_cost = lqr(make(first))
        summary["references"] = {"lqr_cost": lqr_cost}
        return summary, partial(
            plotting.closed_loop_cost_convergence, curves[first], lqr_cost, note=_note(config)
        )
    population = {
        a: {name: closed_loop(make(a), K) for name, K in population_gains(make(a), horizon).items()}
        for a in config["a"]
    }
    summary["references"] = {
        str(a): {
            name: {"spectral_radius": float(loop.spectral_radius), "cost": float(loop.cost)}
            for name, loop in loops.items()
        }
        for a, loops in population.items()
    }
    return summary, partial(plotting.closed_loop_stability, curves, population, note=_note(config))


def _finish_control_constants(config, arrays):
    """c_X against the Monte Carlo N E[J(K(Ĝ_N)) - J(K(G*))], per a of the well-specified system.

    The Monte Carlo constant of each estimator is extrapolated over the run's N by c + b / N
    (:func:`msbook.experiments.control_checks.monte_carlo_constants`, the unclipped cost).
    """
    summary: dict[str, Any] = {"constants": {}, "unconverged_I_fits": {}}
    panels = []
    for a in config["a"]:
        system = well_specified_system(a)
        curves = _control_curves(config, arrays, a)
        measured = control_checks.monte_carlo_constants(curves, system, int(curves.lengths[0]))
        theory = control_asymptotics.second_order_constants(system, config["H"])
        summary["constants"][str(a)] = {
            name: {"theory": theory[name], "monte_carlo": estimate, "standard_error": error}
            for name, (estimate, error) in measured.items()
        }
        summary["unconverged_I_fits"][str(a)] = int((~np.asarray(curves.converged, bool)).sum())
        panels.append((f"a = {a}, H = {config['H']}", theory, measured))
    return summary, partial(plotting.control_constants, panels, note=_note(config))


def _finish_nonlinear(config, arrays):
    """Fig. 6: prediction error against H at N = 300, both observation models."""
    horizons, length = np.asarray(config["H"]), config["N"]
    curves, summary = {}, {"references": {}, "paired_z": {}, "unconverged_I_fits": {}}
    for setting, system in _koopman_systems().items():
        limits = [koopman.limit_losses(system, int(h)) for h in horizons]
        curves[setting] = HorizonCurves(
            horizons=horizons,
            values=unflatten(arrays, setting),
            converged=arrays[f"{setting}/converged"],
            length=length,
            seed=config["seed"],
            limits={name: np.array([lim[name] for lim in limits]) for name in limits[0]},
        )
        summary["references"][setting] = {
            name: values.tolist() for name, values in curves[setting].limits.items()
        }
        summary["unconverged_I_fits"][setting] = int((~curves[setting].converged).sum())
        summary["paired_z"][setting] = {
            f"{first} - {second}": (
                np.divide(*curves[setting].paired_difference(first, second)).tolist()
            )
            for first, second in (("I", "SS"), ("MS", "I"), ("MS", "SS"))
        }
    note = f"{config['n_datasets']} datasets, N = {length}"
    return summary, partial(
        plotting.loss_by_horizon, curves["well-specified"], curves["misspecified"], note=note
    )
