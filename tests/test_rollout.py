"""Block matrices of rolled-out single-step models, checked against stepping the model by hand."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from msbook.models.rollout import (
    noise_response,
    noise_transfer,
    predicted_state_map,
    rollout_derivatives,
    rollout_predictor,
    rollout_predictor_numpy,
    true_predictor,
)
from msbook.models.seeds import random_generator

HORIZON = 5


def _model(d_y: int, d_u: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = random_generator(seed)
    return 0.4 * rng.standard_normal((d_y, d_y)), rng.standard_normal((d_y, d_u))


def _step_by_hand(G_y, G_u, z, horizon):
    """[y_{t+1}; ...; y_{t+H}] by y_{t+k} = G_y y_{t+k-1} + G_u u_{t+k-1}, z = [y_t; u_{t:t+H}]."""
    d_y, d_u = G_u.shape
    state, forecast = z[:d_y], []
    for k in range(horizon):
        state = G_y @ state + G_u @ z[d_y + k * d_u : d_y + (k + 1) * d_u]
        forecast.append(state)
    return np.concatenate(forecast)


@pytest.mark.parametrize("d_u", [0, 2])
def test_rollout_predictor_is_the_model_stepped_by_hand(d_u):
    G_y, G_u = _model(3, d_u)
    G = np.asarray(rollout_predictor(jnp.asarray(G_y), jnp.asarray(G_u), HORIZON))
    assert G.shape == (HORIZON * 3, 3 + HORIZON * d_u)
    rng = random_generator(1)
    for _ in range(3):
        z = rng.standard_normal(3 + HORIZON * d_u)
        np.testing.assert_allclose(
            G @ z, _step_by_hand(G_y, G_u, z, HORIZON), rtol=1e-12, atol=1e-13
        )


@pytest.mark.parametrize("d_u", [0, 2])
def test_rollout_blocks_are_powers_and_lower_triangular_responses(d_u):
    """Block row k: [G_y^k, G_y^{k-1} G_u, ..., G_u, 0, ..., 0] (k = 1..H)."""
    d_y = 3
    G_y, G_u = _model(d_y, d_u, seed=2)
    G = rollout_predictor_numpy(G_y, G_u, HORIZON)
    for k in range(1, HORIZON + 1):
        rows = slice((k - 1) * d_y, k * d_y)
        np.testing.assert_allclose(
            G[rows, :d_y], np.linalg.matrix_power(G_y, k), rtol=1e-12, atol=1e-14
        )
        for j in range(HORIZON):
            block = G[rows, d_y + j * d_u : d_y + (j + 1) * d_u]
            if j < k:
                expected = np.linalg.matrix_power(G_y, k - 1 - j) @ G_u
                np.testing.assert_allclose(block, expected, rtol=1e-12, atol=1e-14)
            else:
                assert np.all(block == 0)


def test_numpy_twin_equals_the_jax_rollout():
    G_y, G_u = _model(2, 1, seed=3)
    jax_route = np.asarray(rollout_predictor(jnp.asarray(G_y), jnp.asarray(G_u), HORIZON))
    numpy_route = rollout_predictor_numpy(G_y, G_u, HORIZON)
    assert isinstance(numpy_route, np.ndarray) and numpy_route.dtype == np.float64
    np.testing.assert_allclose(numpy_route, jax_route, rtol=1e-12, atol=1e-14)
    # integer inputs become floats
    assert rollout_predictor_numpy(np.eye(2, dtype=int), np.ones((2, 1), int), 2).dtype == float


def test_horizon_one_is_the_single_step_model(rich_system):
    A, B = rich_system.A, rich_system.B
    assert np.array_equal(true_predictor(A, B, 1), np.hstack([A, B]))


def test_first_order_perturbation_by_complex_step_and_autodiff(rich_system):
    """d/de G(A + e D_y, B + e D_u) at e = 0 is Gamma (I_H kron [D_y, D_u]) F, by two routes:
    the complex step of the NumPy twin (which keeps complex inputs) and jax.jvp."""
    A, B = rich_system.A, rich_system.B
    rng = random_generator(4)
    D_y, D_u = rng.standard_normal(A.shape), rng.standard_normal(B.shape)
    linear = (
        noise_transfer(A, HORIZON)
        @ np.kron(np.eye(HORIZON), np.hstack([D_y, D_u]))
        @ predicted_state_map(A, B, HORIZON)
    )
    step = 1e-30
    complex_rollout = rollout_predictor_numpy(A + 1j * step * D_y, B + 1j * step * D_u, HORIZON)
    assert np.iscomplexobj(complex_rollout)
    np.testing.assert_allclose(complex_rollout.real, true_predictor(A, B, HORIZON), rtol=1e-13)
    np.testing.assert_allclose(complex_rollout.imag / step, linear, rtol=1e-10, atol=1e-12)
    _, tangent = jax.jvp(
        lambda gy, gu: rollout_predictor(gy, gu, HORIZON),
        (jnp.asarray(A), jnp.asarray(B)),
        (jnp.asarray(D_y), jnp.asarray(D_u)),
    )
    np.testing.assert_allclose(np.asarray(tangent), linear, rtol=1e-10, atol=1e-12)


def test_true_predictor_and_noise_response_reproduce_a_window_stepped_by_hand(rich_system):
    """x_{t+1:t+H} = G* z_t + Gamma_w w_{t:t+H-1} for x_{t+1} = A x_t + B u_t + B_w w_t."""
    A, B, Bw = rich_system.A, rich_system.B, rich_system.Bw
    d_x, d_u, d_w = rich_system.state_dim, rich_system.input_dim, rich_system.noise_dim
    rng = random_generator(5)
    x, u, w = (
        rng.standard_normal(d_x),
        rng.standard_normal((HORIZON, d_u)),
        rng.standard_normal((HORIZON, d_w)),
    )
    states, state = [], x
    for k in range(HORIZON):
        state = A @ state + B @ u[k] + Bw @ w[k]
        states.append(state)
    z = np.concatenate([x, u.ravel()])
    gamma_w = noise_response(A, Bw, HORIZON)
    assert gamma_w.shape == (HORIZON * d_x, HORIZON * d_w)
    window = true_predictor(A, B, HORIZON) @ z + gamma_w @ w.ravel()
    np.testing.assert_allclose(window, np.concatenate(states), rtol=1e-12, atol=1e-13)


def test_noise_transfer_is_block_lower_triangular_in_powers_of_A(rich_system):
    A, d_x = rich_system.A, rich_system.state_dim
    gamma = noise_transfer(A, HORIZON)
    assert gamma.shape == (HORIZON * d_x, HORIZON * d_x)
    for i in range(HORIZON):
        for j in range(HORIZON):
            block = gamma[i * d_x : (i + 1) * d_x, j * d_x : (j + 1) * d_x]
            expected = np.linalg.matrix_power(A, i - j) if i >= j else np.zeros((d_x, d_x))
            np.testing.assert_allclose(block, expected, rtol=1e-12, atol=1e-15)


def test_predicted_state_map_gives_the_noise_free_regressors(rich_system):
    """Block row j of F z_t is [x̄_{t+j}; u_{t+j}] (j = 0..H-1), x̄ the noise-free forecast."""
    A, B = rich_system.A, rich_system.B
    d_x, d_u = B.shape
    F = predicted_state_map(A, B, HORIZON)
    assert F.shape == (HORIZON * (d_x + d_u), d_x + HORIZON * d_u)
    rng = random_generator(6)
    x, u = rng.standard_normal(d_x), rng.standard_normal((HORIZON, d_u))
    expected, state = [], x
    for j in range(HORIZON):
        expected.extend([state, u[j]])
        state = A @ state + B @ u[j]
    np.testing.assert_allclose(
        F @ np.concatenate([x, u.ravel()]), np.concatenate(expected), rtol=1e-12, atol=1e-13
    )


def test_rollout_derivatives_match_autodiff():
    rng = random_generator(0)
    model = 0.5 * rng.standard_normal((2, 3))
    horizon = 4

    def rolled(theta):
        matrix = theta.reshape(model.shape)
        return rollout_predictor(matrix[:, :2], matrix[:, 2:], horizon)

    theta = jnp.asarray(model.ravel())
    G, dG, ddG = rollout_derivatives(model, horizon)
    assert np.allclose(G, rollout_predictor_numpy(model[:, :2], model[:, 2:], horizon))
    jacobian = np.moveaxis(np.asarray(jax.jit(jax.jacfwd(rolled))(theta)), -1, 0)
    hessian = jax.jit(jax.jacfwd(jax.jacfwd(rolled)))(theta)
    hessian = np.moveaxis(np.asarray(hessian), (-2, -1), (0, 1))
    assert np.allclose(dG, jacobian, rtol=1e-12, atol=1e-13)
    assert np.allclose(ddG, hessian, rtol=1e-12, atol=1e-13)


def test_rollout_derivatives_match_the_complex_step():
    """The first derivatives against the complex step (exact to rounding, an oracle with no
    recursion of its own), with inputs and d_y = 2."""
    rng = random_generator(1)
    model = 0.5 * rng.standard_normal((2, 3))
    horizon, step = 5, 1e-30
    _, dG, _ = rollout_derivatives(model, horizon)
    for index in range(model.size):
        perturbed = model.astype(complex).ravel()
        perturbed[index] += 1j * step
        perturbed = perturbed.reshape(model.shape)
        rolled = rollout_predictor_numpy(perturbed[:, :2], perturbed[:, 2:], horizon)
        np.testing.assert_allclose(dG[index], rolled.imag / step, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("d_u", [0, 1, 2])
def test_batched_rollout_derivatives_are_those_of_each_model(d_u):
    """A leading batch axis (the starts of a multi-start fit) gives each model's own G, dG and
    ddG, and order=1 gives the first two of order=2, bitwise."""
    rng = random_generator(2)
    models = 0.5 * rng.standard_normal((3, 2, 2 + d_u))
    horizon = 4
    G, dG, ddG = rollout_derivatives(models, horizon)
    first = rollout_derivatives(models, horizon, order=1)
    assert len(first) == 2
    for k, model in enumerate(models):
        own = rollout_derivatives(model, horizon)
        for batched, single in zip((G, dG, ddG), own, strict=True):
            np.testing.assert_allclose(batched[k], single, rtol=1e-14, atol=1e-15)
        np.testing.assert_array_equal(first[0][k], G[k])
        np.testing.assert_array_equal(first[1][k], dG[k])
        np.testing.assert_allclose(
            own[0], rollout_predictor_numpy(model[:, :2], model[:, 2:], horizon), atol=1e-15
        )
    with pytest.raises(ValueError, match="order"):
        rollout_derivatives(models, horizon, order=3)
