"""Figures shared by the chapters and the full-scale runs (matplotlib), ``ms.plot``.

Plotting draws results it is handed (``LossCurves``, ``ControlCurves``, ``HorizonCurves``,
closed-form constants); it computes nothing and imports no computing module (the result
types are imported for annotations only). Each figure is named by what it draws; the
reader's namespace for them is :mod:`msbook.plot` (``ms.plot.reducible_error_convergence``).
The names by paper figure (``plot_fig1`` ... ``plot_fig6``) and the other ``plot_*`` names
are deprecated aliases (:data:`DEPRECATED_NAMES`) that warn and draw the same figure.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from msbook.models.predictors import ESTIMATORS

if TYPE_CHECKING:
    from collections.abc import Sequence

    from msbook.experiments.control_checks import ControlCurves
    from msbook.experiments.forecasting import Forecast
    from msbook.experiments.montecarlo import HorizonCurves, LossCurves
    from msbook.theory.advice import DecisionMap, NoiseSweep

__all__ = [
    "COLORS",
    "CrossoverPanel",
    "DEPRECATED_NAMES",
    "LABELS",
    "PAIR_STYLES",
    "advice_policy",
    "bias_convergence",
    "bias_convergence_panel",
    "bias_gaps_by_horizon",
    "closed_loop_cost_convergence",
    "closed_loop_stability",
    "control_constants",
    "crossover_checks",
    "decision_maps",
    "expansion_ratios",
    "forecast_intervals",
    "horizon_scaling",
    "interval_coverage",
    "loss_by_horizon",
    "noise_sweep",
    "real_series_losses",
    "reducible_error_convergence",
    "reducible_error_panel",
    "tie_test_calibration",
]

COLORS = {"SS": "tab:blue", "I": "tab:green", "MS": "tab:red"}
"""The colour of each predictor in every figure."""
LABELS = {"SS": "single-step (SS)", "I": "intermediate (I)", "MS": "multi-step (MS)"}
"""The legend label of each predictor."""


def reducible_error_panel(
    ax: plt.Axes,
    curves: LossCurves,
    reducible: dict[str, float],
    title: str = "",
) -> None:
    """One panel of Fig. 1: N E[excess loss] with +-1 standard-error bands and the limits.

    Parameters
    ----------
    ax : matplotlib Axes
        Where to draw.
    curves : LossCurves
        The Monte Carlo.
    reducible : dict
        The closed-form limits {"SS", "I", "MS"} (dashed lines).
    title : str
        Panel title.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> from msbook.experiments.montecarlo import LossCurves
    >>> rng = ms.random_generator(0)
    >>> values = {x: rng.uniform(0.01, 0.03, (4, 3)) for x in ("SS", "I", "MS")}
    >>> curves = LossCurves(np.array([50, 100, 200]), values, np.ones((4, 3), bool), 2, 0)
    >>> figure, ax = plt.subplots()
    >>> ms.plot.reducible_error_panel(ax, curves, {"SS": 2.5, "I": 2.0, "MS": 2.2}, title="a = 0.5")
    >>> len(ax.lines), ax.get_title()
    (6, 'a = 0.5')
    >>> plt.close(figure)
    """
    for name in ESTIMATORS:
        mean = curves.scaled_mean(name)
        error = curves.scaled_standard_error(name)
        ax.plot(curves.lengths, mean, color=COLORS[name], label=LABELS[name])
        ax.fill_between(curves.lengths, mean - error, mean + error, color=COLORS[name], alpha=0.25)
        ax.axhline(reducible[name], color=COLORS[name], linestyle="--", linewidth=1)
    ax.set_xscale("log")
    ax.set_xlabel("dataset length $N$")
    ax.set_ylabel(r"$N\,\mathbf{E}[L(\hat G_N) - L(G^\star)]$")
    ax.set_title(title)
    top = max(reducible.values()) * 1.6
    settled = curves.lengths > 100  # the small-N transient would squash the axis
    shown = curves.scaled_mean("MS")[settled if settled.any() else slice(None)]
    ax.set_ylim(0, max(top, np.nanmax(shown) * 1.1))


def _panel_row(panels: list, draw_panel, note: str) -> plt.Figure:
    """One panel per (a, curves, limits) triple, drawn by ``draw_panel``, with a shared note."""
    figure, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6))
    axes = np.atleast_1d(axes)
    for ax, (a, curves, limits) in zip(axes, panels, strict=True):
        draw_panel(ax, curves, limits, title=f"$a = {a}$, $H = {curves.horizon}$")
    axes[0].legend(loc="upper right", fontsize=8)
    _add_note(figure, note)
    figure.tight_layout()
    return figure


def _add_note(figure: plt.Figure, note: str, height: float = -0.02) -> None:
    """Print ``note`` (e.g. the Monte Carlo scale) below the figure."""
    if note:
        figure.text(0.5, height, note, ha="center", va="top", fontsize=8, color="0.3")


def reducible_error_convergence(
    panels: list[tuple[float, LossCurves, dict[str, float]]], note: str = ""
) -> plt.Figure:
    """Fig. 1: N E[excess loss] against N, one panel per value of a; ``note`` below.

    Parameters
    ----------
    panels : list of (float, LossCurves, dict of str to float)
        Per panel: a, the Monte Carlo of the excess losses and the reducible errors
        {"SS", "I", "MS"} of Props III.1-III.3.
    note : str
        A line printed below the figure (e.g. the Monte Carlo scale); none when empty.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per a, side by side.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> from msbook.experiments.montecarlo import LossCurves
    >>> rng = ms.random_generator(0)
    >>> values = {x: rng.uniform(0.01, 0.03, (4, 3)) for x in ("SS", "I", "MS")}
    >>> curves = LossCurves(np.array([50, 100, 200]), values, np.ones((4, 3), bool), 2, 0)
    >>> reducible = {"SS": 2.5, "I": 2.0, "MS": 2.2}
    >>> panels = [(0.5, curves, reducible), (0.9, curves, reducible)]
    >>> figure = ms.plot.reducible_error_convergence(panels)
    >>> len(figure.axes)
    2
    >>> plt.close(figure)
    """
    return _panel_row(panels, reducible_error_panel, note)


def bias_convergence_panel(
    ax: plt.Axes, curves: LossCurves, biases: dict[str, float], title: str = ""
) -> None:
    """One panel of Fig. 2: E[L(Ĝ_N)] - B(MS) with +-1 standard-error bands.

    Dashed lines are the biases B(·) - B(MS). Subtracting the common B(MS) makes
    the small gaps between the three limits visible.

    Parameters
    ----------
    ax : matplotlib Axes
        Where to draw.
    curves : LossCurves
        The Monte Carlo.
    biases : dict
        The biases {"SS", "I", "MS"} (dashed lines, less B(MS)).
    title : str
        Panel title.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> from msbook.experiments.montecarlo import LossCurves
    >>> rng = ms.random_generator(0)
    >>> values = {x: rng.uniform(0.01, 0.03, (4, 3)) for x in ("SS", "I", "MS")}
    >>> curves = LossCurves(np.array([50, 100, 200]), values, np.ones((4, 3), bool), 2, 0)
    >>> figure, ax = plt.subplots()
    >>> ms.plot.bias_convergence_panel(ax, curves, {"SS": 0.012, "I": 0.011, "MS": 0.01})
    >>> len(ax.lines)
    6
    >>> plt.close(figure)
    """
    floor = biases["MS"]
    for name in ESTIMATORS:
        mean = curves.mean(name) - floor
        error = curves.standard_error(name)
        ax.plot(curves.lengths, mean, color=COLORS[name], label=LABELS[name])
        ax.fill_between(curves.lengths, mean - error, mean + error, color=COLORS[name], alpha=0.25)
        ax.axhline(biases[name] - floor, color=COLORS[name], linestyle="--", linewidth=1)
    gap = biases["SS"] - floor
    if gap > 0:  # B(SS) = B(MS) (e.g. H = 1): nothing to zoom into, keep matplotlib's limits
        ax.set_ylim(-0.5 * gap, 5 * gap)
    ax.set_xscale("log")
    ax.set_xlabel("dataset length $N$")
    ax.set_ylabel(r"$\mathbf{E}[L(\hat G_N)] - B(\mathrm{MS})$")
    ax.set_title(title)


def bias_convergence(
    panels: list[tuple[float, LossCurves, dict[str, float]]], note: str = ""
) -> plt.Figure:
    """Fig. 2: E[L(Ĝ_N)] - B(MS) against N, one panel per value of a; ``note`` below.

    Parameters
    ----------
    panels : list of (float, LossCurves, dict of str to float)
        Per panel: a, the Monte Carlo of the losses and the biases {"SS", "I", "MS"}.
    note : str
        A line printed below the figure (e.g. the Monte Carlo scale); none when empty.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per a, side by side.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> from msbook.experiments.montecarlo import LossCurves
    >>> rng = ms.random_generator(0)
    >>> values = {x: rng.uniform(0.01, 0.03, (4, 3)) for x in ("SS", "I", "MS")}
    >>> curves = LossCurves(np.array([50, 100, 200]), values, np.ones((4, 3), bool), 2, 0)
    >>> figure = ms.plot.bias_convergence([(0.5, curves, {"SS": 0.012, "I": 0.011, "MS": 0.01})])
    >>> len(figure.axes)
    1
    >>> plt.close(figure)
    """
    return _panel_row(panels, bias_convergence_panel, note)


def bias_gaps_by_horizon(table: dict[str, np.ndarray], title: str = "") -> plt.Figure:
    """Fig. 3: the bias gaps B(SS) - B(MS) and B(I) - B(MS) against H, absolute and relative.

    ``table`` comes from :func:`msbook.theory.limits.biases_by_horizon`; a "SS (paper)"
    entry (Prop IV.2 as printed) is drawn dotted.

    Parameters
    ----------
    table : dict of str to numpy.ndarray
        B(SS), B(I) and B(MS) at H = 1..max_H, keyed "SS", "I", "MS", and optionally
        "SS (paper)".
    title : str
        Title of the left panel.

    Returns
    -------
    matplotlib.figure.Figure
        The absolute gaps (left) and the gaps relative to B(MS) in % (right).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> table = {
    ...     "SS": np.array([1.0, 1.3, 1.6]),
    ...     "I": np.array([1.0, 1.2, 1.4]),
    ...     "MS": np.array([1.0, 1.1, 1.2]),
    ... }
    >>> figure = ms.plot.bias_gaps_by_horizon(table, title="a hand-made table")
    >>> len(figure.axes)
    2
    >>> plt.close(figure)
    """
    horizons = np.arange(1, table["MS"].size + 1)
    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.6))
    for name in ("SS", "I"):
        gap = table[name] - table["MS"]
        left.plot(horizons, gap, color=COLORS[name], marker="o", ms=3, label=LABELS[name])
        right.plot(horizons, 100 * gap / table["MS"], color=COLORS[name], marker="o", ms=3)
    if "SS (paper)" in table:
        gap = table["SS (paper)"] - table["MS"]
        left.plot(
            horizons, gap, color=COLORS["SS"], linestyle=":", label="SS, Prop IV.2 as printed"
        )
        right.plot(horizons, 100 * gap / table["MS"], color=COLORS["SS"], linestyle=":")
    left.set_xlabel("horizon $H$")
    left.set_ylabel(r"$B(\cdot) - B(\mathrm{MS})$")
    left.set_title(title)
    left.legend(fontsize=8)
    right.set_xlabel("horizon $H$")
    right.set_ylabel(r"$(B(\cdot) - B(\mathrm{MS}))\,/\,B(\mathrm{MS})$ in %")
    right.set_title("relative to the multi-step bias")
    figure.tight_layout()
    return figure


def closed_loop_cost_convergence(
    curves: ControlCurves, lqr_cost: float, note: str = ""
) -> plt.Figure:
    """Fig. 4: the clipped closed-loop cost of SS, I and MS above the LQR optimum, against N.

    Plotted as E[J̃(K(Ĝ_N))] - J* on log-log axes (±1 standard error), so that the decay
    after the first few hundred samples is visible next to the rare unstable fits at small N;
    the dotted guide has slope -1.

    Parameters
    ----------
    curves : ControlCurves
        The Monte Carlo of the closed loops of the well-specified system.
    lqr_cost : float
        J*, the average cost of the LQR gain.
    note : str
        A line printed below the figure (e.g. the Monte Carlo scale); none when empty.

    Returns
    -------
    matplotlib.figure.Figure
        One panel.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> from msbook.experiments.control_checks import ControlCurves
    >>> rng = ms.random_generator(0)
    >>> draws = lambda low, high: {x: rng.uniform(low, high, (4, 3)) for x in ("SS", "I", "MS")}
    >>> lengths, converged = np.array([50, 100, 200]), np.ones((4, 3), bool)
    >>> radius, cost = draws(0.3, 0.6), draws(1.1, 1.3)
    >>> curves = ControlCurves(lengths, radius, cost, cost, converged, 2, 0)
    >>> figure = ms.plot.closed_loop_cost_convergence(curves, lqr_cost=1.0)
    >>> len(figure.axes), len(figure.axes[0].lines)
    (1, 4)
    >>> plt.close(figure)
    """
    figure, ax = plt.subplots(figsize=(6.5, 3.8))
    for name in ESTIMATORS:
        cost, error = curves.band("clipped_cost", name)
        mean = cost - lqr_cost
        positive = mean.min() * 0.5 if mean.min() > 0 else 1e-6  # keep bands on a log axis
        ax.plot(curves.lengths, mean, color=COLORS[name], marker="o", ms=3, label=LABELS[name])
        ax.fill_between(
            curves.lengths,
            np.maximum(mean - error, positive),
            mean + error,
            color=COLORS[name],
            alpha=0.25,
        )
    guide = curves.band("clipped_cost", "SS")[0][-1] - lqr_cost
    ax.plot(
        curves.lengths,
        guide * curves.lengths[-1] / curves.lengths,
        color="0.5",
        linestyle=":",
        label=r"$\propto 1/N$",
    )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("dataset length $N$")
    ax.set_ylabel(r"$\mathbf{E}\,\tilde J(K(\hat G_N)) - J^\star_{\mathrm{LQR}}$")
    ax.set_title(
        f"well-specified closed loop, $H = {curves.horizon}$ (LQR: $J^\\star = {lqr_cost:.3f}$)"
    )
    ax.legend(fontsize=8)
    _add_note(figure, note)
    figure.tight_layout()
    return figure


def closed_loop_stability(
    curves_by_a: dict[float, ControlCurves], population: dict, note: str = ""
) -> plt.Figure:
    """Fig. 5 plus stabilisation: mean closed-loop rho (left) and fraction with rho < 1 (right).

    ``population[a][name]`` holds the population-limit :class:`ClosedLoop` (dashed lines).

    Parameters
    ----------
    curves_by_a : dict of float to ControlCurves
        The Monte Carlo of the closed loops, keyed by a (one row of panels each).
    population : dict of float to dict of str to ClosedLoop
        ``population[a][name]``, the closed loop of each population-limit gain.
    note : str
        A line printed below the figure (e.g. the Monte Carlo scale); none when empty.

    Returns
    -------
    matplotlib.figure.Figure
        One row per a: mean rho (left) and the fraction of stabilising controllers (right).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> from msbook.experiments.control_checks import ControlCurves
    >>> rng = ms.random_generator(0)
    >>> draws = lambda low, high: {x: rng.uniform(low, high, (4, 3)) for x in ("SS", "I", "MS")}
    >>> lengths, converged = np.array([50, 100, 200]), np.ones((4, 3), bool)
    >>> radius, cost = draws(0.3, 0.6), draws(1.1, 1.3)
    >>> curves = ControlCurves(lengths, radius, cost, cost, converged, 2, 0)
    >>> from msbook.theory.control import ClosedLoop
    >>> population = {0.5: {x: ClosedLoop(0.4, 1.05, 1.05) for x in ("SS", "I", "MS")}}
    >>> figure = ms.plot.closed_loop_stability({0.5: curves}, population)
    >>> len(figure.axes)
    2
    >>> plt.close(figure)
    """
    rows = len(curves_by_a)
    figure, axes = plt.subplots(rows, 2, figsize=(10, 3.3 * rows), squeeze=False)
    for (left, right), (a, curves) in zip(axes, curves_by_a.items(), strict=True):
        for name in ESTIMATORS:
            mean, error = curves.band("spectral_radius", name)
            left.plot(curves.lengths, mean, color=COLORS[name], label=LABELS[name])
            left.fill_between(
                curves.lengths, mean - error, mean + error, color=COLORS[name], alpha=0.25
            )
            limit = float(population[a][name].spectral_radius)
            left.axhline(limit, color=COLORS[name], linestyle="--", linewidth=1)
            fraction, low, high = curves.stabilising_fraction(name)
            right.errorbar(
                curves.lengths,
                fraction,
                yerr=[fraction - low, high - fraction],
                color=COLORS[name],
                marker="o",
                ms=3,
                capsize=2,
                label=LABELS[name],
            )
        left.axhline(1.0, color="k", linewidth=0.8)
        left.set_xscale("log")
        left.set_xlabel("dataset length $N$")
        left.set_ylabel(r"mean $\rho(A + BKC)$")
        left.set_title(f"$a = {a}$, $H = {curves.horizon}$")
        right.set_xscale("log")
        right.set_ylim(-0.05, 1.05)
        right.set_xlabel("dataset length $N$")
        right.set_ylabel("fraction stabilising")
        right.set_title(f"$a = {a}$: controllers with $\\rho < 1$ (95 % Wilson)")
    axes[0, 0].legend(fontsize=8)
    _add_note(figure, note, height=-0.01)
    figure.tight_layout()
    return figure


def _paired_band(ax: plt.Axes, curves: HorizonCurves, name: str) -> None:
    """Mean of L(Ĝ^name) - L(Ĝ^SS) with a 95 % paired band, and its N -> infinity limit."""
    mean, error = curves.paired_difference(name, "SS")
    ax.plot(curves.horizons, mean, marker="o", color=COLORS[name], label=f"{name} − SS")
    ax.fill_between(
        curves.horizons, mean - 1.96 * error, mean + 1.96 * error, color=COLORS[name], alpha=0.25
    )
    limit = curves.limits[name] - curves.limits["SS"]
    ax.plot(curves.horizons, limit, linestyle="--", color=COLORS[name], linewidth=1)


def loss_by_horizon(
    well_specified: HorizonCurves, misspecified: HorizonCurves, note: str = ""
) -> plt.Figure:
    """Fig. 6: prediction error against H, (a) well-specified, (b) misspecified.

    Top row: E L(Ĝ_N) of SS, I and MS with 95 % bands (1.96 standard errors over datasets)
    and the N -> infinity limits dashed. Bottom row: the paired differences I − SS and
    MS − SS over the same datasets, which show the ordering far more sharply.

    Parameters
    ----------
    well_specified : HorizonCurves
        The Monte Carlo of panel (a), C = I and sigma_v = 0.
    misspecified : HorizonCurves
        The Monte Carlo of panel (b), C = [0, 1, 0, 0] and sigma_v = 0.4.
    note : str
        A line printed below the figure; by default a legend of the dashed lines.

    Returns
    -------
    matplotlib.figure.Figure
        Two columns, (a) and (b): the losses (top) and the paired differences (bottom).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> from msbook.experiments.montecarlo import HorizonCurves
    >>> rng = ms.random_generator(0)
    >>> horizons, converged = np.array([1, 2, 3]), np.ones((4, 3), bool)
    >>> values = {x: 1 + rng.uniform(0, 0.1, (4, 3)) for x in ("SS", "I", "MS")}
    >>> limits = {x: np.ones(3) for x in ("SS", "I", "MS", "Bayes")}
    >>> curves = HorizonCurves(horizons, values, converged, 300, 0, limits)
    >>> figure = ms.plot.loss_by_horizon(curves, curves)
    >>> len(figure.axes)
    4
    >>> plt.close(figure)
    """
    figure, axes = plt.subplots(2, 2, figsize=(10, 6.4), sharex=True)
    panels = [
        (well_specified, "(a) well-specified: $C = I$, $\\sigma_v = 0$"),
        (misspecified, "(b) misspecified: $C = [0\\ 1\\ 0\\ 0]$, $\\sigma_v = 0.4$"),
    ]
    for column, (curves, title) in enumerate(panels):
        top, bottom = axes[0, column], axes[1, column]
        for name in ESTIMATORS:
            mean, error = curves.mean(name), curves.standard_error(name)
            top.plot(curves.horizons, mean, marker="o", color=COLORS[name], label=LABELS[name])
            top.fill_between(
                curves.horizons,
                mean - 1.96 * error,
                mean + 1.96 * error,
                color=COLORS[name],
                alpha=0.25,
            )
            top.plot(curves.horizons, curves.limits[name], "--", color=COLORS[name], lw=1)
        top.set_title(title, fontsize=10)
        top.set_ylabel(f"$\\mathbf{{E}}\\,L(\\hat G_N)$, $N = {curves.length}$")
        for name in ("I", "MS"):
            _paired_band(bottom, curves, name)
        bottom.axhline(0, color=COLORS["SS"], linewidth=1)
        bottom.set_xlabel("horizon $H$")
        bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
        bottom.set_ylabel("paired difference to SS")
        bottom.legend(fontsize=8)
    axes[0, 0].legend(fontsize=8)
    figure.tight_layout()
    _add_note(figure, note or "dashed: N → ∞ limits (all three coincide in (a))")
    return figure


PAIR_STYLES = {"SS->I": "--", "SS->MS": "-", "I->MS": ":"}
"""Line styles of the crossover curves N*(X, Y), keyed as :func:`msbook.theory.advice.pair_key`."""


def decision_maps(maps: list[tuple[float, DecisionMap]], note: str = "") -> plt.Figure:
    """The best predictor over (H, N), one panel per a, with the crossover curves N*(H).

    Colours: the estimator with the smallest B + v / N; black lines: N*(X, Y) against H
    (styles :data:`PAIR_STYLES`); grey hatching: N below the reliable length.

    Parameters
    ----------
    maps : list of (float, DecisionMap)
        Per panel: a and the decision map of the system at a.
    note : str
        A line printed below the figure (e.g. the Monte Carlo scale); none when empty.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per a, side by side.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> lengths = np.geomspace(10, 1000, 20)
    >>> decision = ms.decision_map(ms.misspecified_system(0.9), [1, 2, 3], lengths)
    >>> figure = ms.plot.decision_maps([(0.9, decision)])
    >>> len(figure.axes)
    1
    >>> plt.close(figure)
    """
    figure, axes = plt.subplots(1, len(maps), figsize=(4.4 * len(maps), 3.9), squeeze=False)
    colours = ListedColormap([COLORS[name] for name in ESTIMATORS])
    for ax, (a, data) in zip(axes[0], maps, strict=True):
        ax.pcolormesh(
            data.horizons,
            data.lengths,
            data.best.T,
            cmap=colours,
            vmin=-0.5,
            vmax=len(ESTIMATORS) - 0.5,
            shading="nearest",
            alpha=0.45,
        )
        for key, values in data.crossovers.items():
            ax.plot(data.horizons, values, "k", linestyle=PAIR_STYLES[key], lw=1.4, label=key)
        ax.fill_between(
            data.horizons,
            data.lengths[0],
            data.reliable,
            facecolor="none",
            hatch="///",
            edgecolor="0.45",
            linewidth=0,
        )
        ax.plot(data.horizons, data.reliable, color="0.45", lw=1)
        ax.set_yscale("log")
        ax.set_ylim(data.lengths[0], data.lengths[-1])
        ax.set_xlabel("horizon $H$")
        ax.set_title(f"$a = {a}$")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    axes[0, 0].set_ylabel("dataset length $N$")
    handles = [Patch(color=COLORS[name], alpha=0.45, label=f"{name} best") for name in ESTIMATORS]
    handles.append(Patch(facecolor="none", hatch="///", edgecolor="0.45", label="N < reliable"))
    lines, labels = axes[0, 0].get_legend_handles_labels()
    axes[0, -1].legend(
        handles + lines,
        [h.get_label() for h in handles] + [f"N*({k})" for k in labels],
        fontsize=7,
        loc="lower right",
    )
    _add_note(figure, note)
    figure.tight_layout()
    return figure


def control_constants(
    panels: list[tuple[str, dict[str, float], dict[str, tuple[float, float]]]], note: str = ""
) -> plt.Figure:
    """c_X against its Monte Carlo estimate, one panel per system.

    Each panel is (title, {name: c_X}, {name: (Monte Carlo estimate, standard error)}): the
    theory as a bar, the Monte Carlo as a marker with ±2 standard errors.

    Parameters
    ----------
    panels : list of (str, dict of str to float, dict of str to (float, float))
        Per panel: title, {name: c_X} and {name: (Monte Carlo estimate, standard error)}.
    note : str
        A line printed below the figure (e.g. the Monte Carlo scale); none when empty.

    Returns
    -------
    matplotlib.figure.Figure
        The panels side by side.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> theory = {"SS": 2.49, "I": 2.81, "MS": 2.94}
    >>> measured = {"SS": (2.6, 0.1), "I": (2.7, 0.2), "MS": (3.0, 0.2)}
    >>> figure = ms.plot.control_constants([("a = 0.5, H = 2", theory, measured)])
    >>> len(figure.axes)
    1
    >>> plt.close(figure)
    """
    figure, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.2), squeeze=False)
    for ax, (title, theory, measured) in zip(axes[0], panels, strict=True):
        for k, name in enumerate(ESTIMATORS):
            estimate, error = measured[name]
            ax.bar(
                k, theory[name], color=COLORS[name], alpha=0.35, label="theory" if k == 0 else None
            )
            ax.errorbar([k], [estimate], yerr=[2 * error], fmt="o", color=COLORS[name], ms=4)
        ax.set_xticks(range(len(ESTIMATORS)), list(ESTIMATORS))
        ax.set_title(title, fontsize=10)
    axes[0, 0].set_ylabel(r"$c_X$ and Monte Carlo $N\,\mathbf{E}[J(K(\hat G_N)) - J(K(G^\star))]$")
    axes[0, 0].legend(fontsize=8)
    _add_note(figure, note)
    figure.tight_layout()
    return figure


class CrossoverPanel(NamedTuple):
    """One system's panel of :func:`crossover_checks`.

    Parameters
    ----------
    title : str
        The panel's title.
    lengths : numpy.ndarray
        The N of the Monte Carlo.
    differences : dict of str to (numpy.ndarray, numpy.ndarray)
        Per pair key ("SS->I", ...): E[L(Ĝ^X_N) - L(Ĝ^Y_N)] at each N and its standard error.
    bias_gaps : dict of str to float
        Per pair key: B(X) - B(Y).
    theory : dict of str to float
        The theory's N* of each crossing pair (the pairs drawn).
    roots : dict of str to (float, float)
        The Monte Carlo root of a crossing pair and its standard error.
    """

    title: str
    lengths: np.ndarray
    differences: dict[str, tuple[np.ndarray, np.ndarray]]
    bias_gaps: dict[str, float]
    theory: dict[str, float]
    roots: dict[str, tuple[float, float]]


def crossover_checks(panels: list[CrossoverPanel], note: str = "") -> plt.Figure:
    """Monte Carlo paired differences against the theory, normalised by the bias gap.

    For each crossing pair (X, Y): E[L(Ĝ^X_N) - L(Ĝ^Y_N)] / (B(X) - B(Y)), which the theory
    puts at 1 - N*/N (dashed); bands ±2 standard errors; the vertical ticks are the theory's
    N*, the markers the Monte Carlo roots ±2 standard errors.

    Parameters
    ----------
    panels : list of CrossoverPanel
        One panel per system.
    note : str
        A line printed below the figure (e.g. the Monte Carlo scale); none when empty.

    Returns
    -------
    matplotlib.figure.Figure
        The panels side by side.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> from msbook.experiments.plotting import CrossoverPanel
    >>> lengths = np.array([50.0, 100, 200, 400])
    >>> gap = 0.005
    >>> differences = {"I->MS": (gap * (1 - 98 / lengths), np.full(4, 0.001))}
    >>> panel = CrossoverPanel(
    ...     "a = 0.5", lengths, differences, {"I->MS": gap}, {"I->MS": 98.0},
    ...     {"I->MS": (95.0, 10.0)},
    ... )
    >>> figure = ms.plot.crossover_checks([panel])
    >>> len(figure.axes), figure.axes[0].get_title()
    (1, 'a = 0.5')
    >>> plt.close(figure)
    """
    figure, axes = plt.subplots(1, len(panels), figsize=(4.4 * len(panels), 3.6), squeeze=False)
    pair_colours = {"SS->I": COLORS["I"], "SS->MS": COLORS["MS"], "I->MS": "tab:purple"}
    for ax, panel in zip(axes[0], panels, strict=True):
        lengths = np.asarray(panel.lengths)
        for key, star in panel.theory.items():
            gap = panel.bias_gaps[key]
            mean, error = panel.differences[key]
            mean, error = np.asarray(mean) / gap, np.asarray(error) / abs(gap)
            colour = pair_colours[key]
            ax.plot(lengths, mean, color=colour, label=key)
            ax.fill_between(lengths, mean - 2 * error, mean + 2 * error, color=colour, alpha=0.25)
            ax.plot(lengths, 1 - star / lengths, color=colour, linestyle="--", lw=1)
            ax.axvline(star, color=colour, linestyle="--", lw=0.8, ymax=0.08)
            if key in panel.roots and np.isfinite(panel.roots[key][0]):
                estimate, se = panel.roots[key]
                ax.errorbar([estimate], [0.0], xerr=[2 * se], fmt="o", color=colour, ms=4)
        ax.axhline(0, color="k", lw=0.8)
        ax.set_xscale("log")
        ax.set_ylim(-2.5, 1.3)
        ax.set_xlabel("dataset length $N$")
        ax.set_title(panel.title, fontsize=10)
    axes[0, 0].set_ylabel(r"$\mathbf{E}[L_X - L_Y]\,/\,(B(X) - B(Y))$")
    axes[0, 0].legend(fontsize=8, loc="lower right")
    _add_note(figure, note)
    figure.tight_layout()
    return figure


def expansion_ratios(
    panels: list[tuple[str, np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]], dict, int]],
    note: str = "",
) -> plt.Figure:
    """Monte Carlo N (E L - B) / v_X against N / N_reliable: where the 1/N expansion holds.

    Each panel is (title, lengths, {name: (N (E L - B), its standard error) at each N},
    {name: v_X}, reliable length). Bands ±2 standard errors; grey: the ±10 % band; dotted:
    N = the reliable length.

    Parameters
    ----------
    panels : list of (str, numpy.ndarray, dict, dict, int)
        Per panel: title, lengths N, {name: (N (E L - B), its standard error) at each N},
        {name: v_X} and the reliable length.
    note : str
        A line printed below the figure (e.g. the Monte Carlo scale); none when empty.

    Returns
    -------
    matplotlib.figure.Figure
        The panels side by side.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> lengths = np.array([50, 100, 200])
    >>> scaled = {x: (np.array([2.4, 2.2, 2.1]), np.full(3, 0.05)) for x in ("SS", "I", "MS")}
    >>> reducible = {"SS": 2.0, "I": 2.0, "MS": 2.0}
    >>> figure = ms.plot.expansion_ratios([("a = 0.5", lengths, scaled, reducible, 100)])
    >>> len(figure.axes)
    1
    >>> plt.close(figure)
    """
    figure, axes = plt.subplots(1, len(panels), figsize=(4.4 * len(panels), 3.4), squeeze=False)
    for ax, (title, lengths, scaled, variance, reliable) in zip(axes[0], panels, strict=True):
        scale = np.asarray(lengths) / reliable
        for name in ESTIMATORS:
            estimate, error = (np.asarray(values) for values in scaled[name])
            ratio, band = estimate / variance[name], error / variance[name]
            ax.plot(scale, ratio, color=COLORS[name], label=LABELS[name])
            ax.fill_between(
                scale, ratio - 2 * band, ratio + 2 * band, color=COLORS[name], alpha=0.2
            )
        ax.axhspan(0.9, 1.1, color="0.85", zorder=0)
        ax.axhline(1, color="k", lw=0.8)
        ax.axvline(1, color="0.3", linestyle=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(r"$N\,/\,N_{\mathrm{reliable}}$")
        ax.set_title(rf"{title} ($N_{{\mathrm{{reliable}}}} = {reliable}$)", fontsize=10)
    axes[0, 0].set_ylabel(r"Monte Carlo $N(\mathbf{E}L - B)\,/\,v_X$")
    axes[0, 0].legend(fontsize=8, loc="upper right")
    _add_note(figure, note)
    figure.tight_layout()
    return figure


def horizon_scaling(
    panels: list[tuple[str, np.ndarray, dict[str, np.ndarray], list]], note: str = ""
) -> plt.Figure:
    """v_X against H on log-log axes, one panel per system, with asymptotic guides.

    Each panel is (title, horizons, {name: v_X}, [(label, horizons, values), ...]); the guides
    are drawn grey and dotted.

    Parameters
    ----------
    panels : list of (str, numpy.ndarray, dict of str to numpy.ndarray, list)
        Per panel: title, horizons H, {name: v_X at each H} and the guides as
        (label, horizons, values) triples.
    note : str
        A line printed below the figure (e.g. the Monte Carlo scale); none when empty.

    Returns
    -------
    matplotlib.figure.Figure
        The panels side by side.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> horizons = np.array([1, 2, 4, 8])
    >>> values = {"SS": 1.0 * horizons, "I": 0.9 * horizons, "MS": 1.1 * horizons**1.5}
    >>> guides = [("H", horizons, 1.0 * horizons), ("H^1.5", horizons, 1.1 * horizons**1.5)]
    >>> figure = ms.plot.horizon_scaling([("a = 0.5", horizons, values, guides)])
    >>> len(figure.axes), len(figure.axes[0].lines)
    (1, 5)
    >>> plt.close(figure)
    """
    figure, axes = plt.subplots(1, len(panels), figsize=(4.4 * len(panels), 3.6), squeeze=False)
    for ax, (title, horizons, values, guides) in zip(axes[0], panels, strict=True):
        for name in ESTIMATORS:
            ax.plot(
                horizons, values[name], color=COLORS[name], marker="o", ms=3, label=LABELS[name]
            )
        for style, (label, x, y) in zip((":", "-.", "--"), guides, strict=False):
            ax.plot(x, y, color="0.4", linestyle=style, lw=1, label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("horizon $H$")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel(r"$v_X = \lim N\,(\mathbf{E}L(\hat G_N) - B(X))$")
    _add_note(figure, note)
    figure.tight_layout()
    return figure


def noise_sweep(
    sweep: NoiseSweep, marks: Sequence[tuple[float, float, str]] = (), note: str = ""
) -> plt.Figure:
    """Left: the N from which MS is best over (D_v, hidden noise); right: v_SS / v_I.

    ``marks`` are (sensor noise, hidden noise, label) points to annotate (e.g. the paper's).
    The contour on the right is v_SS = v_I: beyond it SS is not even the low-variance choice.

    Parameters
    ----------
    sweep : NoiseSweep
        The closed forms over the grid of D_v and (B_w)_22.
    marks : sequence of (float, float, str)
        (sensor noise, hidden noise, label) points to annotate.
    note : str
        A line printed below the figure (e.g. the Monte Carlo scale); none when empty.

    Returns
    -------
    matplotlib.figure.Figure
        Two panels.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> sweep = ms.noise_sweep(0.75, 2, [0.5, 1.0], [0.5, 1.0])
    >>> figure = ms.plot.noise_sweep(sweep, marks=[(0.5, 0.5, "here")])
    >>> len(figure.axes)  # two panels and their colour bars
    4
    >>> plt.close(figure)
    """
    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.9))
    x, y = sweep.sensor_noise, sweep.hidden_noise
    image = left.pcolormesh(x, y, np.log10(sweep.multi_step_from.T), shading="nearest")
    figure.colorbar(image, ax=left, label=r"$\log_{10}$ (N from which MS is best)")
    ratio = sweep.reducible_error["SS"] / sweep.reducible_error["I"]
    image = right.pcolormesh(x, y, ratio.T, shading="nearest", cmap="coolwarm", vmin=0, vmax=2)
    figure.colorbar(image, ax=right, label=r"$v_{SS}\,/\,v_{I}$")
    right.contour(x, y, ratio.T, levels=[1.0], colors="k", linewidths=1.2)
    for ax in (left, right):
        for sensor, hidden, label in marks:
            ax.plot([sensor], [hidden], "k*", ms=9)
            ax.annotate(
                label,
                (sensor, hidden),
                textcoords="offset points",
                xytext=(-6, 6),
                ha="right",
                fontsize=8,
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("sensor noise $D_v$")
        ax.set_ylabel(r"noise on the hidden state, $(B_w)_{22}$")
    left.set_title(f"$a = {sweep.a}$, $H = {sweep.horizon}$", fontsize=10)
    right.set_title("is SS the low-variance choice?", fontsize=10)
    _add_note(figure, note)
    figure.tight_layout()
    return figure


def real_series_losses(summary: dict) -> plt.Figure:
    """The out-of-sample H-step loss against N on each real series, beside its model's.

    Per series: the data's mean loss of SS, I and MS on the forecast times every N shares,
    with +-1 standard error of the calibrated group test (markers), and the expected loss of
    the model identified from the whole series by simulation, with each window centred by its
    own mean (solid) and with the mean known (dotted), from the summary of
    ``msbook reproduce real-series``.

    Parameters
    ----------
    summary : dict
        The summary of ``msbook reproduce real-series``, with one entry per series under
        ``"series"``.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per series, side by side.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> entry = {"mean": 1.0, "standard_error": 0.1}
    >>> row = {key: {x: entry for x in ("SS", "I", "MS")}
    ...        for key in ("data", "estimated_mean", "known_mean")}
    >>> levels = {"by_N": {"50": row, "100": row}}
    >>> figure = ms.plot.real_series_losses({"series": {"treering": {"levels": levels}}})
    >>> len(figure.axes), figure.axes[0].get_title()
    (1, 'treering')
    >>> plt.close(figure)
    """
    names = list(summary["series"])
    figure, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.6))
    for ax, name in zip(np.atleast_1d(axes), names, strict=True):
        levels = summary["series"][name]["levels"]["by_N"]
        lengths = np.array([int(n) for n in levels])
        for offset, x in zip((0.97, 1.0, 1.03), ESTIMATORS, strict=True):
            data = [levels[str(n)]["data"][x] for n in lengths]
            error = [np.nan if d["standard_error"] is None else d["standard_error"] for d in data]
            ax.errorbar(
                lengths * offset,
                [d["mean"] for d in data],
                yerr=error,
                fmt="o",
                ms=3.5,
                color=COLORS[x],
                label=f"{x}, out of sample",
            )
            for key, style in (("estimated_mean", "-"), ("known_mean", ":")):
                model = [levels[str(n)][key][x]["mean"] for n in lengths]
                ax.plot(lengths, model, style, lw=1.2, color=COLORS[x], alpha=0.8)
        ax.set_xscale("log")
        ax.minorticks_off()
        ax.set_xticks(lengths, [str(n) for n in lengths], fontsize=7)
        ax.set_xlabel("window length N")
        ax.set_title(f"{name}")
    np.atleast_1d(axes)[0].set_ylabel("H-step loss")
    np.atleast_1d(axes)[0].legend(
        fontsize=7,
        title="the whole-series model by simulation:\nsolid: mean estimated; dotted: known",
        title_fontsize=7,
    )
    figure.tight_layout()
    return figure


def tie_test_calibration(calibration: dict) -> plt.Figure:
    """The rejection rate of a tie by the calibrated test and the old rule, per N and design.

    Per series: the share of simulated series whose paired test rejects a true tie at the
    nominal 5 % (markers, ±1 standard error of the share), for the designs the chapter tests,
    beside the old rule (more than 3 Newey-West standard errors, nominally 0.27 %; open
    markers), with the band 3-7 % shaded; from ``tools/calibrate_clear.py``'s summary.

    Parameters
    ----------
    calibration : dict
        The summary of ``tools/calibrate_clear.py``.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per series, side by side.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> cell = {"tested": True, "N": 50, "rejection_rate": 0.05, "standard_error": 0.01,
    ...         "old_rule_rejection_rate": 0.2}
    >>> designs = {"first_half": [cell], "second_half": [dict(cell, N=100)]}
    >>> figure = ms.plot.tie_test_calibration({"results": {"treering": {"designs": designs}}})
    >>> len(figure.axes)
    1
    >>> plt.close(figure)
    """
    results = calibration["results"]
    figure, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 3.2), sharey=True)
    markers = {"first_half": "o", "second_half": "s"}
    for ax, (name, result) in zip(np.atleast_1d(axes), results.items(), strict=True):
        ax.axhspan(3, 7, color="0.9", zorder=0)
        for design, marker in markers.items():
            cells = [c for c in result["designs"][design] if c["tested"]]
            lengths = np.array([c["N"] for c in cells])
            rate = np.array([100 * c["rejection_rate"] for c in cells])
            error = np.array([100 * c["standard_error"] for c in cells])
            ax.errorbar(lengths, rate, yerr=error, fmt=marker, ms=4, color="C0", label=design)
            old = [100 * c["old_rule_rejection_rate"] for c in cells]
            ax.plot(lengths, old, marker, ms=4, mfc="none", color="C3")
        ax.set_xscale("log")
        ax.set_xlabel("window length N")
        ax.set_title(name)
    np.atleast_1d(axes)[0].set_ylabel("rejections of a tie (%)")
    np.atleast_1d(axes)[0].legend(
        fontsize=7, title="filled: group t-test; open: > 3 NW SE", title_fontsize=7
    )
    figure.tight_layout()
    return figure


def advice_policy(summary: dict) -> plt.Figure:
    """Following the advice against the best fixed choice in hindsight, per series and N.

    Per series: the mean out-of-sample loss of the policy (the advice formed at each decision
    time from the rows before it) less that of the best fixed predictor in hindsight, relative
    to the latter, with ±1 standard error of the calibrated group test, and the same for
    always-SS, always-I and always-MS (small markers), from the summary of
    ``msbook reproduce real-series``.

    Parameters
    ----------
    summary : dict
        The summary of ``msbook reproduce real-series``.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per series, side by side.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> row = {
    ...     "loss": {"SS": 1.02, "I": 1.0, "MS": 1.01},
    ...     "best_fixed": "I",
    ...     "policy_minus_best_fixed": {"mean": 0.005, "standard_error": 0.004},
    ... }
    >>> summary = {"series": {"treering": {"policy": {"50": row, "100": row}}}}
    >>> figure = ms.plot.advice_policy(summary)
    >>> len(figure.axes)
    1
    >>> plt.close(figure)
    """
    names = list(summary["series"])
    figure, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.2))
    for ax, name in zip(np.atleast_1d(axes), names, strict=True):
        policy = summary["series"][name]["policy"]
        lengths = np.array([int(n) for n in policy])
        best = np.array([policy[str(n)]["loss"][policy[str(n)]["best_fixed"]] for n in lengths])
        test = [policy[str(n)]["policy_minus_best_fixed"] for n in lengths]
        excess = np.array([np.nan if t["mean"] is None else t["mean"] for t in test]) / best
        error = np.array(
            [np.nan if t["standard_error"] is None else t["standard_error"] for t in test]
        )
        ax.axhline(0, color="0.6", lw=0.8)
        ax.errorbar(
            lengths,
            100 * excess,
            yerr=100 * error / best,
            fmt="o",
            color="k",
            label="following the advice",
        )
        for x in ESTIMATORS:
            fixed = np.array([policy[str(n)]["loss"][x] for n in lengths]) / best - 1
            ax.plot(lengths, 100 * fixed, "_", ms=9, mew=2, color=COLORS[x], label=f"always {x}")
        ax.set_xscale("log")
        ax.minorticks_off()
        ax.set_xticks(lengths, [str(n) for n in lengths], fontsize=7)
        ax.set_xlabel("window length N")
        ax.set_title(name)
    np.atleast_1d(axes)[0].set_ylabel("loss above the best fixed choice (%)")
    np.atleast_1d(axes)[0].legend(fontsize=7)
    figure.tight_layout()
    return figure


def forecast_intervals(history: np.ndarray, forecast: Forecast, rows: int = 60) -> plt.Figure:
    """The last rows of a series and its forecast of the next H rows, with shaded intervals.

    Per output: the series' last ``rows`` rows (black), the point forecast of rows T..T+H-1
    (the predictor's colour) and its intervals (shaded, the wider level lighter), from a
    :class:`~msbook.experiments.forecasting.Forecast` of
    :func:`~msbook.experiments.forecasting.forecast_series` on that series.

    Parameters
    ----------
    history : numpy.ndarray, shape (T, d_y) or (T,)
        The series the forecast continues, y_0..y_{T-1}.
    forecast : Forecast
        Its forecast of rows T..T+H-1 (``mean``, ``lower`` and ``upper`` at each level).
    rows : int
        The last rows of the series to draw.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per output, one above the other, the rows on the horizontal axis.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> y = np.zeros((400, 1))
    >>> noise = ms.random_generator(0).standard_normal(400)
    >>> for t in range(1, 400):
    ...     y[t] = 0.8 * y[t - 1] + noise[t]
    >>> forecast = ms.forecast_series(y, horizon=3, length=200, predictor="MS")
    >>> figure = ms.plot.forecast_intervals(y, forecast, rows=30)
    >>> len(figure.axes), len(figure.axes[0].collections)  # one band per level
    (1, 2)
    >>> plt.close(figure)
    """
    history = np.asarray(history, dtype=float)
    history = history[:, None] if history.ndim == 1 else history
    samples, horizon = history.shape[0], forecast.mean.shape[0]
    shown = np.arange(max(samples - rows, 0), samples)
    ahead = np.arange(samples, samples + horizon)
    outputs = len(forecast.output_names)
    figure, axes = plt.subplots(outputs, 1, figsize=(6.4, 2.4 * outputs + 0.6), squeeze=False)
    color = COLORS.get(forecast.predictor, "C0")
    levels = sorted(forecast.levels, reverse=True)  # the widest first, underneath
    for j, (ax, name) in enumerate(zip(axes[:, 0], forecast.output_names, strict=True)):
        ax.plot(shown, history[shown, j], color="k", lw=1, label="recorded")
        for shade, level in zip(np.linspace(0.18, 0.4, len(levels)), levels, strict=True):
            ax.fill_between(
                ahead,
                forecast.lower[level][:, j],
                forecast.upper[level][:, j],
                color=color,
                alpha=shade,
                lw=0,
                label=f"{level} % interval",
            )
        ax.plot(ahead, forecast.mean[:, j], "o-", ms=3.5, color=color, label="forecast")
        ax.axvline(samples - 0.5, color="0.6", lw=0.8, ls=":")
        ax.set_ylabel(name)
    axes[-1, 0].set_xlabel("row")
    chosen = "as given" if forecast.decided_by == "user" else f"advised by {forecast.decided_by}"
    axes[0, 0].set_title(
        f"{forecast.predictor} ({chosen}), {forecast.interval_method} intervals, "
        f"N = {forecast.length}",
        fontsize=9,
    )
    axes[0, 0].legend(fontsize=7, loc="upper left")
    figure.tight_layout()
    return figure


_COVERAGE_MARKERS = {"SS": "o", "I": "s", "MS": "^"}
"""The marker of each predictor in :func:`interval_coverage`."""


def interval_coverage(
    summary: dict, bands: dict | None = None, standard_errors: float = 1.0
) -> plt.Figure:
    """The out-of-sample coverage of the intervals per horizon step, beside the nominal level.

    Per series (column) and level (row): each predictor's share of realised values inside its
    past-only interval at each step k (markers, the predictor's colour), with bars of
    ``standard_errors`` standard errors of the group test, the nominal level (dashed) and
    ``bands`` (shaded); from the summary of ``msbook reproduce forecast-coverage``. A series
    of several outputs has one marker per output at each step, side by side in the order of
    its ``outputs``.

    Parameters
    ----------
    summary : dict
        The summary of ``msbook reproduce forecast-coverage``: "parts", one per series and
        predictor, each with "series", "predictor", "outputs" and "by_level" (per level, a
        string, "coverage" and "standard_error" as lists over steps of lists over outputs).
    bands : dict of level to (float, float), optional
        The coverage to shade at each level, as shares (e.g.
        :data:`msbook.experiments.forecasting.COVERAGE_BANDS`); by default none.
    standard_errors : float
        The bars' half-width, in standard errors.

    Returns
    -------
    matplotlib.figure.Figure
        One row of panels per level, one column per series.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> import msbook as ms
    >>> level = {"coverage": [[0.81], [0.79]], "standard_error": [[0.02], [0.03]]}
    >>> part = {"series": "treering", "outputs": ["treering"], "by_level": {"80": level}}
    >>> parts = [dict(part, predictor=x) for x in ("SS", "I", "MS")]
    >>> figure = ms.plot.interval_coverage({"parts": parts}, bands={80: (0.77, 0.83)})
    >>> len(figure.axes), len(figure.axes[0].containers)  # one set of bars per predictor
    (1, 3)
    >>> plt.close(figure)
    """
    parts = summary["parts"]
    names = list(dict.fromkeys(part["series"] for part in parts))
    levels = sorted({level for part in parts for level in part["by_level"]}, key=float)
    shaded = {float(level): band for level, band in (bands or {}).items()}
    figure, axes = plt.subplots(
        len(levels),
        len(names),
        figsize=(4.2 * len(names), 2.8 * len(levels) + 0.4),
        sharey="row",
        squeeze=False,
    )
    for part in parts:
        column = names.index(part["series"])
        offset = 0.25 * (ESTIMATORS.index(part["predictor"]) - 1)
        outputs = len(part["outputs"])
        spread = 0.06 * (np.arange(outputs) - (outputs - 1) / 2)
        for row, level in enumerate(levels):
            ax = axes[row, column]
            entry = part["by_level"][level]
            coverage = 100 * np.asarray(entry["coverage"], dtype=float)
            error = np.array(
                [
                    [np.nan if e is None else 100 * e for e in step]
                    for step in entry["standard_error"]
                ]
            )
            steps = np.arange(1, coverage.shape[0] + 1)
            for j in range(outputs):
                ax.errorbar(
                    steps + offset + spread[j],
                    coverage[:, j],
                    yerr=standard_errors * error[:, j],
                    fmt=_COVERAGE_MARKERS[part["predictor"]],
                    ms=3.5,
                    lw=0.9,
                    color=COLORS[part["predictor"]],
                    label=part["predictor"] if j == 0 else None,
                )
    for row, level in enumerate(levels):
        for column, name in enumerate(names):
            ax = axes[row, column]
            if float(level) in shaded:
                low, high = shaded[float(level)]
                ax.axhspan(100 * low, 100 * high, color="0.9", zorder=0)
            ax.axhline(float(level), color="0.4", lw=0.8, ls="--")
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.set_xlabel("horizon step k")
            outputs = next(p["outputs"] for p in parts if p["series"] == name)
            ax.set_title(name if len(outputs) < 2 else f"{name} ({', '.join(outputs)})")
        axes[row, 0].set_ylabel(f"inside the {level} % interval (%)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    axes[0, 0].legend(
        handles[: len(ESTIMATORS)],
        labels[: len(ESTIMATORS)],
        fontsize=7,
        title=f"bars: ±{standard_errors:g} SE",
        title_fontsize=7,
    )
    figure.tight_layout()
    return figure


DEPRECATED_NAMES = {
    "plot_fig1": "reducible_error_convergence",
    "plot_fig2": "bias_convergence",
    "plot_fig4": "closed_loop_cost_convergence",
    "plot_fig5": "closed_loop_stability",
    "plot_fig6": "loss_by_horizon",
    "plot_bias_by_horizon": "bias_gaps_by_horizon",
    "plot_scaled_excess": "reducible_error_panel",
    "plot_bias_convergence": "bias_convergence_panel",
    "plot_decision_maps": "decision_maps",
    "plot_control_constants": "control_constants",
    "plot_crossover_checks": "crossover_checks",
    "plot_expansion_ratios": "expansion_ratios",
    "plot_horizon_scaling": "horizon_scaling",
    "plot_noise_sweep": "noise_sweep",
    "plot_real_series": "real_series_losses",
    "plot_clear_calibration": "tie_test_calibration",
    "plot_policy": "advice_policy",
}
"""The deprecated names of the figures, each mapped to the name of what it draws."""


def _deprecated_alias(old: str, new: Callable[..., Any]) -> Callable[..., Any]:
    """``new`` under the deprecated name ``old``: a function that warns, then calls ``new``."""

    def alias(*args: Any, **kwargs: Any) -> Any:
        warnings.warn(
            f"msbook.experiments.plotting.{old} is deprecated: use msbook.plot.{new.__name__}",
            DeprecationWarning,
            stacklevel=2,
        )
        return new(*args, **kwargs)

    alias.__name__ = alias.__qualname__ = old
    alias.__doc__ = f"Deprecated: :func:`{new.__name__}`, which it calls after a warning."
    return alias


plot_fig1 = _deprecated_alias("plot_fig1", reducible_error_convergence)
plot_fig2 = _deprecated_alias("plot_fig2", bias_convergence)
plot_fig4 = _deprecated_alias("plot_fig4", closed_loop_cost_convergence)
plot_fig5 = _deprecated_alias("plot_fig5", closed_loop_stability)
plot_fig6 = _deprecated_alias("plot_fig6", loss_by_horizon)
plot_bias_by_horizon = _deprecated_alias("plot_bias_by_horizon", bias_gaps_by_horizon)
plot_scaled_excess = _deprecated_alias("plot_scaled_excess", reducible_error_panel)
plot_bias_convergence = _deprecated_alias("plot_bias_convergence", bias_convergence_panel)
plot_decision_maps = _deprecated_alias("plot_decision_maps", decision_maps)
plot_control_constants = _deprecated_alias("plot_control_constants", control_constants)
plot_crossover_checks = _deprecated_alias("plot_crossover_checks", crossover_checks)
plot_expansion_ratios = _deprecated_alias("plot_expansion_ratios", expansion_ratios)
plot_horizon_scaling = _deprecated_alias("plot_horizon_scaling", horizon_scaling)
plot_noise_sweep = _deprecated_alias("plot_noise_sweep", noise_sweep)
plot_real_series = _deprecated_alias("plot_real_series", real_series_losses)
plot_clear_calibration = _deprecated_alias("plot_clear_calibration", tie_test_calibration)
plot_policy = _deprecated_alias("plot_policy", advice_policy)
