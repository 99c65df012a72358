"""msbook.theory.limits: the population limits of SS, I and MS from stationary Gram matrices."""

import numpy as np
import pytest

from msbook.models.grams import RegressionGrams
from msbook.models.loss import population_loss
from msbook.models.moments import population_grams
from msbook.models.rollout import rollout_predictor_numpy
from msbook.models.systems import (
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.theory import koopman
from msbook.theory.limits import (
    least_squares_limit,
    population_limits,
    rolled_out_minimum,
    starting_points,
    system_limits,
)


def test_least_squares_limit_is_the_normal_equations():
    grams = population_grams(misspecified_controlled_system(0.6), 3)
    G = least_squares_limit(grams)
    # the normal equations G S_zz = S_Yz, and no other G does better
    assert np.allclose(G @ grams.zz, grams.Yz, atol=1e-12)
    rng = np.random.default_rng(0)
    other = G + 1e-3 * rng.standard_normal(G.shape)
    assert population_loss(G, misspecified_controlled_system(0.6), 3) < population_loss(
        other, misspecified_controlled_system(0.6), 3
    )


def test_least_squares_limit_ignores_the_count():
    grams = population_grams(misspecified_system(0.5), 4)
    scaled = RegressionGrams(*(7.0 * np.asarray(g) for g in grams[:3]), np.asarray(7.0))
    assert np.allclose(least_squares_limit(scaled), least_squares_limit(grams), atol=1e-13)


def test_well_specified_limits_are_the_truth():
    """With C = I and D_v = 0 all three limits are G*: every estimator is consistent."""
    system = well_specified_system(0.75)
    limits = system_limits(system, 4)
    truth = rollout_predictor_numpy(system.A, system.B, 4)
    for name, G in limits.predictors.items():
        assert np.allclose(G, truth, atol=1e-8), name
    assert all(limits.converged.values())


@pytest.mark.parametrize("horizon", [1, 3, 8])
def test_misspecified_losses_are_the_population_losses_of_the_limits(horizon):
    system = misspecified_controlled_system(0.6)
    limits = system_limits(system, horizon)
    for name, G in limits.predictors.items():
        assert limits.losses[name] == pytest.approx(
            float(population_loss(G, system, horizon)), rel=1e-12
        )
    assert limits.intermediate.bias == pytest.approx(limits.losses["I"], rel=1e-10)
    if horizon == 1:  # one step: the three classes coincide
        assert limits.losses["SS"] == pytest.approx(limits.losses["MS"], rel=1e-10)


def test_rolled_out_minimum_is_no_worse_than_any_of_its_starts():
    system = misspecified_system(0.9)
    grams = population_grams(system, 6)
    single = least_squares_limit(population_grams(system, 1))
    starts = starting_points((single[:, :1], single[:, 1:]), least_squares_limit(grams), 0, 0)
    best = rolled_out_minimum(grams, 6, *starts)
    for G_y, G_u in zip(*starts, strict=True):
        start_loss = float(population_loss(rollout_predictor_numpy(G_y, G_u, 6), system, 6))
        assert best.bias <= start_loss + 1e-12 * abs(start_loss)
    assert best.converged and best.n_starts == starts[0].shape[0]


def test_koopman_limits_come_from_the_same_code():
    """koopman.limit_losses is population_limits on the lifted process's Grams."""
    system = koopman.misspecified_koopman(0.9)
    limits = population_limits(
        koopman.population_grams(system, 1), koopman.population_grams(system, 5), 5
    )
    losses = koopman.limit_losses(system, 5)
    for name in ("SS", "I", "MS"):
        assert losses[name] == pytest.approx(limits.losses[name], rel=1e-12)
    assert np.isnan(losses["Bayes"])
