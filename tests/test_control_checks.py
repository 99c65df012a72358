"""msbook.experiments.control_checks: the Monte Carlo of the closed loops and of c_X."""

import numpy as np
import pytest
from helpers import assert_loop_report

from msbook.experiments import control_checks
from msbook.experiments.control_checks import ControlCurves, control_curves, wilson_interval
from msbook.experiments.montecarlo import fit_predictors
from msbook.models.seeds import random_generator, random_key, shifted_seed
from msbook.models.simulation import dataset_keys
from msbook.models.systems import well_specified_system
from msbook.theory import control_asymptotics as theory
from msbook.theory.control import (
    CLIP_LEVEL,
    feedback_gain,
)


@pytest.mark.checks("Prop. V.1", "Lemma C.1")
def test_constants_match_a_monte_carlo():
    """N E[J(K(Ĝ_N)) - J(K(G*))] extrapolated over N = 1000..3000 (100 datasets, a = 0.5,
    H = 10) within 4 standard errors of c_X, for SS, I and MS."""
    system, horizon = well_specified_system(0.5), 10
    curves = control_curves(
        system, horizon, np.array([1000, 1500, 2200, 3000]), 100, seed=shifted_seed(31)
    )
    measured = control_checks.monte_carlo_constants(curves, system, 1000)
    constants = theory.second_order_constants(system, horizon)
    for name, (estimate, error) in measured.items():
        assert abs(estimate - constants[name]) < 4 * error, (name, estimate, constants[name])


def test_control_curves_values_are_the_loops_of_the_fitted_predictors():
    """Every stored rho and cost recomputed from the predictors fitted on the same datasets
    (numpy eigenvalues, scipy's Lyapunov solver)."""
    system = well_specified_system(0.9)
    lengths, horizon = np.array([80, 200]), 5
    curves = control_curves(system, horizon, lengths, n_datasets=4, seed=shifted_seed(3))
    predictors, _ = fit_predictors(system, dataset_keys(random_key(3), 4), lengths, horizon)
    for name, G in predictors.items():
        gains = np.asarray(feedback_gain(G, 2, 1))
        for dataset in range(4):
            for g in range(lengths.size):
                cost = curves.cost[name][dataset, g]
                assert_loop_report(
                    system,
                    gains[dataset, g],
                    curves.spectral_radius[name][dataset, g],
                    float(cost) if np.isfinite(cost) else None,
                )
                assert curves.clipped_cost[name][dataset, g] == pytest.approx(
                    -np.logaddexp(-cost, -CLIP_LEVEL), rel=1e-12
                )


def test_bands_and_wilson_intervals():
    """The error bars of Figs. 4 and 5: mean ± SE per N, and Wilson's interval, against
    their formulas (Wilson: (k + z^2/2 ± z sqrt(k (n-k) / n + z^2 / 4)) / (n + z^2))."""
    rng = random_generator(0)
    radius = {name: rng.uniform(0.5, 1.2, (40, 3)) for name in ("SS", "I", "MS")}
    cost = {name: rng.uniform(1, 5, (40, 3)) for name in radius}
    curves = ControlCurves(np.array([10, 20, 30]), radius, cost, cost, np.ones((40, 3), bool), 5, 0)
    mean, error = curves.band("spectral_radius", "I")
    np.testing.assert_allclose(mean, radius["I"].mean(axis=0), rtol=1e-14, atol=0)
    np.testing.assert_allclose(error, radius["I"].std(axis=0, ddof=1) / np.sqrt(40), rtol=1e-14)
    fraction, low, high = curves.stabilising_fraction("MS")
    k, n, z = (radius["MS"] < 1).sum(axis=0), 40, 1.959963984540054
    centre, half = k + z**2 / 2, z * np.sqrt(k * (n - k) / n + z**2 / 4)
    np.testing.assert_allclose(fraction, k / n, rtol=1e-14)
    np.testing.assert_allclose(low, (centre - half) / (n + z**2), rtol=1e-9)
    np.testing.assert_allclose(high, (centre + half) / (n + z**2), rtol=1e-9)
    low, high = wilson_interval(np.array([0, 100]), 100)
    assert low[0] == 0 and high[0] == pytest.approx(z**2 / (100 + z**2), rel=1e-9)
    assert high[1] == pytest.approx(1) and low[1] == pytest.approx(100 / (100 + z**2), rel=1e-9)


def test_control_curves_shapes_and_seed():
    # the datasets, lengths and horizon of the test above: its programs serve the first call
    system = well_specified_system(0.9)
    first = control_curves(system, 5, [80, 200], n_datasets=4, seed=shifted_seed(3))
    second = control_curves(system, 5, [80, 200], n_datasets=4, seed=shifted_seed(3), chunk_size=2)
    assert first.spectral_radius["SS"].shape == (4, 2)
    for name in ("SS", "I", "MS"):
        # Other chunk sizes are other batch shapes: equal to rounding, not bitwise (see
        # test_montecarlo.test_same_seed_same_numbers_independent_of_chunking).
        np.testing.assert_allclose(
            first.spectral_radius[name], second.spectral_radius[name], rtol=1e-10, atol=0
        )


def test_constants_against_theory_reads_a_summary_in_standard_errors():
    """On a summary whose Monte Carlo is c_X + 2 SE with SE = c_X / 20: z = 2 and SE / c_X =
    1/20 for every estimator, with c_X this code's at the summary's H."""
    constants = theory.second_order_constants(well_specified_system(0.5), 4)
    summary = {
        "config": {"H": 4},
        "constants": {
            "0.5": {
                name: {"monte_carlo": c + 2 * c / 20, "standard_error": c / 20}
                for name, c in constants.items()
            }
        },
    }
    result = control_checks.constants_against_theory(summary)
    assert set(result) == {("0.5", name) for name in constants}
    for z, relative in result.values():
        assert z == pytest.approx(2.0, rel=1e-9) and relative == pytest.approx(0.05, rel=1e-9)
