"""msbook.experiments.finite_n_checks: the Monte Carlo checks of the finite-N theory."""

import math

import numpy as np
import pytest
from helpers import vector_output_system

from msbook.experiments import finite_n_checks
from msbook.models.systems import (
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.theory import finite_sample as fs


def test_monte_carlo_crossover_recovers_a_known_root():
    rng = np.random.default_rng(0)
    lengths = np.geomspace(50, 2000, 30)
    b, c = 0.02, -6.0  # root at N = 300
    noise = 0.002 * rng.standard_normal((4000, lengths.size))
    estimate, error = finite_n_checks.monte_carlo_crossover(b + c / lengths + noise, lengths)
    assert abs(estimate - 300) < 4 * error and error < 10
    # For a sign slip in the delta method's gradient or a doubled SE: with i.i.d. noise of
    # s.d. sigma, each dataset's (b_i, c_i) on the window's design X has covariance
    # sigma^2 (X^T X)^{-1}, so the exact SE of -mean(c)/mean(b) at the true (b, c) is
    # sqrt(g^T sigma^2 (X^T X)^{-1} g / n) with g = (c/b^2, -1/b). The reported SE (from the
    # sample covariance) must agree within 5 % (its own sampling error is about 1 %).
    above = np.flatnonzero(lengths > 300)[0]
    window = (lengths >= lengths[above - 1] / 1.6) & (lengths <= lengths[above] * 1.6)
    design = np.column_stack([np.ones(window.sum()), 1 / lengths[window]])
    gradient = np.array([c / b**2, -1 / b])
    exact = np.sqrt(0.002**2 * gradient @ np.linalg.inv(design.T @ design) @ gradient / 4000)
    assert error == pytest.approx(exact, rel=0.05)
    flat, flat_error = finite_n_checks.monte_carlo_crossover(np.ones((10, lengths.size)), lengths)
    assert math.isnan(flat) and math.isnan(flat_error)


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
        system, horizon, length, n_datasets=1000, seed=seed, constants=constants
    )
    for name, check in checks.items():
        assert check.unconverged == 0
        assert abs(check.estimate - constants.variance[name]) < 3 * check.standard_error, name
        assert check.standard_error < 0.06 * constants.variance[name]


def test_monte_carlo_curves_extend_the_scaled_excess_to_many_lengths():
    """At its longest N the curves are :func:`monte_carlo_scaled_excess` on the same datasets;
    the paired difference is the difference of the two controlled means."""
    system, horizon = misspecified_system(0.75), 3
    constants = fs.finite_sample_constants(system, horizon)
    single = finite_n_checks.monte_carlo_scaled_excess(
        system, horizon, 400, 60, seed=2, constants=constants
    )
    curves = finite_n_checks.monte_carlo_excess_curves(
        system, horizon, [400, 150], 60, seed=2, constants=constants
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
    import jax

    from msbook.experiments.montecarlo import chunk_losses
    from msbook.models.simulation import dataset_keys, simulate_from_keys
    from msbook.theory.limits import system_limits

    system, horizon, lengths = misspecified_system(0.75), 3, np.array([150, 400])
    keys, limits = dataset_keys(jax.random.key(2), 60), system_limits(system, horizon)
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
        well_specified_system(0.5), 2, [50, 100], 20, seed=1
    )
    assert curves.bias == {"SS": 0.0, "I": 0.0, "MS": 0.0}
    assert all(np.all(curves.losses[name] > 0) for name in ("SS", "I", "MS"))
