"""Figures shared by the chapters and the full-scale runs (matplotlib).

Plotting draws results it is handed (``LossCurves``, ``ControlCurves``, ``HorizonCurves``,
closed-form constants); it computes nothing and imports no computing module (the result
types are imported for annotations only).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

if TYPE_CHECKING:
    from msbook.control import ControlCurves
    from msbook.montecarlo import HorizonCurves, LossCurves

COLORS = {"SS": "tab:blue", "I": "tab:green", "MS": "tab:red"}
ESTIMATORS = tuple(COLORS)  # "SS", "I", "MS": the drawing order
LABELS = {"SS": "single-step (SS)", "I": "intermediate (I)", "MS": "multi-step (MS)"}


def plot_scaled_excess(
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


def plot_fig1(
    panels: list[tuple[float, LossCurves, dict[str, float]]], note: str = ""
) -> plt.Figure:
    """Fig. 1: N E[excess loss] against N, one panel per value of a; ``note`` below."""
    return _panel_row(panels, plot_scaled_excess, note)


def plot_bias_convergence(
    ax: plt.Axes, curves: LossCurves, biases: dict[str, float], title: str = ""
) -> None:
    """One panel of Fig. 2: E[L(Ĝ_N)] - B(MS) with +-1 standard-error bands.

    Dashed lines are the irreducible errors B(·) - B(MS). Subtracting the common B(MS) makes
    the small gaps between the three limits visible.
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


def plot_fig2(
    panels: list[tuple[float, LossCurves, dict[str, float]]], note: str = ""
) -> plt.Figure:
    """Fig. 2: E[L(Ĝ_N)] - B(MS) against N, one panel per value of a; ``note`` below."""
    return _panel_row(panels, plot_bias_convergence, note)


def plot_bias_by_horizon(table: dict[str, np.ndarray], title: str = "") -> plt.Figure:
    """Fig. 3: the bias gaps B(SS) - B(MS) and B(I) - B(MS) against H, absolute and relative.

    ``table`` comes from :func:`msbook.bias.irreducible_errors_by_horizon`; a "SS (paper)"
    entry (Prop IV.2 as printed) is drawn dotted.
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


def plot_fig4(curves: ControlCurves, lqr_cost: float, note: str = "") -> plt.Figure:
    """Fig. 4: the clipped closed-loop cost of SS, I and MS above the LQR optimum, against N.

    Plotted as E[J̃(K(Ĝ_N))] - J* on log-log axes (±1 standard error), so that the decay
    after the first few hundred samples is visible next to the rare unstable fits at small N;
    the dotted guide has slope -1.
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


def plot_fig5(
    curves_by_a: dict[float, ControlCurves], population: dict, note: str = ""
) -> plt.Figure:
    """Fig. 5 plus stabilisation: mean closed-loop rho (left) and fraction with rho < 1 (right).

    ``population[a][name]`` holds the population-limit :class:`ClosedLoop` (dashed lines).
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


def plot_fig6(
    well_specified: HorizonCurves, misspecified: HorizonCurves, note: str = ""
) -> plt.Figure:
    """Fig. 6: prediction error against H, (a) well-specified, (b) misspecified.

    Top row: E L(Ĝ_N) of SS, I and MS with 95 % bands (1.96 standard errors over datasets)
    and the N -> infinity limits dashed. Bottom row: the paired differences I − SS and
    MS − SS over the same datasets, which show the ordering far more sharply.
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
