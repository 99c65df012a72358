"""msbook.theory.advice: the best predictor at (N, H), its crossovers, where the expansion holds."""

import dataclasses
import math

import numpy as np
import pytest

from msbook.models.grams import regression_grams
from msbook.models.seeds import random_key
from msbook.models.simulation import simulate
from msbook.models.systems import (
    LinearSystem,
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.theory import advice
from msbook.theory import finite_sample as fs


def white_system(with_input: bool) -> LinearSystem:
    """A = 0: y_t = w_{t-1} (+ u_{t-1}) is white, so every regressor is i.i.d."""
    return LinearSystem(
        A=[[0.0]],
        B=[[1.0]] if with_input else np.zeros((1, 0)),
        Bw=[[1.0]],
        C=[[1.0]],
        Dv=[[0.0]],
    )


@pytest.mark.parametrize("with_input", [False, True])
def test_gram_error_constant_of_white_regressors_is_d_plus_one(with_input):
    horizon = 4
    d_z = 1 + horizon * with_input
    constant = advice.gram_error_constant(white_system(with_input), horizon)
    assert constant == pytest.approx(d_z + 1, rel=1e-10)


def test_gram_error_constant_matches_a_simulation():
    """N E||Σ_zz^{-1/2} (Σ̂_zz - Σ_zz) Σ_zz^{-1/2}||_F^2 / d_z over 400 stationary rollouts."""
    system, horizon, length = misspecified_controlled_system(0.75), 3, 4000
    data = simulate(system, random_key(4), n_datasets=400, length=length, stationary_start=True)
    grams = regression_grams(data.outputs, data.inputs, horizon, np.array([length]))
    count = length - horizon
    sample = np.asarray(grams.zz)[:, 0] / count
    lags = fs.lag_covariances(system, horizon)
    d_z = sample.shape[-1]
    root = np.linalg.inv(np.linalg.cholesky(lags.explicit[0][:d_z, :d_z]))
    relative = root @ (sample - lags.explicit[0][:d_z, :d_z]) @ root.T
    values = count * np.sum(relative**2, axis=(1, 2)) / d_z
    expected = advice.gram_error_constant(system, horizon)
    assert abs(values.mean() - expected) < 4 * values.std(ddof=1) / np.sqrt(values.size)


def test_reliable_length_grows_with_the_memory_of_the_system():
    lengths = [advice.reliable_length(misspecified_system(a), 5) for a in (0.5, 0.75, 0.9)]
    assert lengths == [282, 519, 1041]
    assert advice.reliable_length(white_system(False), 5) == 72  # ceil(36 * 2)


def test_input_delay_is_the_relative_degree():
    assert advice.input_delay(misspecified_controlled_system(0.75)) == 2  # C B = 0
    assert advice.input_delay(well_specified_system(0.5)) == 1
    assert advice.input_delay(misspecified_system(0.5)) is None


def test_best_by_length_is_the_lower_envelope():
    constants = fs.finite_sample_constants(misspecified_system(0.5), 5)
    ranges = advice.best_by_length(constants, 7)
    assert [name for name, _, _ in ranges] == ["SS", "I", "MS"]
    assert ranges[0][1] == 7 and math.isinf(ranges[-1][2])
    for length in np.geomspace(8, 1e5, 300):
        expected = constants.expected_loss(length)
        brute = min(expected, key=expected.get)
        (inside,) = [name for name, low, high in ranges if low <= length < high]
        assert inside == brute


def test_advise_is_the_constants_at_n():
    """Plumbing: advise reports B + v / N and the crossovers of finite_sample's constants
    (the same path; the constants are checked against a Monte Carlo elsewhere)."""
    system, horizon, length = misspecified_system(0.75), 5, 300
    report = advice.advise(system, horizon, length)
    constants = fs.finite_sample_constants(system, horizon)
    for name in ("SS", "I", "MS"):
        assert report.expected_loss[name] == pytest.approx(
            constants.bias[name] + constants.reducible_error[name] / length, rel=1e-12
        )
    assert report.best == "SS" and report.regret["SS"] == 0  # SS until N* = 398
    assert report.crossovers == {
        advice.pair_key(*pair): pytest.approx(value)
        for pair, value in constants.crossovers().items()
    }
    assert [r["best"] for r in report.best_by_length] == ["SS", "MS"]  # I is never best here
    assert any("below N = 519" in text for text in report.warnings)
    assert report.to_json()["crossover_N"] == report.crossovers  # the CLI's keys


def test_advise_refuses_a_length_below_the_minimum():
    with pytest.raises(ValueError, match="N must be an integer >= 7"):
        advice.advise(misspecified_system(0.5), 5, 6)
    with pytest.raises(ValueError, match="N must be an integer"):
        advice.advise(misspecified_system(0.5), 5, 100.0)


def test_decision_map_agrees_with_the_constants():
    horizons, lengths = [1, 3, 5], np.geomspace(10, 1e4, 25)
    result = advice.decision_map(misspecified_system(0.9), horizons, lengths)
    assert result.best.shape == (3, 25)
    assert np.all(result.best[0] == 0)  # H = 1: all coincide, ties go to SS
    for k, constants in enumerate(result.constants):
        for j, length in enumerate(lengths):
            expected = constants.expected_loss(length)
            assert advice.best_predictor(expected)[0] == ("SS", "I", "MS")[result.best[k, j]]
        for pair, value in constants.crossovers().items():
            assert result.crossovers[advice.pair_key(*pair)][k] == pytest.approx(value)
    assert np.all(np.isnan([result.crossovers[key][0] for key in result.crossovers]))


def test_crossovers_do_not_depend_on_the_noise_scale():
    """Scaling B_w and D_v together scales every B and v alike, so N* stays put."""
    base = misspecified_system(0.75, 0.7, 0.4)
    scaled = LinearSystem(base.A, base.B, 2 * base.Bw, base.C, 2 * base.Dv)
    first = fs.finite_sample_constants(base, 4)
    second = fs.finite_sample_constants(scaled, 4)
    for name in ("SS", "I", "MS"):
        assert second.reducible_error[name] == pytest.approx(
            4 * first.reducible_error[name], rel=1e-8
        )
    for pair, value in first.crossovers().items():
        assert second.crossovers()[pair] == pytest.approx(value, rel=1e-7)


def test_noise_sweep_shapes_and_the_nearly_markov_corner():
    sweep = advice.noise_sweep(0.75, 5, [0.05, 1.0], [0.05, 1.0])
    assert sweep.multi_step_from.shape == (2, 2)
    # nearly Markov output (little sensor noise, little noise on the hidden state): the bias
    # gaps shrink, so MS needs far more data to win than with the paper's noise
    assert sweep.multi_step_from[0, 0] > 10 * sweep.multi_step_from[1, 1]


@pytest.mark.parametrize("stationary_start", [False, True])
def test_well_specified_advice_is_the_finite_sample_constants(stationary_start):
    """advise takes Section III's closed forms directly when well specified: the same numbers."""
    system, horizon = well_specified_system(0.75), 4
    report = advice.advise(system, horizon, 200, stationary_start)
    constants = fs.finite_sample_constants(system, horizon, stationary_start)
    for name in ("SS", "I", "MS"):
        assert report.bias[name] == pytest.approx(constants.bias[name], rel=1e-9)
        assert report.reducible_error[name] == pytest.approx(
            constants.reducible_error[name], rel=1e-9
        )
        assert report.start_up_term[name] == 0.0
    assert report.crossovers == {} and report.best == "SS"
    assert [entry["best"] for entry in report.best_by_length] == ["SS"]


def test_tied_with_lists_every_predictor_within_the_tie_slack():
    """A tie is a gap below 5 % of the smallest v_X / N (TIE_FRACTION): tied_with lists every
    predictor within it and no other, and notes it; far from the crossovers none ties, and
    near N*(I, MS) = 1096 on the paper's system (a = 0.5, H = 5) I and MS tie."""
    system = misspecified_system(0.5)
    for length, tied in [(500, ()), (1000, ("MS",))]:
        report = advice.advise(system, 5, length)
        slack = advice.TIE_FRACTION * min(report.reducible_error.values()) / length
        within = tuple(
            x for x in ("SS", "I", "MS") if x != report.best and report.regret[x] <= slack
        )
        assert report.best == "I" and report.tied_with == within == tied
        assert any(note.startswith("a tie") for note in report.notes) == bool(tied)


def test_a_near_white_series_ties_rather_than_naming_a_winner_by_its_last_digits():
    """White noise seen through a weak pole (a = 0.02, y = x + v): the three losses differ by
    far less than the 1/N term, so SS and I tie; at H = 1 the three coincide."""
    system = LinearSystem(
        A=np.array([[0.02]]), B=np.zeros((1, 0)), Bw=np.array([[0.2]]), C=np.eye(1), Dv=np.eye(1)
    )
    report = advice.advise(system, 3, 500, stationary_start=True, mean="estimated")
    assert (report.best, report.tied_with) == ("SS", ("I",)) and report.regret["I"] > 0
    assert report.regret["MS"] > advice.TIE_FRACTION * report.reducible_error["SS"] / 500
    horizon_one = advice.advise(system, 1, 500, stationary_start=True)
    assert horizon_one.tied_with == ("I", "MS") and horizon_one.best == "SS"


def test_the_json_keys_are_the_python_names_with_the_old_keys_deprecated():
    report = advice.advise(misspecified_system(0.5), 5, 500)
    printed = report.to_json()
    assert printed["crossovers"] == report.crossovers
    assert printed["best_by_length"] == list(report.best_by_length)
    assert printed["reliable_length"] == report.reliable_length
    assert printed["deprecated_keys"] == advice.DEPRECATED_KEYS
    for old, new in advice.DEPRECATED_KEYS.items():
        if "." not in old:
            assert printed[old] == printed[new], old


def test_advice_reads_the_convergence_the_constants_carry(monkeypatch):
    """advise has no convergence switch of its own: an estimator the constants mark
    unconverged is null in the report and left out of best."""
    system = misspecified_system(0.75)
    constants = fs.finite_sample_constants(system, 5)
    unconverged = dataclasses.replace(constants, converged={"SS": True, "I": True, "MS": False})
    monkeypatch.setattr(advice, "finite_sample_constants", lambda *args, **kwargs: unconverged)
    report = advice.advise(system, 5, 500)
    assert report.converged == unconverged.converged
    assert report.reducible_error["MS"] is None and report.best != "MS"
    assert report.reducible_error["SS"] == constants.reducible_error["SS"]


def test_the_reducible_error_keeps_its_old_names_one_release():
    """Advice.variance_constant, NoiseSweep.variance and constants_by_horizon's "variance" are
    the reducible error under its previous names: the attributes warn, the numbers agree."""
    report = advice.advise(misspecified_system(0.5), 5, 500)
    assert report.to_json()["variance_constant"] == report.to_json()["reducible_error"]
    assert advice.DEPRECATED_KEYS["variance_constant"] == "reducible_error"
    with pytest.warns(DeprecationWarning, match="Advice.reducible_error"):
        assert report.variance_constant == report.reducible_error
    sweep = advice.noise_sweep(0.75, 3, [0.5], [0.5])
    with pytest.warns(DeprecationWarning, match="NoiseSweep.reducible_error"):
        assert sweep.variance is sweep.reducible_error
    by_horizon = advice.constants_by_horizon(misspecified_system(0.5), [2, 3])
    assert by_horizon["variance"] is by_horizon["reducible_error"]
    expected = fs.finite_sample_constants(misspecified_system(0.5), 3).reducible_error
    assert by_horizon["reducible_error"]["I"][1] == expected["I"]
