"""The explorers' data: the same numbers as the modules they come from, on any grid point."""

import numpy as np
import pytest

from msbook.book import explorers
from msbook.models.systems import misspecified_system, well_specified_system
from msbook.theory.asymptotics import reducible_errors
from msbook.theory.limits import system_limits


def test_well_specified_explorer_slices_the_closed_forms():
    data = explorers.well_specified_explorer(0.75, 4)
    direct = reducible_errors(well_specified_system(0.75), 4)
    for name in ("SS", "I", "MS"):
        assert data.by_horizon[name].shape == (4,)
        assert data.by_horizon[name][-1] == pytest.approx(direct[name], rel=1e-12)
    at_a = np.argmin(np.abs(data.a_values - 0.5))
    ratio = explorers.efficiency_ratio_by_a([data.a_values[at_a]], 4)
    assert data.ratios["2-D"][at_a] == pytest.approx(ratio["2-D"][0], rel=1e-12)
    assert np.all((data.ratios["scalar"] > 0) & (data.ratios["scalar"] <= 1 + 1e-12))


def test_misspecified_explorer_gaps_are_bias_differences():
    data = explorers.misspecified_explorer(0.5, 3)
    direct = system_limits(misspecified_system(0.5), 3).losses
    assert data.gaps["SS"][-1] == pytest.approx(direct["SS"] - direct["MS"], rel=1e-9)
    assert data.gaps["I"][-1] == pytest.approx(direct["I"] - direct["MS"], abs=1e-9)
    assert np.allclose(data.state_radius, np.maximum(data.a_values, 0.75))


def test_control_explorer_axes_end_at_the_chosen_horizon():
    data = explorers.control_explorer(0.6, 7)
    assert list(data.horizons) == [2, 3, 4, 5, 6, 7]
    assert data.by_a["MS"].shape == explorers.CONTROL_A_VALUES.shape
    at_a = int(np.argmin(np.abs(explorers.CONTROL_A_VALUES - 0.6)))
    assert data.by_a["I"][at_a] == pytest.approx(data.by_horizon["I"][-1], rel=1e-12)


@pytest.mark.parametrize("horizon", [0, 21, 2.5, True])
def test_bad_horizons_are_refused(horizon):
    with pytest.raises(ValueError, match="H must be"):
        explorers.well_specified_explorer(0.5, horizon)


def test_which_predictor_explorer_is_the_finite_sample_constants():
    from msbook.theory.finite_sample import finite_sample_constants

    data = explorers.which_predictor_explorer(0.75, 5)
    constants = finite_sample_constants(misspecified_system(0.75), 5)
    expected = constants.expected_loss(data.lengths)
    for name in ("SS", "I", "MS"):
        assert data.excess[name] == pytest.approx(expected[name] - constants.bias["MS"])
        assert data.reducible_error[name][4] == pytest.approx(
            constants.reducible_error[name], rel=1e-12
        )
    with pytest.warns(DeprecationWarning, match="reducible_error"):
        assert data.variance is data.reducible_error
    assert data.reliable == 519 and data.horizons[-1] == explorers.SLIDER_MAX_HORIZON
    regret = data.relative_regret(500)
    assert regret["MS"][4] == 0 and regret["SS"][4] > 0  # MS is the best at (N, H) = (500, 5)


class _FakeCurves:
    """horizon_curves' interface, with each number a function of (setting, estimator, H)."""

    def __init__(self, system, horizons):
        self.horizons = np.unique(horizons)
        self.offset = 0.0 if system.is_well_specified else 1000.0
        self.limits = {n: self.offset + k * self.horizons for k, n in enumerate(("SS", "I", "MS"))}

    def paired_difference(self, name, other):
        code = {"I": 1.0, "MS": 2.0}[name]
        return self.offset + code * self.horizons, 0.1 * code * self.horizons


def test_nonlinear_explorer_over_a_sweep_reads_each_horizons_column(monkeypatch):
    """The static grid's sweep runs one Monte Carlo per setting over all its horizons, and
    each grid point reads its own H's column; alone, H is the only horizon, unless an earlier
    sweep computed it."""
    calls = []

    def fake_horizon_curves(system, horizons, n_datasets, length, seed):
        calls.append(tuple(horizons))
        return _FakeCurves(system, horizons)

    monkeypatch.setattr(explorers, "horizon_curves", fake_horizon_curves)
    monkeypatch.setattr(explorers, "_COMPUTED_SETTINGS", {})
    explorers._nonlinear_differences.cache_clear()
    swept = {h: explorers.nonlinear_explorer(0.7, h, n_datasets=4, sweep=(2, 5, 9)) for h in (9, 2)}
    assert calls == [(2, 5, 9), (2, 5, 9)]  # both settings, once, for every H of the sweep
    reused = explorers.nonlinear_explorer(0.7, 5, n_datasets=4)  # computed by the sweep
    assert len(calls) == 2
    alone = explorers.nonlinear_explorer(0.7, 7, n_datasets=4)
    assert calls[-2:] == [(7,), (7,)]
    for horizon, data in [*swept.items(), (5, reused), (7, alone)]:
        assert data.horizon == horizon
        assert data.settings["well-specified"]["MS"] == (2.0 * horizon, 0.2 * horizon, 2 * horizon)
        assert data.settings["misspecified"]["I"] == (1000 + horizon, 0.1 * horizon, horizon)
    explorers._nonlinear_differences.cache_clear()
