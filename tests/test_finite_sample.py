import dataclasses

import numpy as np
import pytest
from helpers import vector_output_system

from msbook.models.grams import regression_grams
from msbook.models.loss import loss_from_grams
from msbook.models.moments import output_input_window_covariance, population_grams
from msbook.models.seeds import random_generator, random_key
from msbook.models.simulation import simulate
from msbook.models.systems import (
    LinearSystem,
    misspecified_controlled_system,
    misspecified_system,
    scalar_system,
    well_specified_system,
)
from msbook.theory import asymptotics
from msbook.theory import finite_sample as fs
from msbook.theory.limits import system_limits


def vector_output_input_system() -> LinearSystem:
    """The vector-output system with one input."""
    base = vector_output_system()
    return LinearSystem(base.A, np.array([[0.0], [1.0], [0.5]]), base.Bw, base.C, base.Dv)


def random_symmetric(rng, size):
    matrix = rng.standard_normal((size, size))
    return (matrix + matrix.T) / 2


# --- 1. the well-specified case is Section III -----------------------------------------------


@pytest.mark.parametrize(
    "system",
    [well_specified_system(0.5), well_specified_system(0.9), scalar_system(0.7)],
    ids=["ws-0.5", "ws-0.9", "scalar-0.7"],
)
@pytest.mark.parametrize("stationary_start", [False, True])
def test_well_specified_reduces_to_section_iii(system, stationary_start):
    """The expansions of a well-specified system are Section III's closed forms, which the
    entry point returns for it: the same B(X), v_X and (zero) start-up terms."""
    horizon = 5
    constants = fs.expansion_constants(system, horizon, stationary_start)
    closed = asymptotics.reducible_errors(system, horizon)
    entry = fs.finite_sample_constants(system, horizon, stationary_start)
    assert entry.reducible_error == closed and entry.stationary_start == stationary_start
    for name in ("SS", "I", "MS"):
        assert constants.reducible_error[name] == pytest.approx(closed[name], rel=1e-9)
        # the limits are the truth, a minimiser of L: no start-up term for any estimator
        assert abs(constants.first_order[name]) < 1e-9 * closed[name]
        assert entry.first_order[name] == 0.0
        assert constants.bias[name] == pytest.approx(entry.bias[name], rel=1e-9)
        assert entry.bias[name] == asymptotics.noise_floor(system, horizon)


def test_well_specified_with_two_inputs(rich_system):
    constants = fs.expansion_constants(rich_system, 3)
    closed = asymptotics.reducible_errors(rich_system, 3)
    for name in ("SS", "I", "MS"):
        assert constants.reducible_error[name] == pytest.approx(closed[name], rel=1e-9)
    assert fs.finite_sample_constants(rich_system, 3).reducible_error == closed


def test_the_entry_point_expands_a_misspecified_system_and_any_given_limits():
    system = misspecified_system(0.75)
    expanded = fs.expansion_constants(system, 4)
    assert fs.finite_sample_constants(system, 4) == expanded
    well = well_specified_system(0.9)
    limits = system_limits(well, 4)
    assert fs.finite_sample_constants(well, 4, limits=limits) == fs.expansion_constants(
        well, 4, limits=limits
    )


def test_the_reducible_error_is_its_components_and_variance_a_deprecated_alias():
    """v_X = first_order + second_order + mean_term under its one name; the old name warns
    and gives the same numbers."""
    constants = fs.finite_sample_constants(misspecified_system(0.75), 3, mean="estimated")
    for name in ("SS", "I", "MS"):
        parts = constants.first_order[name] + constants.second_order[name]
        assert constants.reducible_error[name] == parts + constants.mean_term[name]
    with pytest.warns(DeprecationWarning, match="reducible_error"):
        assert constants.variance == constants.reducible_error


def test_the_constants_carry_the_convergence_of_their_limits():
    """converged: every estimator for a well-specified system's closed forms; the population
    limits' flags for the expansions, an unconverged I included."""
    well = fs.finite_sample_constants(well_specified_system(0.5), 3)
    assert well.converged == {"SS": True, "I": True, "MS": True}
    limits = system_limits(misspecified_system(0.75), 3)
    assert fs.finite_sample_constants(misspecified_system(0.75), 3).converged == limits.converged
    failed = dataclasses.replace(limits, intermediate=limits.intermediate._replace(converged=False))
    constants = fs.finite_sample_constants(misspecified_system(0.75), 3, limits=failed)
    assert constants.converged == {"SS": True, "I": False, "MS": True}


@pytest.mark.parametrize("system", [misspecified_system(0.75), vector_output_input_system()])
def test_horizon_one_all_three_coincide(system):
    # at H = 1 the rolled-out class is every predictor and all three use the same regression
    constants = fs.finite_sample_constants(system, 1)
    values = [constants.reducible_error[name] for name in ("SS", "I", "MS")]
    assert values == pytest.approx([values[2]] * 3, rel=1e-9)
    assert constants.first_order["SS"] == pytest.approx(0.0, abs=1e-9 * values[2])


# --- expansions: gradients, Hessians, the MS trace formula -----------------------------------


@pytest.mark.parametrize("system", [misspecified_system(0.9), misspecified_controlled_system(0.75)])
def test_gradient_vanishes_only_at_minimisers(system):
    expansions = fs.loss_expansions(system, 4)
    scale = np.abs(expansions["SS"].gradient).max()
    assert scale > 1e-3  # SS's limit is not a minimiser of the multi-step loss
    for name in ("I", "MS"):
        assert np.abs(expansions[name].gradient).max() < 1e-8 * max(1.0, scale)


@pytest.mark.parametrize(
    "system",
    [misspecified_system(0.5), vector_output_system(), misspecified_controlled_system(0.6)],
    ids=["misspecified", "vector-output", "with-input"],
)
def test_multi_step_trace_formula_matches_factor_route(system):
    horizon = 3
    limits = system_limits(system, horizon)
    lags = fs.lag_covariances(system, horizon)
    by_factors = fs.loss_expansions(system, horizon, limits)["MS"].second_order_term(lags)
    assert fs.multi_step_second_order_term(limits, lags) == pytest.approx(by_factors, rel=1e-10)


def _second_difference(function, step):
    return (function(step) - 2 * function(0.0) + function(-step)) / step**2


@pytest.mark.parametrize(
    "system", [misspecified_system(0.9), vector_output_input_system()], ids=["scalar", "vector"]
)
def test_hessians_match_finite_differences(system):
    """D²h_X[E, E] against second differences of L(G(φ_X(Σ + s E))), φ_I solved anew."""
    horizon = 3
    limits = system_limits(system, horizon)
    expansions = fs.loss_expansions(system, horizon, limits)
    start = (limits.intermediate.G_y, limits.intermediate.G_u)
    d_z = {
        "SS": system.output_dim + system.input_dim,
        "I": system.output_dim + horizon * system.input_dim,
        "MS": system.output_dim + horizon * system.input_dim,
    }
    rng = random_generator(1)
    for name, expansion in expansions.items():
        direction = random_symmetric(rng, expansion.moments.shape[0])

        def excess(s, name=name, expansion=expansion, direction=direction):
            G = fs.predictor_from_moments(
                name, expansion.moments + s * direction, horizon, d_z[name], start
            )
            return float(loss_from_grams(G, limits.multi_grams)) - limits.losses[name]

        slope = (excess(1e-5) - excess(-1e-5)) / 2e-5
        assert slope == pytest.approx(np.sum(expansion.gradient * direction), rel=1e-6, abs=1e-7)
        exact = expansion.hessian(direction, direction)
        fine, coarse = _second_difference(excess, 1e-3), _second_difference(excess, 2e-3)
        # the second difference's error: its h^2 truncation, which the coarse step has four
        # times over, and the rounding of the losses (and of I's refit), amplified by 1 / h^2;
        # twice the two steps' difference bounds both, with a floor for what they share
        tolerance = 2 * abs(fine - coarse) + 1e-6 * abs(exact)
        assert abs(fine - exact) < tolerance, (name, fine, coarse, exact)


# --- lags: the closed-form long-run sum --------------------------------------------------------


@pytest.mark.parametrize(
    "system", [misspecified_system(0.75), vector_output_input_system()], ids=["scalar", "vector"]
)
def test_lag_covariances_match_the_window(system):
    horizon = 3
    lags = fs.lag_covariances(system, horizon)
    for lag in (0, 1, horizon, horizon + 1, horizon + 4, 3 * horizon):
        window = output_input_window_covariance(system, lag + horizon)
        first = fs.stacked_index(system, horizon, lag + horizon, 0)
        later = fs.stacked_index(system, horizon, lag + horizon, lag)
        assert np.allclose(lags.at(lag), window[np.ix_(first, later)], rtol=1e-12, atol=1e-12)
        assert np.allclose(lags.at(-lag), window[np.ix_(later, first)], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("a", [0.75, 0.95])  # 0.75: a defective A (a Jordan block)
def test_long_run_sum_matches_a_long_truncation(a):
    """Closed-form tail against sum_{abs(τ) <= 3000}: the truncation error is below
    ~3000^2 rho(A)^6000 (< 1e-125) times the scale, so only rounding separates them."""
    system = misspecified_system(a)
    horizon = 4
    lags = fs.lag_covariances(system, horizon)
    rng = random_generator(2)
    size = lags.explicit.shape[1]
    first, second = random_symmetric(rng, size), random_symmetric(rng, size)

    def quadratic(gamma):
        return np.trace(first @ gamma @ second @ gamma.T)

    truncated = sum(quadratic(lags.at(lag)) for lag in range(-3000, 3001))
    assert fs.long_run_sum(quadratic, lags) == pytest.approx(truncated, rel=1e-10)


def test_tail_directions_factorise_the_power_sum():
    A = np.array([[0.9, 1.0], [0.0, 0.9]])
    weights, directions = fs.tail_directions(A)
    powers = [np.linalg.matrix_power(A, k).T for k in range(1, 2000)]
    explicit = sum(np.einsum("ab,cd->abcd", X, X) for X in powers)
    factorised = np.einsum("m,mab,mcd->abcd", weights, directions, directions)
    assert np.allclose(factorised, explicit, rtol=1e-10, atol=1e-8)


def test_start_deficit_matches_simulation():
    """n (Σ - E Σ̂_n) from x_0 = 0 at n = 30, against the mean of 4,000 short rollouts."""
    system, count = misspecified_system(0.9), 30
    data = simulate(system, random_key(3), 4000, count + 1)
    grams = regression_grams(data.outputs, data.inputs, 1, np.array([count + 1]))
    zz, Yz, YY = (np.asarray(g)[:, 0] / count for g in grams[:3])
    sample = np.block([[zz, np.swapaxes(Yz, -1, -2)], [Yz, YY]])
    stationary = fs.full_moments(population_grams(system, 1))
    simulated = count * (stationary - sample)
    mean, error = simulated.mean(axis=0), simulated.std(axis=0, ddof=1) / np.sqrt(4000)
    deficit = fs.start_deficit(system, 1, count)
    assert np.all(np.abs(mean - deficit) < 4 * error)
    assert np.all(deficit > 10 * error)  # the start-up effect is resolved
    assert np.allclose(fs.start_deficit(system, 1, 10**6), fs.start_deficit(system, 1))
    assert not np.any(fs.start_deficit(system, 1, stationary_start=True))


# --- crossovers ---------------------------------------------------------------------------------


def test_crossover_lengths_on_hand_made_numbers():
    bias = {"SS": 3.0, "I": 2.0, "MS": 1.0}
    variance = {"SS": 10.0, "I": 30.0, "MS": 60.0}
    crossings = fs.crossover_lengths(bias, variance)
    assert crossings == pytest.approx({("SS", "I"): 20.0, ("SS", "MS"): 25.0, ("I", "MS"): 30.0})
    constants = fs.FiniteSampleConstants(
        1, bias, variance, dict.fromkeys(bias, 0.0), stationary_start=False
    )
    for (small_n_winner, large_n_winner), length in crossings.items():
        below, at, above = (constants.expected_loss(n) for n in (0.5 * length, length, 2 * length))
        assert below[small_n_winner] < below[large_n_winner]
        assert at[small_n_winner] == pytest.approx(at[large_n_winner])
        assert above[small_n_winner] > above[large_n_winner]


def test_crossover_lengths_leave_out_dominance_and_ties():
    # I beats SS at every N (lower bias and lower variance); MS ties I in bias
    bias = {"SS": 3.0, "I": 2.0, "MS": 2.0}
    variance = {"SS": 40.0, "I": 30.0, "MS": 60.0}
    assert fs.crossover_lengths(bias, variance) == {("SS", "MS"): 20.0}
    assert fs.crossover_lengths(dict.fromkeys(bias, 1.0), variance) == {}


def test_expected_losses_are_bias_plus_variance_over_n():
    """Plumbing: expected_losses is B + v / N of the same constants (the same path; no status
    row cites it as evidence)."""
    system, horizon, length = misspecified_system(0.75), 5, 400
    constants = fs.finite_sample_constants(system, horizon)
    expected = fs.expected_losses(system, horizon, length)
    for name in ("SS", "I", "MS"):
        assert expected[name] == pytest.approx(
            constants.bias[name] + constants.reducible_error[name] / length, rel=1e-12
        )
    assert constants.bias == pytest.approx(system_limits(system, horizon).losses, rel=1e-12)


# --- 2. the Monte Carlo agrees with the constants ----------------------------------------------


def test_a_degenerate_minimiser_is_refused():
    """For an expansion that inverts a singular Hessian: the implicit-function step needs
    J > 0 at the minimiser, and a J with a zero eigenvalue must be refused, not inverted."""
    from msbook.theory.finite_sample import _minimiser_expansion

    G = np.zeros((1, 2))
    dG = np.eye(2).reshape(2, 1, 2)
    singular = np.diag([2.0, 0.0])
    with pytest.raises(ValueError, match="degenerate"):
        _minimiser_expansion("I", 1, np.eye(3), G, dG, np.zeros(2), singular)
    expansion = _minimiser_expansion("I", 1, np.eye(3), G, dG, np.zeros(2), np.diag([2.0, 1.0]))
    np.testing.assert_allclose(expansion.weights, np.diag([0.5, 1.0]))


@pytest.mark.checks("Finite-N constants v_X")
def test_the_start_up_term_of_ss_matches_a_monte_carlo_without_control_variates():
    """For a dropped or wrong start-up term (first_order_term returning 0, a sign, a factor):
    from x_0 = 0 the sample Gram is biased, E Σ̂_n = Σ - D(n) / n, so N <∇h_SS, Σ̂ - Σ> has
    mean N/n times the start-up term at n. Raw simulated Grams, no control variate (which uses
    start_deficit itself): within 4 SE of the theory, and the term resolved beyond 10 SE at
    a = 0.9, where it is a quarter of v_SS. The expectation is linear in Σ̂, so it holds at
    every N (short datasets keep the SE small)."""
    from msbook.theory.finite_sample import cheap_expansions, start_deficit

    system, horizon, length, n_datasets = misspecified_system(0.9), 5, 20, 8000
    constants = fs.finite_sample_constants(system, horizon)
    expansion = cheap_expansions(system, horizon, system_limits(system, horizon))["SS"]
    assert constants.first_order["SS"] == pytest.approx(
        expansion.first_order_term(start_deficit(system, 1)), rel=1e-12
    )
    assert (
        abs(constants.first_order["SS"]) > 0.2 * constants.reducible_error["SS"]
    )  # it matters here
    count = length - 1
    data = simulate(system, random_key(21), n_datasets, length)
    grams = regression_grams(data.outputs, data.inputs, 1, np.array([length]))
    zz, Yz, YY = (np.asarray(g)[:, 0] / count for g in grams[:3])
    sample = np.block([[zz, np.swapaxes(Yz, -1, -2)], [Yz, YY]])
    values = length * np.einsum("ab,iab->i", expansion.gradient, sample - expansion.moments)
    mean, error = values.mean(), values.std(ddof=1) / np.sqrt(n_datasets)
    expected = length / count * expansion.first_order_term(start_deficit(system, 1, count))
    assert abs(mean - expected) < 4 * error
    assert abs(mean) > 10 * error
