"""Rolling forecast times: each score is the loss of the window's fit on the block after it,
and a winner is clear by a group t-test that keeps its level on overlapping windows."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from msbook.experiments.rolling_origin import (
    CLEAR_LEVEL,
    RollingOrigin,
    disjoint_windows,
    forecast_time_grid,
    group_count,
    least_squares_losses,
    paired_test,
    rolling_origin,
    segment_groups,
)
from msbook.models.seeds import random_generator, random_key
from msbook.models.simulation import simulate
from msbook.models.systems import misspecified_controlled_system, system_from_dict

ROOT = Path(__file__).parents[1]
CALIBRATION = ROOT / "book" / "paper_scale" / "paper" / "clear-calibration.json"


def _calibration_script():
    spec = importlib.util.spec_from_file_location(
        "calibrate_clear", ROOT / "tools" / "calibrate_clear.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def series():
    data = simulate(misspecified_controlled_system(0.75), random_key(3), 1, 400, True)
    return np.asarray(data.outputs[0]) + 5.0, 2.0 * np.asarray(data.inputs[0]) - 1.0


def _regression(y, u, rows, horizon, mean_y, mean_u, sd_u):
    yy, uu = y[rows] - mean_y, (u[rows] - mean_u) / sd_u
    count = len(yy) - horizon
    z = np.hstack([yy[:count]] + [uu[k : k + count] for k in range(horizon)])
    target = np.hstack([yy[k + 1 : k + 1 + count] for k in range(horizon)])
    return z, target


def explicit_losses(y, u, time, length, horizon, evaluation_length):
    """SS and MS by numpy least squares on the window [t - N, t), centred (inputs scaled), and
    scored by explicit residuals on the block [t, t + evaluation) with the window's
    statistics: the oracle. SS is the one-step fit rolled out by explicit recursion."""
    window, block = slice(time - length, time), slice(time, time + evaluation_length)
    statistics = y[window].mean(0), u[window].mean(0), u[window].std(0)
    d_y, d_u = y.shape[1], u.shape[1]
    z, target = _regression(y, u, window, horizon, *statistics)
    multi = np.linalg.lstsq(z, target, rcond=None)[0].T
    z1, target1 = _regression(y, u, window, 1, *statistics)
    one = np.linalg.lstsq(z1, target1, rcond=None)[0].T
    A, B = one[:, :d_y], one[:, d_y:]
    z, target = _regression(y, u, block, horizon, *statistics)
    losses = {"MS": np.mean(np.sum((target - z @ multi.T) ** 2, axis=1))}
    state, predictions = z[:, :d_y], []
    for k in range(horizon):
        state = state @ A.T + z[:, d_y + k * d_u : d_y + (k + 1) * d_u] @ B.T
        predictions.append(state)
    losses["SS"] = np.mean(np.sum((target - np.hstack(predictions)) ** 2, axis=1))
    return losses


def test_scores_are_the_window_fits_on_the_following_block(series):
    y, u = series
    result = rolling_origin(y, u, 3, [40, 80], 50, 30)
    # t_0 = the largest N, and the last t has t + 50 = T exactly: it is scored
    assert result.forecast_times[0] == 80 and result.forecast_times[-1] == len(y) - 50
    assert np.all(np.diff(result.forecast_times) == 30)
    assert result.origins is result.forecast_times
    for k in (0, len(result.forecast_times) - 1):
        for g, length in enumerate((40, 80)):
            time = result.forecast_times[k]
            expected = explicit_losses(y, u, time, length, 3, 50)
            for name in ("SS", "MS"):
                assert result.losses[name][k, g] == pytest.approx(expected[name], rel=1e-8)


def test_the_least_squares_losses_are_the_oracle_s_for_several_outputs():
    """Two outputs (so that the order of the matrix products shows), three series."""
    rng = random_generator(1)
    A = np.array([[0.7, 0.2], [-0.3, 0.5]])
    y = np.zeros((3, 300, 2))
    for t in range(1, 300):
        y[:, t] = y[:, t - 1] @ A.T + rng.standard_normal((3, 2))
    y += np.array([2.0, -1.0])
    times = np.array([60, 137, 240])
    losses = least_squares_losses(y, 4, 60, times, 60)
    for m in range(3):
        for k, time in enumerate(times):
            expected = explicit_losses(y[m], np.zeros((300, 0)), time, 60, 4, 60)
            for name in ("SS", "MS"):
                assert losses[name][m, k] == pytest.approx(expected[name], rel=1e-9)


def test_the_segments_keep_the_forecast_times_whose_window_and_block_they_hold():
    # span [0, 160), N = E = 10: 160 // 20 = 8 disjoint pairs, so q = 4 segments of 40 rows
    assert disjoint_windows(160, 10, 10) == 8
    assert group_count(160, 10, 10) == 4
    assert [group_count(span, 10, 10) for span in (39, 40, 79, 80, 500)] == [0, 1, 1, 2, 12]
    times = np.arange(10, 151, 5)
    groups = segment_groups(times, 10, 10, 160)
    # segment j holds t in [40 j + 10, 40 j + 30]
    expected = [j if 40 * j + 10 <= t <= 40 * j + 30 else -1 for t in times for j in [t // 40]]
    assert groups.tolist() == expected
    assert np.bincount(groups[groups >= 0]).tolist() == [5, 5, 5, 5]


def _segment_values(group_means, straddling=1e6):
    """Values over times 10, 15, ..., 150 (N = E = 10, T = 160: q = 4): each segment's times
    hold its mean, the times that straddle two segments a value that no test may see."""
    times = np.arange(10, 151, 5)
    groups = segment_groups(times, 10, 10, 160)
    values = np.where(groups >= 0, np.asarray(group_means)[groups], straddling)
    return times, values


def test_the_paired_test_is_student_s_on_the_segment_means():
    means = np.array([1.0, 3.0, 2.0, 6.0])
    times, values = _segment_values(means)
    result = paired_test(values, times, 10, 10, 160)
    error = np.std(means, ddof=1) / 2
    assert result.blocks == 4
    assert result.mean == pytest.approx(3.0)
    assert result.standard_error == pytest.approx(error)
    assert result.statistic == pytest.approx(3.0 / error)
    assert result.critical_value == pytest.approx(3.182446, abs=1e-6)  # t_3's 97.5 %
    assert result.significant == (3.0 / error > 3.182446)
    assert result.to_json() == {
        "mean": result.mean,
        "standard_error": result.standard_error,
        "statistic": result.statistic,
        "critical_value": result.critical_value,
        "blocks": 4,
        "significant": result.significant,
    }
    # by default the span ends with the last block: here at T = 160 too
    assert paired_test(values, times, 10, 10).statistic == result.statistic
    shifted = paired_test(values, times, 10, 10, 160, null=1.0, level=0.5)
    assert shifted.statistic == pytest.approx(2.0 / error)
    assert shifted.critical_value == pytest.approx(0.764892, abs=1e-6)  # t_3's 75 %
    # a batch of two series: one test each
    batch = paired_test(np.stack([values, -values]), times, 10, 10, 160)
    assert batch.statistic == pytest.approx([3.0 / error, -3.0 / error])


@pytest.mark.parametrize(("samples", "blocks"), [(140, 0), (240, 1), (360, 1), (480, 2)])
def test_a_span_of_fewer_than_four_disjoint_pairs_has_no_test(samples, blocks):
    """N = 100, E = 20 from row 0: a span of one pair of 120 rows gets no segment, one of two
    or three pairs a single segment (q = pairs // 2 = 1), and neither a test, though the
    values are far from 0; one of four pairs gets two segments and rejects."""
    times = np.arange(100, samples - 20 + 1, 5)
    values = 100.0 + np.sin(times)
    result = paired_test(values, times, 100, 20, samples)
    assert result.blocks == blocks
    if blocks < 2:
        assert not result.significant
        assert np.isnan(result.statistic) and np.isnan(result.critical_value)
    else:
        assert result.significant and result.statistic > 10


def _with_leads(lead_of_ms, lead_of_i):
    """A RollingOrigin where SS has the least loss, MS and I behind it by these segment means."""
    times, base = _segment_values([10.0, 10.0, 10.0, 10.0], straddling=10.0)
    losses = {
        "SS": base[:, None],
        "I": _segment_values(10.0 + np.asarray(lead_of_i), straddling=10.0)[1][:, None],
        "MS": _segment_values(10.0 + np.asarray(lead_of_ms), straddling=10.0)[1][:, None],
    }
    converged = np.ones((len(times), 1), dtype=bool)
    return RollingOrigin(2, np.array([10]), times, 10, 160, losses, converged).summary()


# segment means a + (-1.5, -0.5, 0.5, 1.5): t = a / (sqrt(5 / 3) / 2); t_3's 97.5 % is 3.18
SPREAD = np.array([-1.5, -0.5, 0.5, 1.5])
T_PER_UNIT = 2 / np.sqrt(5 / 3)


@pytest.mark.parametrize(
    ("lead_statistics", "clear"),
    [((4.0, 4.0), True), ((2.5, 4.0), False), ((4.0, 2.5), False), ((3.3, 3.3), True)],
)
def test_a_winner_is_clear_where_it_beats_each_other_predictor_at_5_percent(lead_statistics, clear):
    """A lead of 2.5 SE is not clear (q = 4: t_3's 3.18), one of 3.3 SE over both is."""
    leads = [statistic / T_PER_UNIT + SPREAD for statistic in lead_statistics]
    summary = _with_leads(*leads)
    row = summary["by_N"][0]
    assert row["best"] == "SS" and row["effective_blocks"] == 4
    assert row["best_is_clear"] is clear
    assert summary["clear_level"] == CLEAR_LEVEL == 0.05
    # the pairs as stored: SS's loss less the other's, a negative statistic
    stored = row["difference"]["SS->MS"]
    assert stored["statistic"] == pytest.approx(-lead_statistics[0])
    assert stored["critical_value"] == pytest.approx(3.182446, abs=1e-6)
    assert stored["blocks"] == 4 and stored["significant"] is (lead_statistics[0] > 3.182446)


def test_a_series_too_short_is_refused(series):
    y, u = series
    with pytest.raises(ValueError, match="fewer than"):
        rolling_origin(y, u, 3, [380], 50, 10)
    with pytest.raises(ValueError, match="longer than H"):
        rolling_origin(y, u, 3, [40], 3, 10)


@pytest.fixture(scope="module")
def calibration():
    return json.loads(CALIBRATION.read_text())


def test_the_committed_calibration_is_of_this_configuration(calibration):
    script = _calibration_script()
    assert calibration["config"] == script.config(calibration["config"]["seed"])
    assert set(calibration["config"]["designs"]) >= {"first_half", "second_half"}
    assert set(calibration["results"]) == set(script.SETTINGS)
    for name, result in calibration["results"].items():
        setting = script.SETTINGS[name]
        assert result["middle"] == script.middle(setting)
        assert set(result["designs"]) == set(script.DESIGNS)
        for rows in result["designs"].values():
            assert [row["N"] for row in rows] == setting["lengths"]


def test_the_calibration_s_designs_are_the_chapter_s():
    """The settings and series are the chapter's; the middle is its first decision time; the
    first half's forecast times are those of the lattice whose blocks end by the middle (the
    backtest of ``advise --data`` there), the second half's those from the middle on."""
    from msbook.run.real_series import SETTINGS, decision_times, load_series

    script = _calibration_script()
    for name, design in script.SETTINGS.items():
        setting = SETTINGS[name]
        chapter = (setting.horizon, list(setting.lengths), setting.evaluation_length)
        assert chapter == (design["horizon"], design["lengths"], design["evaluation_length"])
        assert setting.stride == design["stride"]
        outputs = script.load_outputs(name)
        assert np.array_equal(outputs, load_series(name).outputs)
        assert outputs.shape[0] == design["rows"]
        middle = script.middle(design)
        assert middle == decision_times(design["rows"], setting.stride)[0]
        for length in setting.lengths:
            grid = forecast_time_grid(
                design["rows"], length, setting.evaluation_length, setting.stride
            )
            first, end = script.design_times(design, "first_half", length)
            assert end == middle
            assert first.tolist() == grid[grid + setting.evaluation_length <= middle].tolist()
            second, end = script.design_times(design, "second_half", length)
            assert end == design["rows"] and second.tolist() == grid[grid >= middle].tolist()


@pytest.mark.checks("Real series")
def test_a_tie_is_rejected_at_3_to_7_percent_on_every_design_and_n(calibration):
    """The committed calibration: under a tie the 5 % test rejects in 3 to 7 % of the
    simulated series (4,000 per series: the rate's SE is about 0.35 %) on every design and at
    every N that a test exists for (q >= 2; the others have no rate), each rate up to two of
    its standard errors, and at 4 to 6 % in the median cell; the old 3-SE Newey-West rule, on
    the same series, in more than 5 % where a test exists (nominally 0.27 %)."""
    tested = {design: 0 for design in calibration["config"]["designs"]}
    rates = []
    for name, result in calibration["results"].items():
        for design, rows in result["designs"].items():
            for row in rows:
                cell = (name, design, row["N"])
                assert row["tested"] is (row["blocks"] >= 2), cell
                if not row["tested"]:
                    assert row["rejection_rate"] is None, cell
                    continue
                tested[design] += 1
                assert row["old_rule_rejection_rate"] > 0.05, cell
                rate, error = row["rejection_rate"], row["standard_error"]
                assert 0.03 - 2 * error <= rate <= 0.07 + 2 * error, (*cell, rate, error)
                rates.append(rate)
    assert 0.04 <= float(np.median(rates)) <= 0.06
    assert tested["first_half"] >= 14 and tested["second_half"] >= 14, tested


def test_a_live_tie_is_rejected_at_about_the_level(calibration):
    """200 fresh series of the sunspot model at N = 30 on the second half (q = 12), centred at
    the committed expected difference: the 5 % test rejects in at most 12 % of them (its rate
    is about 5 %: more than 12 % has probability below 0.01 %), where the same test with its
    SE a third of its own rejects in over 12 %."""
    script = _calibration_script()
    setting = script.SETTINGS["sunspots"]
    system = system_from_dict(calibration["systems"]["sunspots"])
    row = calibration["results"]["sunspots"]["designs"]["second_half"][0]
    outputs = script.simulate_outputs(system, random_generator(11), 200, setting["rows"])
    values = script.differences(setting, outputs, row["N"])["second_half"]
    null = row["expected_difference"]
    new, _, blocks = script.rejections(setting, "second_half", values, row["N"], null)
    assert blocks == 12
    assert new.mean() <= 0.12
    times, end = script.design_times(setting, "second_half", row["N"])
    test = paired_test(values, times, row["N"], setting["evaluation_length"], end, null=null)
    assert np.array_equal(test.significant, new)
    assert np.mean(np.abs(3 * test.statistic) > test.critical_value) > 0.12


def test_the_old_rule_s_standard_error_is_statsmodels_newey_west():
    """The comparison's Newey-West SE against statsmodels' HAC SE of a constant."""
    import statsmodels.api as sm

    values = np.convolve(random_generator(0).standard_normal(60), np.ones(4), mode="valid")
    fit = sm.OLS(values, np.ones_like(values)).fit(cov_type="HAC", cov_kwds={"maxlags": 6})
    error = _calibration_script().newey_west_standard_error(values, 6)
    assert error == pytest.approx(fit.bse[0], rel=1e-10)


def test_a_subset_s_span_ends_with_its_last_block():
    times, values = _segment_values([1.0, 3.0, 2.0, 6.0])
    converged = np.ones((len(times), 1), bool)
    run = RollingOrigin(2, np.array([10]), times, 10, 300, {"SS": values[:, None]}, converged)
    early = run.subset(times <= 150)
    assert early.samples == 160 and early.forecast_times.tolist() == times.tolist()
    # [0, 160) in 4 segments (those of the test above), not [0, 300) in 7
    assert early.test(values, 0) == paired_test(values, times, 10, 10, 160)
    assert run.test(values, 0) != early.test(values, 0)


def test_the_lagged_scores_at_one_lag_are_the_papers_and_two_lags_change_them(series):
    """The lag-order path (:func:`msbook.models.lags.lagged_window_fits`, scored on the same
    samples) at p = 1 gives the paper's losses: SS and MS to rounding, I to its fits'
    tolerance; at p = 2 the regressions, and so the losses, are others."""
    from msbook.experiments.rolling_origin import _lagged_scores

    y, u = series
    paper = rolling_origin(y, u, 3, [60], 20, 30)
    times = paper.forecast_times
    names = ["SS", "I", "MS"]
    lagged, converged = _lagged_scores(y, u, times, 60, 20, 3, 1, names, len(times))
    assert np.all(converged)
    for name, tolerance in (("SS", 1e-11), ("MS", 1e-11), ("I", 1e-7)):
        np.testing.assert_allclose(lagged[name], paper.losses[name][:, 0], rtol=tolerance)
    two = rolling_origin(y, u, 3, [60], 20, 30, lags=2)
    np.testing.assert_array_equal(two.forecast_times, times)
    assert np.all(two.converged)
    for name in names:
        assert np.all(np.abs(two.losses[name][:, 0] / paper.losses[name][:, 0] - 1) > 1e-6)
