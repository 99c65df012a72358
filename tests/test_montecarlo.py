import jax
import numpy as np
import pytest

from msbook.asymptotics import reducible_errors
from msbook.moments import stationary_state_covariance
from msbook.montecarlo import ESTIMATORS, length_grid, loss_curves
from msbook.simulation import simulate
from msbook.systems import well_specified_system


def _check_against_closed_forms(system, horizon, n_datasets, seed):
    curves = loss_curves(
        system, horizon, length_grid(200, 2500, 12), n_datasets=n_datasets, seed=seed
    )
    assert curves.converged.all()
    closed = reducible_errors(system, horizon)
    for name in ESTIMATORS:
        estimate, standard_error = curves.extrapolated(name, min_length=200)
        # deterministic seed; 3.5 standard errors leaves room for no accident, yet a wrong
        # constant (e.g. a missing input term, or swapping I for SS) is many SE away
        assert abs(estimate - closed[name]) < 3.5 * standard_error, (name, estimate, closed)
        assert standard_error < 0.06 * closed[name]
    return curves, closed


def test_closed_forms_match_monte_carlo_paper_system():
    _check_against_closed_forms(well_specified_system(0.5), 5, n_datasets=800, seed=11)


def test_closed_forms_match_monte_carlo_rich_system(rich_system):
    curves, closed = _check_against_closed_forms(rich_system, 3, n_datasets=800, seed=12)
    # the three constants are distinguishable at this scale, so the test has power
    assert closed["I"] - closed["SS"] > 4 * curves.extrapolated("I", 200)[1]


def test_same_seed_same_numbers_independent_of_chunking():
    system = well_specified_system(0.75)
    lengths = np.array([30, 60, 90])
    first = loss_curves(system, 3, lengths, n_datasets=10, seed=5, chunk_size=3)
    again = loss_curves(system, 3, lengths, n_datasets=10, seed=5, chunk_size=3)
    second = loss_curves(system, 3, lengths, n_datasets=10, seed=5, chunk_size=10)
    other = loss_curves(system, 3, lengths, n_datasets=10, seed=6)
    for name in ESTIMATORS:
        # Same seed, same shapes, same machine: bitwise equal (XLA is deterministic on CPU).
        assert np.array_equal(first.values[name], again.values[name])
        # Another chunking changes the batch shapes, and XLA may vectorise differently: the
        # last bits move (one ulp, 5.6e-17, was seen). Rounding of 1e-16 relative, amplified
        # by the conditioning of the least-squares and LM solves (here < 1e4), stays far below
        # 1e-10; a dataset given another key would change the losses by O(1).
        np.testing.assert_allclose(first.values[name], second.values[name], rtol=1e-10, atol=0)
        assert np.all(np.abs(first.values[name] - other.values[name]) > 1e-6 * first.values[name])


def test_simulation_is_reproducible_and_stationary_start():
    system = well_specified_system(0.9)
    a = simulate(system, jax.random.key(0), 4, 50)
    b = simulate(system, jax.random.key(0), 4, 50)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.inputs, b.inputs)
    assert np.allclose(a.outputs, a.states)  # C = I, D_v = 0
    first = simulate(system, jax.random.key(1), 20000, 1, stationary_start=True).states[:, 0]
    empirical = np.cov(np.asarray(first).T)
    assert np.allclose(empirical, stationary_state_covariance(system), rtol=0.05, atol=0.05)
    cold = simulate(system, jax.random.key(1), 20000, 1).states[:, 0]
    assert np.allclose(np.cov(np.asarray(cold).T), system.B @ system.B.T + np.eye(2), atol=0.05)


def test_bad_monte_carlo_input():
    with pytest.raises(ValueError, match="lengths"):
        loss_curves(well_specified_system(0.5), 5, [8, 50], 10, seed=0)
    with pytest.raises(ValueError, match="H must be"):
        loss_curves(well_specified_system(0.5), 0, [50], 10, seed=0)
