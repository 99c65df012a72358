"""The explorers' figures: panels built from :mod:`msbook.book.explorers`' data.

Each chapter's explorer is a list of panels (:func:`msbook.book.static_explorer.panel`),
drawn as SVG in the static page and by :func:`draw_panels` in Jupyter, so both show one
figure.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import matplotlib.pyplot as plt
import numpy as np

from msbook.book.explorers import (
    ControlExplorer,
    MisspecifiedExplorer,
    NonlinearExplorer,
    WellSpecifiedExplorer,
    WhichPredictorExplorer,
)
from msbook.book.static_explorer import panel, series
from msbook.experiments.plotting import COLORS, LABELS
from msbook.models.predictors import ESTIMATORS

__all__ = [
    "control_panels",
    "draw_panels",
    "live_explorer",
    "misspecified_panels",
    "nonlinear_panels",
    "well_specified_panels",
    "which_predictor_panels",
]


def well_specified_panels(data: WellSpecifiedExplorer) -> list[dict]:
    """Left: the reducible errors of SS, I, MS for H = 1..H; right: SS / MS against a.

    Parameters
    ----------
    data : WellSpecifiedExplorer
        The explorer's data at (a, H).

    Returns
    -------
    list of dict
        The two panels (:func:`msbook.book.static_explorer.panel`).
    """
    horizons = np.arange(1, data.horizon + 1)
    left = panel(
        f"2-D system, a = {data.a:.2f}",
        "horizon H",
        "lim N·E[L(Ĝ_N) − L(G*)]",
        [
            series(horizons, data.by_horizon[name], COLORS[name], LABELS[name], marker=True)
            for name in ESTIMATORS
        ],
    )
    right = panel(
        f"efficiency ratio at H = {data.horizon}",
        "a",
        "SS / MS reducible error",
        [
            series(data.a_values, data.ratios["scalar"], COLORS["SS"], "scalar x₊ = a x + w"),
            series(data.a_values, data.ratios["2-D"], "#ff7f0e", "2-D system of Fig. 1"),
        ],
        vlines=[data.a],
        ylim=(0, 1.05),
        legend="lower left",
    )
    return [left, right]


def misspecified_panels(data: MisspecifiedExplorer) -> list[dict]:
    """Left: B(SS) − B(MS) and B(I) − B(MS) for H = 1..H; right: rho(G_y) and rho(A) against a.

    Parameters
    ----------
    data : MisspecifiedExplorer
        The explorer's data at (a, H).

    Returns
    -------
    list of dict
        The two panels (:func:`msbook.book.static_explorer.panel`).
    """
    horizons = np.arange(1, data.horizon + 1)
    left = panel(
        f"partially observed system, a = {data.a:.2f}",
        "horizon H",
        "B(·) − B(MS)",
        [
            series(horizons, data.gaps[name], COLORS[name], LABELS[name], marker=True)
            for name in ("SS", "I")
        ],
    )
    right = panel(
        "spectral radius",
        "a",
        "spectral radius",
        [
            series(data.a_values, data.single_step_radius, COLORS["SS"], "ρ(G_y), single-step"),
            series(data.a_values, data.state_radius, "#ff7f0e", "ρ(A)"),
        ],
        vlines=[data.a],
        ylim=(0, 1.05),
        legend="lower right",
    )
    return [left, right]


def control_panels(data: ControlExplorer) -> list[dict]:
    """rho(A + B K C) of the population-limit controllers: against H at a, and against a at H.

    Parameters
    ----------
    data : ControlExplorer
        The explorer's data at (a, H).

    Returns
    -------
    list of dict
        The two panels (:func:`msbook.book.static_explorer.panel`).
    """
    left = panel(
        f"a = {data.a:.2f}",
        "horizon H",
        "ρ(A + BKC), population limit",
        [
            series(data.horizons, data.by_horizon[name], COLORS[name], LABELS[name], marker=True)
            for name in ESTIMATORS
        ],
        hlines=[1.0],
    )
    right = panel(
        f"H = {data.horizon}",
        "a",
        "ρ(A + BKC), population limit",
        [series(data.a_values, data.by_a[name], COLORS[name], name) for name in ESTIMATORS],
        hlines=[1.0],
        vlines=[data.a],
        legend="lower right",
    )
    return [left, right]


def nonlinear_panels(data: NonlinearExplorer) -> list[dict]:
    """Paired differences I − SS and MS − SS with 95 % intervals and their N → ∞ limits.

    Parameters
    ----------
    data : NonlinearExplorer
        The explorer's data at (mu = lambda, H).

    Returns
    -------
    list of dict
        One panel per setting (:func:`msbook.book.static_explorer.panel`).
    """
    panels = []
    for title, differences in data.settings.items():
        entries = []
        for position, name in enumerate(("I", "MS")):
            mean, error, limit = differences[name]
            label = f"{name} − SS, N = {data.length}"
            entries.append(
                series(
                    [position],
                    [mean],
                    COLORS[name],
                    label,
                    line=False,
                    marker=True,
                    yerr=[1.96 * error],
                )
            )
            entries.append(
                series(
                    [position],
                    [limit],
                    COLORS[name],
                    f"{name} − SS, N → ∞",
                    line=False,
                    hollow=True,
                )
            )
        panels.append(
            panel(
                f"{title}, μ = λ = {data.mu:.2f}, H = {data.horizon}",
                "",
                "loss difference",
                entries,
                hlines=[0.0],
                xlim=(-0.6, 1.6),
                xticks=[(0, "I − SS"), (1, "MS − SS")],
            )
        )
    return panels


def which_predictor_panels(data: WhichPredictorExplorer, length: float) -> list[dict]:
    """Left: E L - B(MS) against log10 N at (a, H); right: the regret of each against H at N.

    Parameters
    ----------
    data : WhichPredictorExplorer
        The explorer's data at (a, H).
    length : float
        The dataset length N of the right panel (marked in the left one).

    Returns
    -------
    list of dict
        The two panels (:func:`msbook.book.static_explorer.panel`).
    """
    exponents = np.log10(data.lengths)
    decades = [(k, f"{10**k:,}") for k in range(int(exponents[0]), int(exponents[-1]) + 1)]
    floor = min(np.min(data.excess[name]) for name in ESTIMATORS)
    top = max(data.excess[name][np.searchsorted(data.lengths, 100)] for name in ESTIMATORS)
    left = panel(
        f"a = {data.a:.2f}, H = {data.horizon}: predicted E L(Ĝ_N) − B(MS)",
        "dataset length N (log scale)",
        "B(X) + v_X / N − B(MS)",
        [series(exponents, data.excess[name], COLORS[name], LABELS[name]) for name in ESTIMATORS],
        vlines=[np.log10(length)],
        xticks=decades,
        ylim=(min(0.0, floor), max(1.1 * top, 1e-9)),
        legend="upper right",
    )
    regret = data.relative_regret(length)
    right = panel(
        f"a = {data.a:.2f}, N = {int(length):,}: loss above the best predictor",
        "horizon H",
        "E L(Ĝ_N) / min E L − 1 in %",
        [
            series(data.horizons, regret[name], COLORS[name], LABELS[name], marker=True)
            for name in ESTIMATORS
        ],
        vlines=[data.horizon],
        hlines=[0.0],
    )
    return [left, right]


def draw_panels(panels: list[dict]) -> plt.Figure:
    """Draw explorer panels (see :func:`msbook.book.static_explorer.panel`) side by side.

    Parameters
    ----------
    panels : list of dict
        The panels, one axes each, left to right.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (what the static page draws as SVG, drawn by matplotlib).
    """
    figure, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.4), squeeze=False)
    for ax, spec in zip(axes[0], panels, strict=True):
        for entry in spec["series"]:
            x = np.array(entry["x"], dtype=float)
            y = np.array(entry["y"], dtype=float)
            style = {"color": entry["color"], "label": entry["label"] or None}
            if entry.get("yerr") is not None:
                ax.errorbar(x, y, yerr=entry["yerr"], fmt="none", ecolor=entry["color"], capsize=6)
            if entry["line"]:
                ax.plot(
                    x,
                    y,
                    linestyle="--" if entry["dash"] else "-",
                    marker="o" if entry["marker"] else None,
                    **style,
                )
            elif entry["marker"]:
                face = "none" if entry["hollow"] else entry["color"]
                ax.plot(x, y, "o", mfc=face, markersize=10 if entry["hollow"] else 6, **style)
        for y in spec["hlines"]:
            ax.axhline(y, color="k", linewidth=0.8)
        for x in spec["vlines"]:
            ax.axvline(x, color="0.4", linestyle=":")
        if spec["ylim"] is not None:
            ax.set_ylim(*spec["ylim"])
        if spec["xlim"] is not None:
            ax.set_xlim(*spec["xlim"])
        if spec["xticks"] is not None:
            ax.set_xticks([p for p, _ in spec["xticks"]], [t for _, t in spec["xticks"]])
        ax.set_title(spec["title"], fontsize=10)
        ax.set_xlabel(spec["xlabel"])
        ax.set_ylabel(spec["ylabel"])
        ax.legend(fontsize=7, loc=spec["legend"])
    figure.tight_layout()
    return figure


def live_explorer(
    panels: Callable[..., list[dict]],
    first: tuple[str, float, float, float, float],
    horizon: tuple[int, int, int],
    third: tuple[str, float, Sequence[float]] | None = None,
):
    """A chapter's explorer under ipywidgets: sliders that redraw ``panels(value, H[, third])``.

    Parameters
    ----------
    panels : callable
        ``panels(value, H) -> list of panel dicts`` (what :func:`draw_panels` draws), or
        ``panels(value, H, third_value)`` with a third slider.
    first : (label, value, minimum, maximum, step)
        The first slider (a, or mu = lambda).
    horizon : (value, minimum, maximum)
        The H slider.
    third : (label, value, options), optional
        A third slider stepping through ``options`` (e.g. dataset lengths N).

    Returns
    -------
    What ``ipywidgets.interact`` returns (end the cell with ``;``). In the static book the
    precomputed explorer (:func:`msbook.book.static_explorer.precompute_explorer`) takes its
    place.
    """
    import ipywidgets as widgets

    label, value, minimum, maximum, step = first
    first_slider = widgets.FloatSlider(
        value=value,
        min=minimum,
        max=maximum,
        step=step,
        continuous_update=False,
        description=label,
    )
    horizon_slider = widgets.IntSlider(
        value=horizon[0],
        min=horizon[1],
        max=horizon[2],
        step=1,
        continuous_update=False,
        description="H",
    )
    if third is None:

        def explore(value: float, H: int) -> None:
            draw_panels(panels(value, H))
            plt.show()

        return widgets.interact(explore, value=first_slider, H=horizon_slider)
    third_label, third_value, options = third
    third_slider = widgets.SelectionSlider(
        options=list(options),
        value=third_value,
        continuous_update=False,
        description=third_label,
    )

    def explore_three(value: float, H: int, extra: float) -> None:
        draw_panels(panels(value, H, extra))
        plt.show()

    return widgets.interact(explore_three, value=first_slider, H=horizon_slider, extra=third_slider)
