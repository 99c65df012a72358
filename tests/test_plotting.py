"""Figures drawn from small synthetic result objects (matplotlib's Agg backend)."""

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

from msbook.experiments.control_checks import ControlCurves
from msbook.experiments.finite_n_checks import MonteCarloCurves
from msbook.experiments.montecarlo import HorizonCurves, LossCurves, mean_and_standard_error  # noqa: E402
from msbook.experiments.plotting import (  # noqa: E402
    CrossoverPanel,
    bias_convergence,
    bias_gaps_by_horizon,
    closed_loop_cost_convergence,
    closed_loop_stability,
    crossover_checks,
    decision_maps,
    expansion_ratios,
    horizon_scaling,
    loss_by_horizon,
    noise_sweep,
    reducible_error_convergence,
)
from msbook.theory.advice import DecisionMap, NoiseSweep  # noqa: E402
from msbook.theory.control import ClosedLoop  # noqa: E402
from msbook.theory.finite_sample import FiniteSampleConstants  # noqa: E402

NAMES = ("SS", "I", "MS")
LENGTHS = np.array([50, 200, 1000])


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _loss_curves(seed: int, horizon: int = 3) -> LossCurves:
    rng = np.random.default_rng(seed)
    values = {
        name: (k + 1) * rng.uniform(0.5, 1.5, (6, LENGTHS.size)) / LENGTHS
        for k, name in enumerate(NAMES)
    }
    return LossCurves(
        lengths=LENGTHS,
        values=values,
        converged=np.ones((6, LENGTHS.size), bool),
        horizon=horizon,
        seed=seed,
    )


def _bands(ax):
    return [c for c in ax.collections if isinstance(c, PolyCollection)]


def test_fig1_has_one_panel_per_a_with_curves_bands_and_limits():
    limits = {"SS": 1.0, "I": 2.0, "MS": 3.0}
    panels = [(0.5, _loss_curves(0), limits), (0.9, _loss_curves(1), limits)]
    figure = reducible_error_convergence(panels, note="a note")
    assert isinstance(figure, plt.Figure) and len(figure.axes) == 2
    for ax, (a, curves, _) in zip(figure.axes, panels, strict=True):
        lines = ax.get_lines()
        assert len(lines) == 6 and len(_bands(ax)) == 3  # 3 curves and 3 dashed limits
        np.testing.assert_allclose(lines[0].get_ydata(), LENGTHS * curves.mean("SS"))
        assert [line.get_ydata()[0] for line in lines[1::2]] == [1.0, 2.0, 3.0]
        assert ax.get_xscale() == "log" and f"a = {a}" in ax.get_title()
        top = max(4.8, 1.1 * np.nanmax(curves.scaled_mean("MS")[LENGTHS > 100]))
        assert ax.get_ylim() == pytest.approx((0, top))
    assert figure.axes[0].get_legend() is not None
    assert "a note" in [text.get_text() for text in figure.texts]


def test_fig2_subtracts_the_multi_step_bias():
    biases = {"SS": 2.3, "I": 2.1, "MS": 2.0}
    curves = _loss_curves(2)
    figure = bias_convergence([(0.75, curves, biases)])
    (ax,) = figure.axes
    lines = ax.get_lines()
    assert len(lines) == 6
    np.testing.assert_allclose(lines[4].get_ydata(), curves.mean("MS") - 2.0)
    assert lines[1].get_ydata()[0] == pytest.approx(0.3)
    assert ax.get_ylim() == pytest.approx((-0.15, 1.5))


@pytest.mark.parametrize("with_paper", [False, True])
def test_bias_by_horizon_draws_absolute_and_relative_gaps(with_paper):
    table = {"SS": np.array([1.2, 1.5, 1.9]), "I": np.array([1.1, 1.2, 1.3])}
    table["MS"] = np.array([1.0, 1.0, 1.1])
    if with_paper:
        table["SS (paper)"] = table["SS"] + 0.1
    figure = bias_gaps_by_horizon(table, title="gaps")
    left, right = figure.axes
    assert len(left.get_lines()) == len(right.get_lines()) == 2 + with_paper
    np.testing.assert_allclose(left.get_lines()[0].get_xdata(), [1, 2, 3])
    np.testing.assert_allclose(left.get_lines()[1].get_ydata(), [0.1, 0.2, 0.2])
    np.testing.assert_allclose(
        right.get_lines()[0].get_ydata(), 100 * (table["SS"] - table["MS"]) / table["MS"]
    )
    assert left.get_title() == "gaps"


def _control_curves(seed: int, lqr_cost: float) -> ControlCurves:
    rng = np.random.default_rng(seed)
    shape = (8, LENGTHS.size)
    radius = {name: rng.uniform(0.5, 1.1, shape) for name in NAMES}
    cost = {name: lqr_cost + rng.uniform(0.1, 2.0, shape) / LENGTHS for name in NAMES}
    return ControlCurves(
        lengths=LENGTHS,
        spectral_radius=radius,
        cost=cost,
        clipped_cost=cost,
        converged=np.ones(shape, bool),
        horizon=4,
        seed=seed,
    )


def test_fig4_is_log_log_above_the_lqr_cost_with_a_slope_guide():
    curves = _control_curves(0, lqr_cost=3.0)
    figure = closed_loop_cost_convergence(curves, lqr_cost=3.0)
    (ax,) = figure.axes
    lines = ax.get_lines()
    assert len(lines) == 4 and len(_bands(ax)) == 3
    np.testing.assert_allclose(lines[0].get_ydata(), curves.band("clipped_cost", "SS")[0] - 3.0)
    guide = lines[3].get_ydata()
    np.testing.assert_allclose(guide * LENGTHS, guide[-1] * LENGTHS[-1])  # proportional to 1/N
    assert ax.get_xscale() == ax.get_yscale() == "log"


def test_fig5_has_a_row_per_a_with_radii_and_stabilising_fractions():
    curves = {0.5: _control_curves(1, 3.0), 0.9: _control_curves(2, 3.0)}
    population = {
        a: {
            name: ClosedLoop(np.array(0.6 + 0.1 * k), np.array(1.0), np.array(1.0))
            for k, name in enumerate(NAMES)
        }
        for a in curves
    }
    figure = closed_loop_stability(curves, population, note="n")
    assert len(figure.axes) == 4
    for row, (a, data) in enumerate(curves.items()):
        left, right = figure.axes[2 * row], figure.axes[2 * row + 1]
        lines = left.get_lines()
        assert len(lines) == 7  # 3 means, 3 population limits, rho = 1
        np.testing.assert_allclose(lines[0].get_ydata(), data.band("spectral_radius", "SS")[0])
        assert lines[1].get_ydata()[0] == pytest.approx(0.6)
        assert len(right.containers) == 3
        fraction = right.containers[0].lines[0].get_ydata()
        np.testing.assert_allclose(fraction, (data.spectral_radius["SS"] < 1).mean(axis=0))
        assert f"a = {a}" in left.get_title()


def _horizon_curves(seed: int) -> HorizonCurves:
    rng = np.random.default_rng(seed)
    horizons = np.array([1, 2, 4, 8])
    values = {name: 1 + k + rng.uniform(0, 0.1, (5, 4)) for k, name in enumerate(NAMES)}
    limits = {name: np.full(4, 1.0 + k) for k, name in enumerate(NAMES)}
    return HorizonCurves(
        horizons=horizons,
        values=values,
        converged=np.ones((5, 4), bool),
        length=300,
        seed=seed,
        limits=limits,
    )


def test_fig6_has_losses_on_top_and_paired_differences_below():
    well, miss = _horizon_curves(0), _horizon_curves(1)
    figure = loss_by_horizon(well, miss)
    assert len(figure.axes) == 4
    top_left, top_right, bottom_left, bottom_right = figure.axes
    assert len(top_left.get_lines()) == len(top_right.get_lines()) == 6
    assert len(bottom_left.get_lines()) == 5  # 2 paired means, 2 limits, zero line
    np.testing.assert_allclose(top_right.get_lines()[0].get_ydata(), miss.mean("SS"))
    paired = bottom_left.get_lines()[0].get_ydata()
    np.testing.assert_allclose(paired, (well.values["I"] - well.values["SS"]).mean(axis=0))
    np.testing.assert_allclose(bottom_left.get_lines()[1].get_ydata(), np.ones(4))
    assert figure.texts  # the default note


def test_fig1_with_only_short_datasets_scales_to_all_of_them():
    """Every N <= 100: the y-limit falls back to all N instead of an empty selection."""
    short = np.array([20, 50, 80])
    rng = np.random.default_rng(5)
    values = {name: rng.uniform(0.5, 1.5, (4, short.size)) / short for name in NAMES}
    curves = LossCurves(short, values, np.ones((4, short.size), bool), horizon=3, seed=5)
    figure = reducible_error_convergence([(0.5, curves, {"SS": 1.0, "I": 2.0, "MS": 3.0})])
    top = max(4.8, 1.1 * np.nanmax(curves.scaled_mean("MS")))
    assert figure.axes[0].get_ylim() == pytest.approx((0, top))


def test_fig2_with_equal_biases_keeps_an_increasing_axis():
    """B(SS) = B(MS) (H = 1): no zoom, and no inverted or empty y-range."""
    figure = bias_convergence([(0.75, _loss_curves(3), {"SS": 2.0, "I": 2.0, "MS": 2.0})])
    low, high = figure.axes[0].get_ylim()
    assert low < high


def _constants() -> FiniteSampleConstants:
    """SS -> I at N* = 100, SS -> MS at 150, I -> MS at 300 (hand-made numbers)."""
    return FiniteSampleConstants(
        horizon=3,
        bias={"SS": 2.0, "I": 1.9, "MS": 1.8},
        first_order=dict.fromkeys(NAMES, 0.0),
        second_order={"SS": 10.0, "I": 20.0, "MS": 50.0},
        stationary_start=False,
    )


def _excess_curves(seed: int) -> MonteCarloCurves:
    rng = np.random.default_rng(seed)
    lengths = np.geomspace(20, 2000, 12).round()
    constants = _constants()
    losses = {
        name: constants.bias[name]
        + constants.reducible_error[name] / lengths * rng.uniform(0.8, 1.2, (8, lengths.size))
        for name in NAMES
    }
    zeros = {name: np.zeros((8, lengths.size)) for name in NAMES}
    return MonteCarloCurves(lengths, losses, zeros, constants.bias, np.zeros(lengths.size, int))


def test_decision_maps_colour_the_best_and_draw_the_crossovers():
    horizons, lengths = np.arange(1, 4), np.geomspace(10, 1000, 5)
    data = DecisionMap(
        horizons,
        lengths,
        np.array([[0, 0, 0, 0, 0], [0, 0, 1, 2, 2], [0, 1, 1, 2, 2]]),
        {
            "SS->I": np.array([np.nan, 80, 30]),
            "SS->MS": np.array([np.nan, 150, 200]),
            "I->MS": np.array([np.nan, 250, 300]),
        },
        np.array([50, 50, 50]),
        (),
    )
    figure = decision_maps([(0.5, data), (0.9, data)])
    assert len(figure.axes) == 2 and figure.axes[0].get_yscale() == "log"
    assert len(figure.axes[0].get_lines()) == 4  # three crossover curves and the reliable N
    assert figure.axes[1].get_legend() is not None


def test_crossover_checks_normalise_by_the_bias_gap():
    curves, constants = _excess_curves(0), _constants()
    differences = {
        f"{first}->{second}": mean_and_standard_error(curves.paired_difference(first, second))
        for first, second in constants.crossovers()
    }
    gaps = {f"{a}->{b}": constants.bias[a] - constants.bias[b] for a, b in constants.crossovers()}
    theory = {f"{a}->{b}": star for (a, b), star in constants.crossovers().items()}
    panel = CrossoverPanel(
        "system", curves.lengths, differences, gaps, theory, {"SS->I": (110.0, 5.0)}
    )
    figure = crossover_checks([panel])
    ax = figure.axes[0]
    dashed = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
    assert len(dashed) >= 3  # the theory's 1 - N*/N for each crossing pair
    expected = 1 - 100 / curves.lengths
    assert any(np.allclose(line.get_ydata(), expected) for line in dashed)
    drawn = next(line for line in ax.get_lines() if line.get_label() == "SS->MS")
    assert np.allclose(drawn.get_ydata(), differences["SS->MS"][0] / gaps["SS->MS"])
    assert len(_bands(ax)) == 3 and ax.get_xscale() == "log"


def test_expansion_ratios_are_relative_to_v():
    curves, constants = _excess_curves(1), _constants()
    scaled = {name: curves.scaled_excess(name) for name in NAMES}
    figure = expansion_ratios([("system", curves.lengths, scaled, constants.reducible_error, 200)])
    ax = figure.axes[0]
    first = ax.get_lines()[0]
    assert np.allclose(first.get_ydata(), scaled["SS"][0] / constants.reducible_error["SS"])
    assert np.allclose(first.get_xdata(), curves.lengths / 200)


def test_horizon_scaling_draws_values_and_guides():
    horizons = np.array([1, 2, 4, 8])
    values = {name: (k + 1.0) * horizons for k, name in enumerate(NAMES)}
    figure = horizon_scaling(
        [
            ("left", horizons, values, [("slope", horizons, 2.0 * horizons)]),
            ("right", horizons, values, []),
        ]
    )
    assert len(figure.axes) == 2 and len(figure.axes[0].get_lines()) == 4
    assert figure.axes[0].get_xscale() == figure.axes[0].get_yscale() == "log"


def test_noise_sweep_maps_and_marks():
    sensor, hidden = np.geomspace(0.1, 2, 4), np.geomspace(0.1, 2, 3)
    shape = (4, 3)
    sweep = NoiseSweep(
        0.75,
        5,
        sensor,
        hidden,
        {name: np.ones(shape) for name in NAMES},
        {"SS": np.linspace(0.5, 1.5, 12).reshape(shape), "I": np.ones(shape), "MS": np.ones(shape)},
        {},
        np.full(shape, 100.0),
    )
    figure = noise_sweep(sweep, marks=[(1.0, 1.0, "paper")])
    left, right = figure.axes[0], figure.axes[2]  # two colour bars in between
    assert left.get_xscale() == "log" and [t.get_text() for t in left.texts] == ["paper"]
    assert len(right.collections) >= 2  # the ratio map and its v_SS = v_I contour


def test_real_series_figure_draws_what_the_summary_holds():
    """One panel per series; per predictor its out-of-sample points at every N and the two
    model curves (mean estimated, mean known), at the summary's values."""
    import json
    from pathlib import Path

    from msbook.experiments.plotting import real_series_losses

    path = Path(__file__).parents[1] / "book" / "paper_scale" / "paper" / "real-series.json"
    summary = json.loads(path.read_text())
    figure = real_series_losses(summary)
    assert len(figure.axes) == len(summary["series"])
    for ax, result in zip(figure.axes, summary["series"].values(), strict=True):
        levels = result["levels"]["by_N"].values()
        lines = ax.get_lines()
        curves = [line for line in lines if line.get_linestyle() in ("-", ":")]
        estimated = [row["estimated_mean"]["MS"]["mean"] for row in levels]
        assert any(np.allclose(line.get_ydata(), estimated) for line in curves)
        known = [row["known_mean"]["SS"]["mean"] for row in levels]
        assert any(np.allclose(line.get_ydata(), known) for line in curves)
        points = [row["data"]["I"]["mean"] for row in levels]
        assert any(np.allclose(line.get_ydata(), points) for line in lines)
    plt.close(figure)


def test_policy_figure_draws_the_excess_over_the_best_fixed_choice():
    """Per series the policy's loss above the best fixed choice's, in percent, at every N."""
    import json
    from pathlib import Path

    from msbook.experiments.plotting import advice_policy

    path = Path(__file__).parents[1] / "book" / "paper_scale" / "paper" / "real-series.json"
    summary = json.loads(path.read_text())
    figure = advice_policy(summary)
    for ax, result in zip(figure.axes, summary["series"].values(), strict=True):
        policy = result["policy"].values()
        always_ss = [100 * (p["loss"]["SS"] / p["loss"][p["best_fixed"]] - 1) for p in policy]
        drawn = [np.asarray(line.get_ydata()) for line in ax.get_lines()]
        assert any(y.shape == (len(always_ss),) and np.allclose(y, always_ss) for y in drawn)
    plt.close(figure)


def test_the_names_by_figure_number_warn_and_draw_the_same_figure():
    """``plot_fig1`` ... and the other ``plot_*`` names are deprecated aliases of the names by
    what they draw: each warns, naming the new one, and returns what the new one returns."""
    from msbook.experiments import plotting

    panels = [(0.5, _loss_curves(0), {"SS": 1.0, "I": 2.0, "MS": 3.0})]
    with pytest.warns(DeprecationWarning, match="msbook.plot.reducible_error_convergence"):
        figure = plotting.plot_fig1(panels, note="a note")
    expected = reducible_error_convergence(panels, note="a note")
    np.testing.assert_array_equal(
        figure.axes[0].get_lines()[0].get_ydata(), expected.axes[0].get_lines()[0].get_ydata()
    )
    for old, new in plotting.DEPRECATED_NAMES.items():
        assert new in plotting.__all__ and old not in plotting.__all__
        with pytest.warns(DeprecationWarning, match=f"{old} is deprecated: use msbook.plot.{new}"):
            with pytest.raises(TypeError):
                getattr(plotting, old)()  # every figure takes arguments


def _forecast(levels=(80, 95)):
    """A forecast of 3 steps of two outputs, the intervals 1 and 2 wide about the mean."""
    from msbook.experiments.forecasting import Forecast

    mean = np.array([[1.0, -1.0], [1.5, -0.5], [2.0, 0.0]])
    width = {80: 1.0, 95: 2.0}
    lower = {level: mean - width[level] for level in levels}
    upper = {level: mean + width[level] for level in levels}
    method = "empirical" if levels else "none"
    return Forecast(mean, lower, upper, "I", "backtest", method, 50, ("a", "b"), 40)


def test_forecast_intervals_continue_the_series_with_a_band_per_level():
    """One panel per output: the last rows of the series, the point forecast on the rows
    after them and one shaded band per level, between the forecast's bounds."""
    from msbook.experiments.plotting import forecast_intervals

    history = np.arange(100.0).reshape(50, 2)
    forecast = _forecast()
    figure = forecast_intervals(history, forecast, rows=20)
    assert [ax.get_ylabel() for ax in figure.axes] == ["a", "b"]
    assert figure.axes[-1].get_xlabel() == "row"
    for j, ax in enumerate(figure.axes):
        recorded, predicted = ax.get_lines()[:2]
        np.testing.assert_array_equal(recorded.get_xdata(), np.arange(30, 50))
        np.testing.assert_array_equal(recorded.get_ydata(), history[30:, j])
        np.testing.assert_array_equal(predicted.get_xdata(), [50, 51, 52])
        np.testing.assert_array_equal(predicted.get_ydata(), forecast.mean[:, j])
        bands = _bands(ax)
        assert len(bands) == 2
        for band, level in zip(bands, (95, 80), strict=True):  # the widest underneath
            heights = band.get_paths()[0].vertices[:, 1]
            assert np.isclose(heights.min(), forecast.lower[level][:, j].min())
            assert np.isclose(heights.max(), forecast.upper[level][:, j].max())
    assert "advised by backtest" in figure.axes[0].get_title()
    assert not _bands(forecast_intervals(history, _forecast(levels=())).axes[0])


def _coverage_summary():
    """A coverage summary of two series (one of two outputs), three predictors, H = 2."""
    parts = []
    for name, outputs in (("one", ["y"]), ("two", ["u", "v"])):
        for k, predictor in enumerate(NAMES):
            by_level = {
                level: {
                    "coverage": [[share + 0.01 * k] * len(outputs), [share] * len(outputs)],
                    "standard_error": [[0.02] * len(outputs), [None] * len(outputs)],
                }
                for level, share in (("80", 0.8), ("95", 0.95))
            }
            parts.append(
                {"series": name, "predictor": predictor, "outputs": outputs, "by_level": by_level}
            )
    return {"parts": parts}


def test_interval_coverage_draws_each_share_with_its_bars_the_level_and_the_band():
    """A row of panels per level and a column per series; per predictor and output the
    coverage at each step in percent, with bars of the given number of standard errors, the
    nominal level dashed and the band shaded only where one is given."""
    from msbook.experiments.plotting import interval_coverage

    summary = _coverage_summary()
    figure = interval_coverage(summary, bands={80: (0.77, 0.83)}, standard_errors=2)
    assert len(figure.axes) == 4
    top_left, top_right, bottom_left, bottom_right = figure.axes
    assert top_right.get_title() == "two (u, v)" and top_left.get_ylabel().startswith(
        "inside the 80 %"
    )
    assert [len(ax.containers) for ax in figure.axes] == [3, 6, 3, 6]
    bars = top_left.containers[1]  # I: 0.01 above the base share at step 1
    np.testing.assert_allclose(bars.lines[0].get_ydata(), [81.0, 80.0])
    segment = bars.lines[2][0].get_segments()[0]
    assert np.isclose(segment[1, 1] - segment[0, 1], 2 * 2 * 2.0)  # +-2 SE of 2 points
    assert bars.lines[2][0].get_segments()[1].size == 0  # the step without an SE: no bar
    for ax, level in ((top_left, 80), (bottom_right, 95)):
        assert any(np.allclose(line.get_ydata(), level) for line in ax.get_lines())
    assert len(top_left.patches) == 1 and not bottom_left.patches  # no 95 % band was given
    band = top_left.patches[0]  # the band in percent
    assert np.isclose(band.get_y(), 77) and np.isclose(band.get_y() + band.get_height(), 83)
