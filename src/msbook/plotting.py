"""Figures shared by the chapters and the full-scale runs (matplotlib)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from msbook.asymptotics import (
    multi_step_reducible_error,
    reducible_errors_by_horizon,
    single_step_reducible_error,
)
from msbook.montecarlo import ESTIMATORS, LossCurves
from msbook.systems import scalar_system, well_specified_system

COLORS = {"SS": "tab:blue", "I": "tab:green", "MS": "tab:red"}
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
    ax.set_ylim(0, max(top, np.nanmax(curves.scaled_mean("MS")[curves.lengths > 100]) * 1.1))


def plot_fig1(
    panels: list[tuple[float, LossCurves, dict[str, float]]], note: str = ""
) -> plt.Figure:
    """Fig. 1: one panel per value of a, sharing a legend; ``note`` is printed below."""
    figure, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6), sharey=False)
    axes = np.atleast_1d(axes)
    for ax, (a, curves, reducible) in zip(axes, panels, strict=True):
        plot_scaled_excess(ax, curves, reducible, title=f"$a = {a}$, $H = {curves.horizon}$")
    axes[0].legend(loc="upper right", fontsize=8)
    if note:
        figure.text(0.5, -0.02, note, ha="center", va="top", fontsize=8, color="0.3")
    figure.tight_layout()
    return figure


def efficiency_ratio_by_a(a_values: np.ndarray, horizon: int) -> dict[str, np.ndarray]:
    """SS / MS reducible-error ratio against a, for the scalar and the 2-D paper system."""
    ratios = {"scalar": [], "2-D": []}
    for a in a_values:
        for label, system in (("scalar", scalar_system(a)), ("2-D", well_specified_system(a))):
            ratio = single_step_reducible_error(system, horizon) / multi_step_reducible_error(
                system, horizon
            )
            ratios[label].append(ratio)
    return {label: np.array(values) for label, values in ratios.items()}


def plot_explorer(a: float, horizon: int) -> plt.Figure:
    """The chapter's "vary a and H" figure.

    Left: the closed-form reducible errors of SS, I and MS for horizons 1..H of the 2-D
    system. Right: the efficiency ratio SS / MS against a for the scalar and the 2-D system
    at horizon H, with the chosen a marked.
    """
    system = well_specified_system(a)
    by_horizon = reducible_errors_by_horizon(system, horizon)
    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.6))
    horizons = np.arange(1, horizon + 1)
    for name in ESTIMATORS:
        left.plot(horizons, by_horizon[name], marker="o", color=COLORS[name], label=LABELS[name])
    left.set_xlabel("horizon $H$")
    left.set_ylabel(r"$\lim_N N\,\mathbf{E}[L(\hat G_N) - L(G^\star)]$")
    left.set_title(f"2-D system, $a = {a:.2f}$")
    left.legend(fontsize=8)
    a_values = np.linspace(0.0, 0.98, 50)
    ratios = efficiency_ratio_by_a(a_values, horizon)
    right.plot(a_values, ratios["scalar"], label="scalar $x_{t+1} = a x_t + w_t$")
    right.plot(a_values, ratios["2-D"], label="2-D system of Fig. 1")
    right.axvline(a, color="0.4", linestyle=":")
    right.set_ylim(0, 1.05)
    right.set_xlabel("$a$")
    right.set_ylabel("SS / MS reducible error")
    right.set_title(f"efficiency ratio at $H = {horizon}$")
    right.legend(fontsize=8, loc="lower right")
    figure.tight_layout()
    return figure
