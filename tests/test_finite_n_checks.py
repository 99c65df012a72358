"""msbook.experiments.finite_n_checks: the Monte Carlo checks of the finite-N theory."""

import math

import numpy as np
import pytest
from helpers import committed_summary, vector_output_system

from msbook.experiments import finite_n_checks
from msbook.models.seeds import random_generator, random_key, shifted_seed
from msbook.models.systems import (
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.theory import finite_sample as fs


@pytest.mark.parametrize("degree", [1, finite_n_checks.CROSSOVER_DEGREE])
def test_monte_carlo_crossover_recovers_a_known_root(degree):
    rng = random_generator(0)
    lengths = np.geomspace(50, 2000, 30)
    b, c = 0.02, -6.0  # root at N = 300
    noise = 0.002 * rng.standard_normal((4000, lengths.size))
    estimate, error = finite_n_checks.monte_carlo_crossover(
        b + c / lengths + noise, lengths, degree=degree
    )
    assert abs(estimate - 300) < 4 * error and error < 10
    # For a sign slip in the delta method's gradient or a doubled SE: with i.i.d. noise of
    # s.d. sigma, each dataset's coefficients θ_i of (1, 1/N, ..., 1/N^degree) on the
    # window's design X have covariance sigma^2 (X^T X)^{-1}, so the exact SE of the root at
    # the true θ = (b, c, 0, ...) is sqrt(g^T sigma^2 (X^T X)^{-1} g / n), with
    # g_k = dN*/dθ_k = N*^(2-k) / c (for degree 1, g = (c/b^2, -1/b)). The reported SE (from
    # the sample covariance) must agree within 5 % (its own sampling error is about 1 %).
    above = np.flatnonzero(lengths > 300)[0]
    window = (lengths >= lengths[above - 1] / 1.6) & (lengths <= lengths[above] * 1.6)
    design = np.vander(1 / lengths[window], degree + 1, increasing=True)
    gradient = 300.0 ** (2 - np.arange(degree + 1)) / c
    exact = np.sqrt(0.002**2 * gradient @ np.linalg.inv(design.T @ design) @ gradient / 4000)
    assert error == pytest.approx(exact, rel=0.05)
    flat, flat_error = finite_n_checks.monte_carlo_crossover(np.ones((10, lengths.size)), lengths)
    assert math.isnan(flat) and math.isnan(flat_error)


def _known_root_curves():
    return finite_n_checks.known_root_curves(
        committed_summary("paper", "crossovers"), committed_summary("paper", "finite_n")
    )


def test_the_known_root_curves_describe_the_paper_scale_run():
    """The nine curves of the simulated check: a quartic in 1/N describes each mean curve of
    the committed crossover run to within its noise (χ² within 4 of its standard deviations
    of the degrees of freedom), with one root on the grid."""
    curves = _known_root_curves()
    assert len(curves) == 9
    for key, curve in curves.items():
        dof = curve.lengths.size - 5
        assert curve.chi2 < dof + 4 * math.sqrt(2 * dof), key
        assert curve.lengths[0] < curve.root < curve.lengths[-1]


@pytest.mark.checks("Crossover lengths N*")
def test_the_crossover_roots_are_accurate_on_curves_with_known_roots():
    """Accuracy, not only precision: on curves with the curvature and the noise of the
    paper-scale crossover run (``known_root_curves``), the roots of
    :func:`monte_carlo_crossover` are biased by less than half their standard error at each
    of the nine crossovers (the bias is measured over 400 simulated runs, to a twentieth of
    the SE), and the stated SE is the spread of the estimates within 20 %. The simulated runs
    are as precise as the committed one: their SE is the committed root's within 20 %. A
    straight line in 1/N (degree 1) fails the check: N*(I, MS) at a = 0.75 and 0.9 comes out
    late by more than 3 SE."""
    curves = _known_root_curves()
    committed = committed_summary("paper", "crossovers")["crossovers"]
    for (a, key), check in finite_n_checks.simulated_crossover_check(curves).items():
        assert abs(check.bias) < 0.5 * check.standard_error, (a, key, check)
        assert 0.8 < check.standard_error / check.spread < 1.2, (a, key, check)
        stated = committed[a][key]["standard_error"]
        assert 0.8 < check.standard_error / stated < 1.2, (a, key, check, stated)
    straight = finite_n_checks.simulated_crossover_check(curves, degree=1)
    for a in ("0.75", "0.9"):
        check = straight[a, "I->MS"]
        assert check.bias > 3 * check.standard_error, (a, check)


@pytest.mark.parametrize(
    ("system", "seed"),
    [
        (misspecified_system(0.5), 31),
        (misspecified_controlled_system(0.75), 32),
        (vector_output_system(), 33),
    ],
    ids=["paper-misspecified-0.5", "with-input", "vector-output"],
)
@pytest.mark.checks("Finite-N constants v_X")
def test_monte_carlo_matches_the_constants(system, seed):
    """N (E L(Ĝ_N) - B(X)) at N = 3000 over 1,000 datasets from x_0 = 0 (the book's
    Monte Carlo), within 3 standard errors of v_X. At N = 1000 the o(1/N) remainder is
    still ~3 % (measured with 6,000 datasets), about one standard error here."""
    horizon, length = 5, 3000
    constants = fs.finite_sample_constants(system, horizon)
    checks = finite_n_checks.monte_carlo_scaled_excess(
        system, horizon, length, n_datasets=1000, seed=shifted_seed(seed), constants=constants
    )
    for name, check in checks.items():
        assert check.unconverged == 0
        assert abs(check.estimate - constants.reducible_error[name]) < 3 * check.standard_error, (
            name
        )
        assert check.standard_error < 0.06 * constants.reducible_error[name]


def test_monte_carlo_curves_extend_the_scaled_excess_to_many_lengths():
    """At its longest N the curves are :func:`monte_carlo_scaled_excess` on the same datasets;
    the paired difference is the difference of the two controlled means."""
    system, horizon = misspecified_system(0.75), 3
    constants = fs.finite_sample_constants(system, horizon)
    single = finite_n_checks.monte_carlo_scaled_excess(
        system, horizon, 400, 60, seed=shifted_seed(2), constants=constants
    )
    curves = finite_n_checks.monte_carlo_excess_curves(
        system, horizon, [400, 150], 60, seed=shifted_seed(2), constants=constants
    )
    assert list(curves.lengths) == [150, 400] and curves.unconverged.shape == (2,)
    means = {}
    for name in ("SS", "I", "MS"):
        estimate, error = curves.scaled_excess(name)
        assert estimate[1] == pytest.approx(single[name].estimate, rel=1e-9)
        assert error[1] == pytest.approx(single[name].standard_error, rel=1e-9)
        means[name] = estimate / curves.lengths + curves.bias[name]
    difference = curves.paired_difference("SS", "MS").mean(axis=0)
    assert difference == pytest.approx(means["SS"] - means["MS"], rel=1e-9)
    assert np.all(curves.controls["MS"] == 0)


def test_one_simulation_gives_the_losses_and_controls_of_two():
    """losses_and_controls simulates a chunk once: its losses are chunk_losses' of the same
    keys and its controls control_variates' of the same rollouts simulated again (same keys,
    shapes and machine: the same bits)."""

    from msbook.experiments.montecarlo import chunk_losses
    from msbook.models.simulation import dataset_keys, simulate_from_keys
    from msbook.theory.limits import system_limits

    system, horizon, lengths = misspecified_system(0.75), 3, np.array([150, 400])
    keys, limits = dataset_keys(random_key(2), 60), system_limits(system, horizon)
    losses, controls, converged = finite_n_checks.losses_and_controls(
        system, keys, lengths, horizon, False, limits
    )
    values, flags, _ = chunk_losses(system, keys, lengths, horizon, "levenberg-marquardt", False)
    again = simulate_from_keys(system, keys, 400)
    expected = finite_n_checks.control_variates(system, horizon, lengths, again, False, limits)
    assert np.array_equal(converged, flags)
    for name in ("SS", "I", "MS"):
        assert np.array_equal(losses[name], values[name])
        assert np.array_equal(controls[name], expected[name])
    assert np.all(np.abs(controls["SS"]) > 0) and np.all(controls["MS"] == 0)


def test_monte_carlo_curves_of_a_well_specified_system_are_excess_losses():
    curves = finite_n_checks.monte_carlo_excess_curves(
        well_specified_system(0.5), 2, [50, 100], 20, seed=shifted_seed(1)
    )
    assert curves.bias == {"SS": 0.0, "I": 0.0, "MS": 0.0}
    assert all(np.all(curves.losses[name] > 0) for name in ("SS", "I", "MS"))


def _advice_on_fake_curves(monkeypatch, lead_in_errors):
    """monte_carlo_advice on curves made to order: at the user's N (300) MS leads I by
    ``lead_in_errors`` paired SE exactly (SS far behind); at every other N of the grid I is
    best, so reading the answer off another N changes it."""
    system, horizon, length, n_datasets = misspecified_system(0.75), 3, 300, 100
    noise = random_generator(5).standard_normal(n_datasets)
    noise = (noise - noise.mean()) / noise.std(ddof=1) * math.sqrt(n_datasets)  # SE exactly 1

    def fake(system, horizon, lengths, n_datasets, seed, stationary_start, constants, mean):
        at = lengths == length
        base = np.where(at, 10.0, 20.0) + 1.0 / lengths
        losses = {
            "SS": np.tile(base + 50.0, (n_datasets, 1)),
            "I": np.tile(base + np.where(at, 0.0, -1.0), (n_datasets, 1)),
        }
        losses["MS"] = losses["I"] - np.where(at, lead_in_errors, -3.0) + np.outer(noise, at)
        zeros = dict.fromkeys(losses, np.zeros((n_datasets, lengths.size)))
        return finite_n_checks.MonteCarloCurves(
            lengths, losses, zeros, constants.bias, np.zeros(lengths.size, int), mean
        )

    monkeypatch.setattr(finite_n_checks, "monte_carlo_excess_curves", fake)
    report = finite_n_checks.monte_carlo_advice(system, horizon, length, n_datasets)
    return report, fake, system, horizon, length, n_datasets


@pytest.mark.parametrize(("lead", "clear"), [(2.5, False), (3.5, True)])
def test_monte_carlo_advice_is_clear_only_beyond_the_clear_margin(monkeypatch, lead, clear):
    """A lead of 2.5 paired SE is not clear (at 2 SE it would be), one of 3.5 is."""
    report, *_ = _advice_on_fake_curves(monkeypatch, lead)
    assert report["best"] == "MS"
    assert report["best_is_clear"] is clear
    assert finite_n_checks.is_clear(-3.01, 1.0) and not finite_n_checks.is_clear(-2.99, 1.0)


def test_monte_carlo_advice_reads_the_users_length(monkeypatch):
    """expected_loss is the curves' E L at the user's N, not at the grid's largest N."""
    report, fake, system, horizon, length, n_datasets = _advice_on_fake_curves(monkeypatch, 3.5)
    constants = fs.finite_sample_constants(system, horizon)
    lengths = np.union1d(finite_n_checks.crossover_grid(system, horizon, constants, 24), [length])
    assert lengths.max() > length
    curves = fake(system, horizon, lengths, n_datasets, 0, False, constants, "known")
    expected = finite_n_checks.monte_carlo_expected_losses(curves, system, horizon)
    at = int(np.flatnonzero(lengths == length)[0])
    for name, (means, errors) in expected.items():
        assert report["expected_loss"][name]["mean"] == pytest.approx(means[at], rel=1e-12)
        assert report["expected_loss"][name]["standard_error"] == pytest.approx(errors[at])
        assert abs(means[-1] - means[at]) > 1.0
