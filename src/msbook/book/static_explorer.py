"""Slider figures that work in the static HTML book, with no kernel and no network.

An ``ipywidgets.interact`` slider needs a running kernel to redraw. For the rendered book each
chapter precomputes its "vary a and H" explorer over a grid of the two parameters at build time, as
*data*: for every grid point a list of panels (the lines, markers, error bars and reference lines of
one plot, see :func:`panel` and :func:`series`). The page embeds that data with one range slider per
parameter (two, or more with :func:`precompute_grid`) and a small inline script that redraws the
panels as SVG when a slider moves. Nothing is loaded from anywhere. The same panels are drawn with
matplotlib by :func:`msbook.experiments.plotting.draw_panels` for the live explorer in Jupyter, so
both show one figure.
"""

from __future__ import annotations

import hashlib
import html
import itertools
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.colors import to_hex
from tqdm.auto import tqdm

__all__ = [
    "LEGEND_PLACES",
    "StaticExplorer",
    "panel",
    "precompute_explorer",
    "precompute_grid",
    "series",
]

LEGEND_PLACES = ("upper left", "upper right", "lower left", "lower right")
"""Where a panel's legend may go (:func:`panel`'s ``legend``)."""

_SCRIPT = """
(function () {
  var root = document.getElementById(%(uid)s);
  var data = JSON.parse(root.querySelector("script.msbook-explorer-data").textContent);
  var sliders = root.querySelectorAll("input.msbook-explorer-slider");
  var values = root.querySelectorAll("span.msbook-explorer-value");
  var figure = root.querySelector("div.msbook-explorer-figure");
  var NS = "http://www.w3.org/2000/svg";
  var W = 470, H = 310, L = 66, R = 14, T = 28, B = 46;
  function node(name, attrs, text) {
    var e = document.createElementNS(NS, name);
    for (var k in attrs) { e.setAttribute(k, attrs[k]); }
    if (text !== undefined) { e.textContent = text; }
    return e;
  }
  function ticks(lo, hi) {
    var span = hi - lo, step = Math.pow(10, Math.floor(Math.log10(span / 5)));
    var m = span / 5 / step;
    step *= m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10;
    var out = [];
    for (var t = Math.ceil(lo / step - 1e-9) * step; t <= hi + 1e-9 * span; t += step) {
      out.push(Math.abs(t) < 1e-9 * span ? 0 : t);
    }
    return out;
  }
  function label(t) { return String(Number(t.toPrecision(4))); }
  function range(panel, axis) {
    var lo = Infinity, hi = -Infinity;
    function see(v) { if (isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); } }
    panel.series.forEach(function (s) {
      s[axis].forEach(function (v, k) {
        var e = axis === "y" && s.yerr ? s.yerr[k] : 0;
        see(v - e); see(v + e);
      });
    });
    (axis === "x" ? panel.vlines : panel.hlines).forEach(see);
    var fixed = axis === "x" ? panel.xlim : panel.ylim;
    if (fixed) { return fixed; }
    if (hi - lo < 1e-12 * Math.max(1, Math.abs(hi))) { lo -= 0.5; hi += 0.5; }
    var pad = 0.05 * (hi - lo);
    return [lo - pad, hi + pad];
  }
  function draw(panel) {
    var svg = node("svg", {viewBox: "0 0 " + W + " " + H, width: W, height: H,
      "class": "msbook-explorer-panel", "font-family": "sans-serif", "font-size": 11});
    var xr = range(panel, "x"), yr = range(panel, "y");
    function sx(x) { return L + (x - xr[0]) / (xr[1] - xr[0]) * (W - L - R); }
    function sy(y) { return H - B - (y - yr[0]) / (yr[1] - yr[0]) * (H - T - B); }
    svg.appendChild(node("rect", {x: L, y: T, width: W - L - R, height: H - T - B,
      fill: "none", stroke: "#333"}));
    var xt = panel.xticks ? panel.xticks : ticks(xr[0], xr[1]).map(function (t) {
      return [t, label(t)]; });
    xt.forEach(function (t) {
      svg.appendChild(node("line", {x1: sx(t[0]), x2: sx(t[0]), y1: H - B, y2: H - B + 4,
        stroke: "#333"}));
      svg.appendChild(node("text", {x: sx(t[0]), y: H - B + 16, "text-anchor": "middle"}, t[1]));
    });
    ticks(yr[0], yr[1]).forEach(function (t) {
      svg.appendChild(node("line", {x1: L - 4, x2: L, y1: sy(t), y2: sy(t), stroke: "#333"}));
      svg.appendChild(node("text", {x: L - 6, y: sy(t) + 4, "text-anchor": "end"}, label(t)));
    });
    svg.appendChild(node("text", {x: (L + W - R) / 2, y: 18, "text-anchor": "middle",
      "font-size": 12}, panel.title));
    svg.appendChild(node("text", {x: (L + W - R) / 2, y: H - 8, "text-anchor": "middle"},
      panel.xlabel));
    svg.appendChild(node("text", {x: 14, y: (T + H - B) / 2, "text-anchor": "middle",
      transform: "rotate(-90 14 " + (T + H - B) / 2 + ")"}, panel.ylabel));
    var clip = node("g", {});
    panel.hlines.forEach(function (y) {
      clip.appendChild(node("line", {x1: L, x2: W - R, y1: sy(y), y2: sy(y), stroke: "#000",
        "stroke-width": 0.8}));
    });
    panel.vlines.forEach(function (x) {
      clip.appendChild(node("line", {x1: sx(x), x2: sx(x), y1: T, y2: H - B, stroke: "#666",
        "stroke-dasharray": "2,3"}));
    });
    panel.series.forEach(function (s) {
      var points = s.x.map(function (x, k) { return [sx(x), sy(s.y[k])]; })
        .filter(function (p) { return isFinite(p[0]) && isFinite(p[1]); });
      if (s.line && points.length > 1) {
        clip.appendChild(node("polyline", {points: points.map(function (p) {
          return p.join(","); }).join(" "), fill: "none", stroke: s.color, "stroke-width": 1.6,
          "stroke-dasharray": s.dash ? "5,3" : "none"}));
      }
      s.x.forEach(function (x, k) {
        if (s.yerr) {
          var lo = sy(s.y[k] - s.yerr[k]), hi = sy(s.y[k] + s.yerr[k]);
          clip.appendChild(node("line", {x1: sx(x), x2: sx(x), y1: lo, y2: hi, stroke: s.color}));
          [lo, hi].forEach(function (y) {
            clip.appendChild(node("line", {x1: sx(x) - 6, x2: sx(x) + 6, y1: y, y2: y,
              stroke: s.color}));
          });
        }
        if (s.marker) {
          clip.appendChild(node("circle", {cx: sx(x), cy: sy(s.y[k]), r: s.hollow ? 6 : 3,
            fill: s.hollow ? "none" : s.color, stroke: s.color}));
        }
      });
    });
    svg.appendChild(clip);
    var labelled = panel.series.filter(function (s) { return s.label; });
    var right = panel.legend.indexOf("right") >= 0, lower = panel.legend.indexOf("lower") >= 0;
    var lx = right ? W - R - 190 : L + 8;
    var ly = lower ? H - B - 8 - 15 * labelled.length : T + 6;
    labelled.forEach(function (s, k) {
      var y = ly + 15 * k + 8;
      svg.appendChild(node("line", {x1: lx, x2: lx + 18, y1: y, y2: y, stroke: s.color,
        "stroke-width": 2, "stroke-dasharray": s.dash ? "5,3" : "none"}));
      svg.appendChild(node("text", {x: lx + 24, y: y + 4, "font-size": 10}, s.label));
    });
    return svg;
  }
  function redraw() {
    var picked = Array.prototype.map.call(sliders, function (s) { return Number(s.value); });
    var cell = data.panels, described = [];
    picked.forEach(function (k, axis) {
      cell = cell[k];
      values[axis].textContent = data.labels[axis][k];
      described.push(data.names[axis] + " = " + data.labels[axis][k]);
    });
    while (figure.firstChild) { figure.removeChild(figure.firstChild); }
    cell.forEach(function (panel) { figure.appendChild(draw(panel)); });
    figure.setAttribute("aria-label", data.alt + " (" + described.join(", ") + ")");
    root.setAttribute("data-selected", picked.join(","));
  }
  sliders.forEach(function (slider) { slider.addEventListener("input", redraw); });
  redraw();
})();
"""


def _rounded(values) -> list:
    """A JSON-ready list of floats at 6 significant digits (non-finite values as None)."""
    array = np.asarray(values, dtype=float).ravel()
    return [float(f"{v:.6g}") if np.isfinite(v) else None for v in array]


def series(
    x,
    y,
    color: str,
    label: str = "",
    *,
    line: bool = True,
    marker: bool = False,
    hollow: bool = False,
    dash: bool = False,
    yerr=None,
) -> dict:
    """One data series of a panel (a line, markers, and optional symmetric error bars).

    Every number is stored at 6 significant digits (non-finite ones as None).

    Parameters
    ----------
    x, y : array_like of float, shape (n,)
        The points.
    color : str
        Any matplotlib colour; it is stored as ``#rrggbb`` for the SVG page.
    label : str
        The legend entry; empty for none.
    line : bool
        Join the points by a line.
    marker : bool
        Mark each point.
    hollow : bool
        Mark each point by a large open circle (implies ``marker``).
    dash : bool
        Dash the line.
    yerr : array_like of float, shape (n,), optional
        Half-widths of symmetric error bars.

    Returns
    -------
    dict
        The series: ``x``, ``y``, ``color``, ``label``, ``line``, ``marker``, ``hollow``,
        ``dash`` and, with error bars, ``yerr``.

    Raises
    ------
    ValueError
        If ``x``, ``y`` (and ``yerr``) differ in length.
    """
    x, y, color = _rounded(x), _rounded(y), to_hex(color)
    if len(x) != len(y):
        raise ValueError(f"x and y differ in length ({len(x)} and {len(y)})")
    entry = {"x": x, "y": y, "color": color, "label": label, "line": line}
    entry.update(marker=marker or hollow, hollow=hollow, dash=dash)
    if yerr is not None:
        entry["yerr"] = _rounded(yerr)
        if len(entry["yerr"]) != len(y):
            raise ValueError("yerr and y differ in length")
    return entry


def panel(
    title: str,
    xlabel: str,
    ylabel: str,
    data_series: Sequence[dict],
    *,
    vlines: Sequence[float] = (),
    hlines: Sequence[float] = (),
    ylim: tuple[float, float] | None = None,
    xlim: tuple[float, float] | None = None,
    xticks: Sequence[tuple[float, str]] | None = None,
    legend: str = "upper left",
) -> dict:
    """One plot of an explorer: its series, reference lines, labels and axis limits.

    Parameters
    ----------
    title, xlabel, ylabel : str
        The plot's title and axis labels.
    data_series : sequence of dict
        Its series (:func:`series`).
    vlines, hlines : sequence of float
        Positions of vertical and horizontal reference lines.
    ylim, xlim : (float, float), optional
        Axis limits; automatic when None.
    xticks : sequence of (float, str), optional
        Tick positions and labels of the x axis; automatic when None.
    legend : str
        Where the legend goes, one of :data:`LEGEND_PLACES`.

    Returns
    -------
    dict
        The panel, as :func:`msbook.book.explorer_figures.draw_panels` and the static page
        draw it.

    Raises
    ------
    ValueError
        If ``legend`` is not one of :data:`LEGEND_PLACES`.
    """
    if legend not in LEGEND_PLACES:
        raise ValueError(f"legend must be one of {LEGEND_PLACES}, got {legend!r}")
    return {
        "title": title,
        "xlabel": xlabel,
        "ylabel": ylabel,
        "series": list(data_series),
        "vlines": _rounded(vlines),
        "hlines": _rounded(hlines),
        "ylim": None if ylim is None else _rounded(ylim),
        "xlim": None if xlim is None else _rounded(xlim),
        "xticks": None if xticks is None else [[float(p), str(t)] for p, t in xticks],
        "legend": legend,
    }


@dataclass
class StaticExplorer:
    """Precomputed panels on a grid of two (or more) parameters, one slider per parameter.

    Parameters
    ----------
    names : tuple of str
        The parameters (e.g. ``("a", "H")``).
    labels : tuple of list of str
        The grid values as displayed, per parameter.
    panels : nested lists of list of dict
        ``panels[i][j]...``: the panels (see :func:`panel`) at the i-th value of the first
        parameter, the j-th of the second, and so on.
    initial : tuple of int
        The grid position shown first.
    alt : str
        Description of the figure (its ARIA label).
    """

    names: tuple[str, ...]
    labels: tuple[list[str], ...]
    panels: list
    initial: tuple[int, ...]
    alt: str

    def _repr_html_(self) -> str:
        data = {"labels": self.labels, "panels": self.panels, "names": self.names}
        data["alt"] = self.alt
        payload = json.dumps(data, separators=(",", ":"))
        uid = f"msbook-explorer-{hashlib.sha256(payload.encode()).hexdigest()[:12]}"
        controls = "".join(
            f'<label style="margin-right:2em">{html.escape(name)} = '
            f'<span class="msbook-explorer-value">{html.escape(labels[start])}</span> '
            f'<input type="range" class="msbook-explorer-slider" aria-label="{html.escape(name)}"'
            f' min="0" max="{len(labels) - 1}" step="1" value="{start}"></label>'
            for name, labels, start in zip(self.names, self.labels, self.initial, strict=True)
        )
        payload = payload.replace("</", "<\\/")
        return (
            f'<div class="msbook-explorer" id="{uid}">'
            f'<div class="msbook-explorer-controls">{controls}</div>'
            f'<div class="msbook-explorer-figure" role="img" style="display:flex;flex-wrap:wrap"'
            f' aria-label="{html.escape(self.alt)}"></div>'
            f'<script type="application/json" class="msbook-explorer-data">{payload}</script>'
            f"<script>{_SCRIPT % {'uid': json.dumps(uid)}}</script></div>"
        )


def precompute_explorer(
    panels: Callable[[float, int], list[dict]],
    first_values: Sequence[float],
    horizons: Sequence[int],
    names: tuple[str, str] = ("a", "H"),
    initial: tuple[float, int] | None = None,
    alt: str = "figure",
    progress: bool = False,
) -> StaticExplorer:
    """Compute ``panels(value, H)`` for every pair of the grid and wrap them with two sliders.

    Parameters
    ----------
    panels : callable
        ``panels(value, horizon) -> list of panel dicts`` (the chapter's explorer figure).
    first_values : sequence of float
        Grid of the first parameter (a, or mu = lambda).
    horizons : sequence of int
        Grid of H.
    names : (str, str)
        Slider labels.
    initial : (value, H), optional
        The pair shown first (default: the first of each grid); must lie on the grid.
    alt : str
        Description of the figure.
    progress : bool
        Show a progress bar over the grid.

    Returns
    -------
    StaticExplorer
        The panels at every grid point, shown in the static page with one slider per
        parameter.
    """
    return precompute_grid(panels, (first_values, horizons), names, initial, alt, progress)


def precompute_grid(
    panels: Callable[..., list[dict]],
    grids: Sequence[Sequence[float]],
    names: Sequence[str],
    initial: Sequence[float] | None = None,
    alt: str = "figure",
    progress: bool = False,
) -> StaticExplorer:
    """Compute ``panels(*values)`` at every point of a grid of any number of parameters.

    Parameters
    ----------
    panels : callable
        ``panels(v_1, ..., v_k) -> list of panel dicts``.
    grids : sequence of k sequences
        The values of each parameter (integers are labelled without a decimal point).
    names : sequence of k str
        Slider labels.
    initial : sequence of k values, optional
        The point shown first (default: the first of each grid); must lie on the grid.
    alt, progress
        As for :func:`precompute_explorer`.

    Returns
    -------
    StaticExplorer
        The panels at every grid point, shown in the static page with one slider per
        parameter.
    """
    grids = [list(values) for values in grids]
    names = tuple(names)
    if not grids or any(not values for values in grids):
        raise ValueError("every grid needs at least one value")
    if len(names) != len(grids):
        raise ValueError(f"{len(grids)} grids but {len(names)} names")
    start = tuple(0 for _ in grids)
    if initial is not None:
        initial = tuple(initial)
        if len(initial) != len(grids) or any(
            value not in values for value, values in zip(initial, grids, strict=True)
        ):
            raise ValueError(f"initial {initial} is not on the grid")
        start = tuple(values.index(value) for value, values in zip(initial, grids, strict=True))
    points = list(itertools.product(*(range(len(values)) for values in grids)))
    flat = {}
    for index in tqdm(points, desc="precomputing the explorer", disable=not progress):
        flat[index] = panels(*(values[k] for values, k in zip(grids, index, strict=True)))

    def nest(prefix: tuple[int, ...]) -> list:
        if len(prefix) == len(grids):
            return flat[prefix]
        return [nest((*prefix, k)) for k in range(len(grids[len(prefix)]))]

    labels = tuple(
        [str(value) if isinstance(value, (int, np.integer)) else f"{value:g}" for value in values]
        for values in grids
    )
    return StaticExplorer(names, labels, nest(()), start, alt)
