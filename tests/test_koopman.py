"""The nonlinear system of Section VI: lifting, exact moments, limits and Fig. 6 orderings."""

import warnings

import numpy as np
import pytest

from msbook.experiments.montecarlo import horizon_curves
from msbook.fit.estimators import multi_step_predictor
from msbook.models import koopman, moments
from msbook.models.grams import regression_grams
from msbook.models.loss import empirical_loss
from msbook.models.seeds import random_generator, random_key, shifted_seed
from msbook.models.simulation import dataset_keys
from msbook.theory import koopman as koopman_theory
from msbook.theory.koopman import bayes_predictor, limit_losses

WELL = koopman.well_specified_koopman()
MISS = koopman.misspecified_koopman()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"mu": 1.0},
        {"lam": -1.2},
        {"sigma_w": -0.1},
        {"sigma_v": float("nan")},
        {"C": np.ones((1, 3))},
        {"noise_parameter": "std"},
    ],
)
def test_invalid_systems_are_refused(kwargs):
    with pytest.raises(ValueError):
        koopman.KoopmanSystem(**kwargs)


def test_noise_parameter_reading():
    assert koopman.KoopmanSystem(sigma_w=0.1).process_variance == pytest.approx(0.01)
    variance = koopman.KoopmanSystem(sigma_w=0.1, noise_parameter="variance")
    assert variance.process_variance == pytest.approx(0.1)
    assert MISS.sensor_variance == pytest.approx(0.16)
    assert WELL.is_well_specified and not MISS.is_well_specified


def test_stationary_moments_match_hand_derivation():
    system = koopman.KoopmanSystem(mu=0.8, lam=0.6, sigma_w=0.3)
    s, mu, lam = system.process_variance, system.mu, system.lam
    M = koopman.stationary_second_moment(system)
    p2 = s / (1 - mu**2)
    p4 = (6 * mu**2 * s * p2 + 3 * s**2) / (1 - mu**4)
    mean_q = -lam * p2 / (1 - lam)  # E q = lam (E q - E p^2)
    assert M[0, 0] == pytest.approx(p2) and M[2, 3] == pytest.approx(p2)
    assert M[2, 2] == pytest.approx(p4)
    assert M[1, 3] == pytest.approx(mean_q)
    assert M[0, 3] == pytest.approx(0, abs=1e-14)
    # E[q p^2] and E q^2 from q_{t+1} = lam (q_t - p_t^2) + w_q, p_{t+1}^2 = mu^2 p_t^2 +
    # 2 mu p_t w_p + w_p^2, the noises independent of the state and of each other:
    #   E[q p^2] (1 - lam mu^2) = -lam mu^2 E p^4 + lam s (E q - E p^2)
    #   E q^2 (1 - lam^2) = lam^2 (E p^4 - 2 E[q p^2]) + s
    q_p2 = (-lam * mu**2 * p4 + lam * s * (mean_q - p2)) / (1 - lam * mu**2)
    q2 = (lam**2 * (p4 - 2 * q_p2) + s) / (1 - lam**2)
    assert M[1, 2] == pytest.approx(q_p2, rel=1e-12)
    assert M[1, 1] == pytest.approx(q2, rel=1e-12)


def test_mean_dynamics_is_the_conditional_mean():
    """E[x̃_{t+1} | x̃_t] = Ā x̃_t: average many one-step draws from one fixed state."""
    system = koopman.KoopmanSystem(mu=0.7, lam=0.5, sigma_w=0.5)
    state = np.array([0.8, -0.3])
    noise = np.sqrt(system.process_variance) * random_generator(1).standard_normal((400_000, 2))
    p = system.mu * state[0] + noise[:, 0]
    q = system.lam * (state[1] - state[0] ** 2) + noise[:, 1]
    draws = np.column_stack([p, q, p**2, np.ones_like(p)])
    lifted = np.array([state[0], state[1], state[0] ** 2, 1.0])
    expected = koopman.mean_dynamics(system) @ lifted
    errors = draws.std(axis=0) / np.sqrt(draws.shape[0]) + 1e-15
    assert np.all(np.abs(draws.mean(axis=0) - expected) < 4 * errors)


@pytest.mark.parametrize("system", [WELL, MISS], ids=["well", "miss"])
def test_population_loss_matches_evaluation_rollouts(system):
    """Closed-form L(G) against the mean H-step error on long, independent evaluation data."""
    horizon = 4
    d_y = system.output_dim
    rng = random_generator(0)
    predictors = [
        np.vstack([np.linalg.matrix_power(0.8 * np.eye(d_y), h) for h in range(1, horizon + 1)]),
        0.3 * rng.standard_normal((horizon * d_y, d_y)),
    ]
    if system.is_well_specified:
        predictors.append(bayes_predictor(system, horizon))
    data = koopman.simulate_koopman(system, dataset_keys(random_key(3), 40), 5000, burn_in=300)
    grams = regression_grams(data.outputs, data.inputs, horizon, np.array([5000]))
    population = moments.population_grams(system, horizon)
    for G in predictors:
        per_trajectory = np.asarray(empirical_loss(G, grams))[:, 0]
        error = per_trajectory.std(ddof=1) / np.sqrt(per_trajectory.size)
        exact = float(empirical_loss(G, population))
        assert abs(per_trajectory.mean() - exact) < 4 * error


def test_limits_well_specified_all_equal_bayes():
    """With C = I the conditional mean is linear in x̃: SS, I and MS all tend to it.

    The closed forms come from the moments behind the Bayes map, so they are also checked
    against simulated autocovariances: the residual of the H-step least squares on long
    rollouts estimates min_G L(G) without them (4 SE, plus its O(d_z / n) downward bias).
    """
    horizon, length = 8, 20_000
    limits = limit_losses(WELL, horizon)
    for name in ("SS", "I", "MS"):
        assert limits[name] == pytest.approx(limits["Bayes"], rel=1e-9)
    data = koopman.simulate_koopman(WELL, dataset_keys(random_key(6), 32), length, burn_in=300)
    grams = regression_grams(data.outputs, data.inputs, horizon, np.array([length]))
    residual = np.asarray(empirical_loss(multi_step_predictor(grams), grams))[:, 0]
    error = residual.std(ddof=1) / np.sqrt(residual.size)
    tolerance = 4 * error + residual.mean() * WELL.output_dim / (length - horizon)
    for name in ("SS", "I", "MS", "Bayes"):
        assert abs(limits[name] - residual.mean()) < tolerance


def test_limits_misspecified_ordered():
    limits = limit_losses(MISS, 8)
    assert limits["MS"] < limits["I"] < limits["SS"]
    assert np.isnan(limits["Bayes"])


def _z_scores(curves, first, second):
    mean, error = curves.paired_difference(first, second)
    return mean / error


@pytest.mark.checks("Fig. 6")
def test_fig6_orderings_at_reduced_scale():
    """The chapter's claims: SS < I < MS (well-specified), MS < I < SS (misspecified)."""
    well = horizon_curves(WELL, [10], 100, 300, seed=shifted_seed(0))
    miss = horizon_curves(MISS, [10], 100, 300, seed=shifted_seed(0))
    assert well.converged.all() and miss.converged.all()
    assert _z_scores(well, "I", "SS")[0] > 3 and _z_scores(well, "MS", "I")[0] > 3
    assert _z_scores(miss, "SS", "I")[0] > 3 and _z_scores(miss, "I", "MS")[0] > 3


@pytest.mark.checks("Fig. 6")
def test_variance_reading_breaks_the_misspecified_ordering():
    """Reading sigma as a variance, MS is no longer the best at long horizons."""
    system = koopman.misspecified_koopman(noise_parameter="variance")
    curves = horizon_curves(system, [20], 100, 300, seed=shifted_seed(0))
    assert _z_scores(curves, "MS", "I")[0] > 3


def test_horizon_curves_reproducible_and_chunk_invariant():
    first = horizon_curves(MISS, [3, 6], 6, 120, seed=shifted_seed(5), chunk_size=4)
    second = horizon_curves(MISS, [3, 6], 6, 120, seed=shifted_seed(5), chunk_size=6)
    for name in ("SS", "I", "MS"):
        np.testing.assert_allclose(first.values[name], second.values[name], rtol=1e-10)


def test_horizon_curves_rejects_bad_input():
    with pytest.raises(ValueError, match="too short"):
        horizon_curves(WELL, [25], 4, 20, seed=shifted_seed(0))
    with pytest.raises(ValueError, match="n_datasets"):
        horizon_curves(WELL, [5], 1, 300, seed=shifted_seed(0))


def test_the_old_names_warn_and_resolve_to_the_models_layer():
    """msbook.theory.koopman keeps the system's names one release, each with a warning."""
    moved = {"KoopmanSystem": koopman, "simulate_koopman": koopman, "population_grams": moments}
    for name, module in moved.items():
        with pytest.warns(DeprecationWarning, match=f"{module.__name__}.{name}"):
            assert getattr(koopman_theory, name) is getattr(module, name)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert koopman_theory.limit_losses is limit_losses
        with pytest.raises(AttributeError):
            koopman_theory.no_such_name  # noqa: B018
