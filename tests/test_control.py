import json
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import assert_loop_report

from msbook.experiments.margins import assert_exceeds
from msbook.experiments.montecarlo import fit_predictors, mean_and_standard_error
from msbook.models.rollout import true_predictor
from msbook.models.seeds import random_generator, random_key
from msbook.models.simulation import dataset_keys
from msbook.models.systems import (
    LinearSystem,
    misspecified_controlled_system,
    well_specified_system,
)
from msbook.run.cli import main
from msbook.theory import limits
from msbook.theory.control import (
    CLIP_LEVEL,
    clipped,
    closed_loop,
    feedback_gain,
    lqr,
    mpc_gain,
    population_gains,
)
from msbook.theory.control_asymptotics import second_order_constants


def test_mpc_gain_minimises_the_planned_cost():
    rng = random_generator(0)
    G = rng.standard_normal((6, 2 + 3))  # H = 3, d_y = 2, d_u = 1
    y = rng.standard_normal(2)
    K_H = np.asarray(mpc_gain(G, 2, 1))
    P, Q = G[:, :2], G[:, 2:]

    def cost(U):
        return np.sum((P @ y + Q @ U) ** 2) + np.sum(U**2)

    best = K_H @ y
    for _ in range(20):
        assert cost(best) <= cost(best + 1e-3 * rng.standard_normal(3))


def test_true_predictor_mpc_is_lqr_at_long_horizon():
    system = well_specified_system(0.9)
    K_lqr, lqr_cost = lqr(system)
    assert float(closed_loop(system, K_lqr).cost) == pytest.approx(lqr_cost, rel=1e-10)
    K_star = np.asarray(feedback_gain(true_predictor(system.A, system.B, 20), 2, 1))
    assert abs(float(closed_loop(system, K_star).cost) - lqr_cost) < 1e-8
    K_short = np.asarray(feedback_gain(true_predictor(system.A, system.B, 2), 2, 1))
    assert float(closed_loop(system, K_short).cost) > lqr_cost + 1e-6


def test_closed_loop_cost_matches_simulation():
    system = misspecified_controlled_system(0.6)
    K = np.array([[-0.3]])
    closed = system.A + system.B @ K @ system.C
    key_w, key_v = jax.random.split(random_key(0))
    T, n = 20_000, 32
    w = np.asarray(jax.random.normal(key_w, (n, T, 2)))
    v = np.asarray(jax.random.normal(key_v, (n, T, 1)))
    x = np.zeros((n, 2))
    total = np.zeros(n)
    for t in range(T):
        y = x @ system.C.T + v[:, t] @ system.Dv.T
        u = y @ K.T
        if t >= 1000:
            total += np.sum(y**2, axis=1) + np.sum(u**2, axis=1)
        x = x @ system.A.T + u @ system.B.T + w[:, t] @ system.Bw.T
    per_step = total / (T - 1000)
    se = per_step.std(ddof=1) / np.sqrt(n)
    assert np.max(np.abs(np.linalg.eigvals(closed))) < 1
    assert abs(per_step.mean() - float(closed_loop(system, K).cost)) < 4 * se


def test_unstable_loop_costs_infinity_without_warnings():
    system = well_specified_system(0.9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loop = closed_loop(system, np.array([[0.0, 3.0]]))
        assert loop.spectral_radius > 1 and np.isinf(loop.cost)
        assert loop.clipped_cost == pytest.approx(CLIP_LEVEL)
        assert clipped(np.inf) == pytest.approx(CLIP_LEVEL)
    assert clipped(5.0) == pytest.approx(5.0)


@pytest.mark.checks("Fig. 5")
def test_single_step_gain_vanishes_when_cb_is_zero():
    system = misspecified_controlled_system(0.75)
    assert np.allclose(system.C @ system.B, 0)
    G_y, G_u = limits.single_step_limit(system)
    assert np.allclose(G_u, 0, atol=1e-12)


@pytest.mark.parametrize("setting", ["well-specified", "misspecified"])
def test_population_gains_are_the_limit_of_the_fitted_gains(setting):
    """K(G) of the N -> infinity limits of SS, I and MS against the mean gain fitted on long
    stationary datasets: within 4 SE (the O(1/N) bias at N = 40,000 is far below)."""
    system = (
        well_specified_system(0.9)
        if setting == "well-specified"
        else (misspecified_controlled_system(0.6))
    )
    horizon, length, n = 8, 40_000, 16
    population = population_gains(system, horizon)
    predictors, fit = fit_predictors(
        system,
        dataset_keys(random_key(8), n),
        np.array([length]),
        horizon,
        stationary_start=True,
    )
    assert bool(np.all(fit.converged))
    d_y, d_u = system.output_dim, system.input_dim
    for name, G in predictors.items():
        gains = np.asarray(feedback_gain(G, d_y, d_u))[:, 0]
        error = gains.std(axis=0, ddof=1) / np.sqrt(n)
        assert np.all(np.abs(gains.mean(axis=0) - population[name]) < 4 * error + 1e-12), name


def test_control_cli(capsys):
    assert main(["control", "--setting", "well-specified", "--a", "0.9", "--H", "20"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert abs(report["cost"] - report["lqr_cost"]) < 1e-8
    constants = second_order_constants(well_specified_system(0.9), 20)
    assert report["second_order"] == pytest.approx(constants, rel=1e-12)
    assert report["cost_gradient_norm"] < 1e-10  # H = 20: K(G*) is K_LQR to rounding
    system = well_specified_system(0.9)
    assert_loop_report(
        system, np.array(report["K_star"]), report["rho_closed_loop"], report["cost"]
    )
    assert main(["control", "--setting", "misspecified", "--a", "0.75", "--H", "20"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["population"]) == {"SS", "I", "MS"}
    assert abs(report["population"]["SS"]["K"][0][0]) < 1e-9  # C B = 0: no control
    for entry in report["population"].values():
        assert_loop_report(
            misspecified_controlled_system(0.75), np.array(entry["K"]), entry["rho"], entry["cost"]
        )
    assert main(["control", "--setting", "misspecified", "--H", "20"]) == 2
    assert main(["control", "--setting", "well-specified", "--a", "1.3", "--H", "20"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "Traceback" not in err


def test_control_rejects_systems_without_inputs(capsys, tmp_path):
    path = tmp_path / "system.json"
    path.write_text(json.dumps({"A": [[0.5]]}))
    assert main(["control", "--system", str(path), "--H", "3"]) == 2
    assert "inputs" in capsys.readouterr().err


@pytest.mark.parametrize("d_y, d_u, horizon", [(1, 1, 1), (2, 1, 5), (2, 1, 20), (3, 2, 12)])
def test_riccati_gain_of_a_rolled_out_model_is_its_mpc_gain(d_y, d_u, horizon):
    """The H-step LQR of (G_y, G_u) gives K(G(G_y, G_u)), the MPC gain of the rollout."""
    from msbook.models.rollout import rollout_predictor
    from msbook.theory.control import rolled_out_feedback_gain

    rng = random_generator(d_y * 100 + horizon)
    G_y = rng.standard_normal((40, d_y, d_y))
    G_y *= 0.95 / np.max(np.abs(np.linalg.eigvals(G_y)), axis=-1)[:, None, None]  # stable
    G_u = rng.standard_normal((40, d_y, d_u))
    G = jax.vmap(lambda a, b: rollout_predictor(a, b, horizon))(jnp.asarray(G_y), jnp.asarray(G_u))
    expected = np.asarray(feedback_gain(G, d_y, d_u))
    ours = np.asarray(rolled_out_feedback_gain(jnp.asarray(G_y), jnp.asarray(G_u), horizon))
    np.testing.assert_allclose(ours, expected, rtol=1e-9, atol=1e-11)
    if horizon == 1:  # one step: K = -(G_u^T G_u + I)^{-1} G_u^T G_y
        direct = -np.linalg.solve(
            np.swapaxes(G_u, -1, -2) @ G_u + np.eye(d_u), np.swapaxes(G_u, -1, -2) @ G_y
        )
        np.testing.assert_allclose(ours, direct, rtol=1e-12, atol=1e-14)


def test_riccati_gain_needs_inputs():
    from msbook.theory.control import rolled_out_feedback_gain

    with pytest.raises(ValueError, match="inputs"):
        rolled_out_feedback_gain(jnp.eye(2), jnp.zeros((2, 0)), 3)


def test_the_clipped_cost_is_a_soft_minimum_of_j_and_m():
    cost = np.array([0.0, 5.0, CLIP_LEVEL - 1.0, CLIP_LEVEL, CLIP_LEVEL + 1.0, 1e6, np.inf])
    soft = clipped(cost)
    hard = np.minimum(cost, CLIP_LEVEL)
    np.testing.assert_allclose(
        soft, hard - np.log1p(np.exp(-np.abs(cost - CLIP_LEVEL))), rtol=1e-15
    )
    assert np.all((hard - np.log(2) <= soft) & (soft <= hard))
    assert soft[3] == pytest.approx(CLIP_LEVEL - np.log(2))
    assert soft[-1] == CLIP_LEVEL and soft[1] == 5.0  # exact away from M


@pytest.mark.checks("Prop. V.1")
def test_the_cost_on_the_stable_event_has_no_finite_mean():
    """Scalar plant x_{t+1} = a x_t + b u_t + w_t, SS fits on N = 12 samples, MPC at H = 1.

    Every stable loop costs J >= lambda_min(B_w B_w^T) / (1 - rho^2); the fitted rho has a
    density that does not vanish just below 1; so E[(J - J*) 1{stable}] diverges, and its
    truncation at J <= x gains about as much in each decade of x (the logarithmic divergence),
    while the clipped cost is at most M on every dataset.
    """
    a, b, n, length = 0.95, 0.3, 200_000, 12
    system = LinearSystem(A=[[a]], B=[[b]], Bw=[[1.0]], C=[[1.0]], Dv=[[0.0]])
    rng = random_generator(40)
    inputs, noise = rng.standard_normal((2, n, length))
    states = np.zeros((n, length + 1))
    for t in range(length):
        states[:, t + 1] = a * states[:, t] + b * inputs[:, t] + noise[:, t]
    regressors = np.stack([states[:, :-1], inputs], axis=-1)  # (n, N, 2): [x_t, u_t]
    gram = np.einsum("ntj,ntk->njk", regressors, regressors)
    cross = np.einsum("nt,ntk->nk", states[:, 1:], regressors)
    G = np.linalg.solve(gram, cross[..., None])[..., 0][:, None, :]  # the SS fit [a | b]
    loop = closed_loop(system, feedback_gain(G, 1, 1))
    optimal = float(closed_loop(system, feedback_gain(np.array([[a, b]]), 1, 1)).cost)
    rho, cost = loop.spectral_radius, loop.cost
    stable = rho < 1

    # the bound of the chapter's derivation, on every stable loop (lambda_min(B_w B_w^T) = 1)
    assert np.all(cost[stable] >= (1 - 1e-12) / (1 - rho[stable] ** 2))
    assert_exceeds(
        *mean_and_standard_error(1.0 - stable), "an unstable loop has positive probability"
    )
    # the density of rho just below 1 does not fall as the window shrinks tenfold
    density = lambda width: ((rho >= 1 - width) & stable) / width  # noqa: E731
    assert_exceeds(
        *mean_and_standard_error(density(1e-3) - density(1e-2) / 2),
        "the density of rho at 1e-3 below 1 is above half that at 1e-2",
    )
    # each decade of the cut adds to the truncated mean, the second about as much as the first
    excess = np.where(stable, cost - optimal, 0.0)
    decades = [
        np.where((cost > 10.0**k) & (cost <= 10.0 ** (k + 1)), excess, 0.0) for k in (1, 2, 3)
    ]
    for k, added in zip((1, 2, 3), decades, strict=True):
        assert_exceeds(
            *mean_and_standard_error(added), f"the decade (1e{k}, 1e{k + 1}] adds to the mean"
        )
    assert_exceeds(
        *mean_and_standard_error(decades[1] - decades[0] / 2),
        "the second decade adds more than half of what the first does",
    )
    # the clipped cost is bounded, unstable loops included: its mean is finite
    assert np.all(loop.clipped_cost <= CLIP_LEVEL) and np.all(
        loop.clipped_cost[~stable] == CLIP_LEVEL
    )
