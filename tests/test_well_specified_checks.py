"""msbook.experiments.well_specified_checks: L(G) by rollouts, Adam's fits, Prop. III.4."""

from types import SimpleNamespace

import numpy as np
import pytest

from msbook.experiments import well_specified_checks as checks
from msbook.models.seeds import random_generator
from msbook.models.systems import well_specified_system


def test_the_loss_by_rollouts_is_the_mean_of_each_rollouts_error(monkeypatch):
    """On rollouts made to order: the Grams of the full length, G's empirical loss on each
    rollout, their mean and its standard error."""
    seen = {}

    def rollouts(system, key, n_datasets, length, stationary_start):
        seen.update(n=n_datasets, length=length, stationary=stationary_start)
        return SimpleNamespace(outputs="y", inputs="u")

    def grams(outputs, inputs, horizon, lengths):
        seen.update(horizon=horizon, lengths=lengths.tolist())
        return "grams"

    monkeypatch.setattr(checks, "simulate", rollouts)
    monkeypatch.setattr(checks, "regression_grams", grams)
    monkeypatch.setattr(checks, "empirical_loss", lambda G, g: np.array([[1.0], [2.0], [6.0]]))
    mean, error = checks.loss_by_rollouts(well_specified_system(0.5), None, 3, None, 3, 500)
    assert seen == {"n": 3, "length": 500, "stationary": True, "horizon": 3, "lengths": [500]}
    assert mean == pytest.approx(3.0) and error == pytest.approx(np.std([1, 2, 6], ddof=1) / 3**0.5)


def test_the_adam_gap_is_the_mean_absolute_difference_of_the_scaled_excess(monkeypatch):
    """On fits made to order (excess losses per dataset and N, so no compiled program runs):
    N excess of each fit, the mean |difference| with its standard error, the exact fit's level
    with its own, and each method's share of converged fits and median gradient norm."""
    lengths = np.array([50, 100])
    excess = {
        "levenberg-marquardt": np.array([[0.2, 0.1], [0.4, 0.3], [0.6, 0.2]]),
        "adam": np.array([[0.3, 0.1], [0.2, 0.4], [0.6, 0.1]]),
    }
    asked = []

    def fit(grams, G_y0, G_u0, horizon, method="levenberg-marquardt", max_steps=None):
        asked.append((grams, horizon, method, max_steps))
        converged = np.array([[True, True], [True, method != "adam"], [True, True]])
        norms = np.full((3, 2), 1e-12 if method != "adam" else 1e-3)
        return SimpleNamespace(excess=excess[method], converged=converged, gradient_norm=norms)

    monkeypatch.setattr(checks, "simulate", lambda *a, **k: SimpleNamespace(outputs=0, inputs=0))
    monkeypatch.setattr(checks, "regression_grams", lambda y, u, horizon, lengths, **_: horizon)
    monkeypatch.setattr(checks, "single_step_model", lambda grams: (0, 0))
    monkeypatch.setattr(checks, "intermediate_model", fit)
    monkeypatch.setattr(checks, "intermediate_predictor", lambda fit, horizon: fit)
    monkeypatch.setattr(checks, "excess_loss", lambda G, G_star, sigma_z: G.excess)
    gap = checks.adam_gap(well_specified_system(0.5), 3, lengths, 3, key=None, adam_steps=7)
    assert asked == [(3, 3, "levenberg-marquardt", None), (3, 3, "adam", 7)]
    scaled = {method: lengths * values for method, values in excess.items()}
    difference = np.abs(scaled["adam"] - scaled["levenberg-marquardt"])
    assert gap.gap == pytest.approx(difference.mean(axis=0))
    assert gap.gap_standard_error == pytest.approx(difference.std(axis=0, ddof=1) / np.sqrt(3))
    assert gap.scaled_excess == pytest.approx(scaled["levenberg-marquardt"].mean(axis=0))
    assert gap.converged == {"levenberg-marquardt": 1.0, "adam": pytest.approx(5 / 6)}
    assert gap.median_gradient_norm == {"levenberg-marquardt": 1e-12, "adam": 1e-3}


def test_the_random_systems_are_stable_fully_observed_and_of_every_size():
    rng = random_generator(4)
    systems = [checks.random_fully_observed_system(rng) for _ in range(60)]
    assert all(system.is_well_specified for system in systems)
    radii = [np.max(np.abs(np.linalg.eigvals(system.A))) for system in systems]
    assert 0.05 <= min(radii) and max(radii) <= 0.97 + 1e-12
    assert {system.A.shape[0] for system in systems} == {1, 2, 3}
    assert {system.B.shape[1] for system in systems} == {0, 1, 2}
    assert {system.Bw.shape[1] for system in systems} == {1, 2, 3}
    again = random_generator(4)
    assert np.array_equal(checks.random_fully_observed_system(again).A, systems[0].A)


def test_the_ordering_is_computed_on_each_system_at_its_own_horizon(monkeypatch):
    """Each system is drawn, then its horizon, from the one generator."""
    seen = []
    monkeypatch.setattr(checks, "reducible_errors", lambda system, h: seen.append(h) or {"H": h})
    rows = checks.ordering_on_random_systems(random_generator(4), 5, max_horizon=3)
    assert [row["H"] for row in rows] == seen and set(seen) <= {1, 2, 3} and len(seen) == 5
    rng = random_generator(4)
    checks.random_fully_observed_system(rng)
    assert seen[0] == int(rng.integers(1, 4))
