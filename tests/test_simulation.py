"""Batched simulation: reproducibility, shapes, the recursion it runs and its covariances."""

import jax
import numpy as np
import pytest

from msbook.models.moments import stationary_state_covariance
from msbook.models.seeds import random_key
from msbook.models.simulation import (
    Trajectories,
    dataset_keys,
    simulate,
    simulate_from_keys,
    standard_normals,
)
from msbook.models.systems import LinearSystem, example_system

N_DATASETS, LENGTH = 2000, 20


@pytest.fixture(scope="module")
def system() -> LinearSystem:
    """Partially observed with two inputs; B_w and D_v invertible, so w and v can be recovered."""
    return LinearSystem(
        A=np.array([[0.6, 0.3, 0.0], [-0.2, 0.5, 0.3], [0.0, 0.2, 0.4]]),
        B=np.array([[1.0, 0.0], [0.5, 0.3], [0.0, 1.0]]),
        Bw=np.array([[0.7, 0.0, 0.2], [0.1, 0.5, 0.0], [0.0, 0.3, 0.6]]),
        C=np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.0]]),
        Dv=np.array([[0.5, 0.0], [0.2, 0.3]]),
    )


@pytest.fixture(scope="module")
def stationary(system) -> Trajectories:
    return simulate(system, random_key(0), N_DATASETS, LENGTH, stationary_start=True)


@pytest.fixture(scope="module")
def from_rest(system) -> Trajectories:
    """x_0 = 0 (the paper's start); the same shapes, so the same compiled function."""
    return simulate(system, random_key(1), N_DATASETS, LENGTH)


def _within(samples, expected, n_errors=5.0):
    """Mean over axis 0 of ``samples`` (independent draws) within n standard errors."""
    samples = np.asarray(samples)
    mean = samples.mean(axis=0)
    error = samples.std(axis=0, ddof=1) / np.sqrt(samples.shape[0])
    return bool(np.all(np.abs(mean - expected) <= n_errors * error))


def _outer(a, b):
    return np.einsum("...i,...j->...ij", a, b)


def test_shapes_and_dtype(system, stationary):
    assert stationary.states.shape == (N_DATASETS, LENGTH, 3)
    assert stationary.inputs.shape == (N_DATASETS, LENGTH, 2)
    assert stationary.outputs.shape == (N_DATASETS, LENGTH, 2)
    assert all(array.dtype == np.float64 for array in stationary)


def test_autonomous_system_has_empty_inputs():
    trajectories = simulate(example_system(), random_key(0), 3, 7)
    assert trajectories.inputs.shape == (3, 7, 0)
    assert trajectories.states.shape == (3, 7, 2) and trajectories.outputs.shape == (3, 7, 1)


def test_same_key_gives_the_same_arrays_and_another_key_other_arrays(system, stationary):
    again = simulate(system, random_key(0), N_DATASETS, LENGTH, stationary_start=True)
    for first, second in zip(stationary, again, strict=True):
        np.testing.assert_array_equal(np.asarray(first), np.asarray(second))
    other = simulate(system, random_key(2), N_DATASETS, LENGTH, stationary_start=True)
    assert not np.allclose(np.asarray(other.states), np.asarray(stationary.states))


def test_a_slice_of_datasets_is_regenerated_from_its_keys(system, stationary):
    keys = dataset_keys(random_key(0), N_DATASETS)
    np.testing.assert_array_equal(
        jax.random.key_data(keys), jax.random.key_data(jax.random.split(random_key(0), 2000))
    )
    part = simulate_from_keys(system, keys[5:8], LENGTH, stationary_start=True)
    for whole, piece in zip(stationary, part, strict=True):
        np.testing.assert_allclose(np.asarray(piece), np.asarray(whole)[5:8], rtol=1e-12, atol=0)


def test_datasets_differ(stationary):
    states = np.asarray(stationary.states)
    assert not np.allclose(states[0], states[1])


def test_recorded_inputs_drive_the_next_state(system, stationary):
    """w_t = B_w^{-1}(x_{t+1} - A x_t - B u_t) and v_t = D_v^{-1}(y_t - C x_t) are standard
    normal and uncorrelated with x_t and u_t; the inputs are standard normal.

    Pairing x_{t+1} with u_{t+1} instead of u_t would add 2 B B^T to the residual covariance."""
    states, inputs, outputs = (np.asarray(a) for a in stationary)
    A, B = system.A, system.B
    drive = states[:, 1:] - states[:, :-1] @ A.T - inputs[:, :-1] @ B.T
    w = np.linalg.solve(system.Bw, drive.reshape(-1, 3).T).T
    v = np.linalg.solve(system.Dv, (outputs - states @ system.C.T).reshape(-1, 2).T).T
    u = inputs.reshape(-1, 2)
    for noise in (w, v, u):
        assert _within(noise, np.zeros(noise.shape[1]))
        assert _within(_outer(noise, noise), np.eye(noise.shape[1]))
    assert _within(_outer(w, states[:, :-1].reshape(-1, 3)), np.zeros((3, 3)))
    assert _within(_outer(w, inputs[:, :-1].reshape(-1, 2)), np.zeros((3, 2)))
    assert _within(_outer(v, states.reshape(-1, 3)), np.zeros((2, 3)))


def test_stationary_start_makes_every_time_stationary(system, stationary):
    """Cov(x_1) and the per-dataset time average of x_t x_t^T are Sigma_x, and E x_t = 0."""
    sigma_x = stationary_state_covariance(system)
    states = np.asarray(stationary.states)
    assert _within(_outer(states[:, 0], states[:, 0]), sigma_x)
    assert _within(_outer(states, states).mean(axis=1), sigma_x)
    assert _within(states.mean(axis=1), np.zeros(3))


def test_start_at_rest_has_the_one_step_covariance_first(system, from_rest):
    """x_0 = 0: x_1 = B u_0 + B_w w_0 has covariance B B^T + B_w B_w^T, far from Sigma_x, while
    x_N has forgotten the start (rho(A)^N is negligible)."""
    sigma_x = stationary_state_covariance(system)
    one_step = system.B @ system.B.T + system.Bw @ system.Bw.T
    states = np.asarray(from_rest.states)
    first, last = _outer(states[:, 0], states[:, 0]), _outer(states[:, -1], states[:, -1])
    assert _within(first, one_step)
    assert not _within(first, sigma_x, n_errors=10)
    assert system.spectral_radius**LENGTH < 1e-3
    assert _within(last, sigma_x)


def test_long_run_sample_covariance_is_the_stationary_covariance(system):
    """One long rollout per dataset from x_0 = 0, burn-in dropped: the sample covariances of
    x_t and y_t against Sigma_x and C Sigma_x C^T + D_v D_v^T, within 5 standard errors over
    the independent datasets."""
    trajectories = simulate(system, random_key(3), n_datasets=16, length=4000)
    states = np.asarray(trajectories.states)[:, 100:]
    outputs = np.asarray(trajectories.outputs)[:, 100:]
    sigma_x = stationary_state_covariance(system)
    sample_x = _outer(states, states).mean(axis=1)
    assert _within(sample_x, sigma_x)
    np.testing.assert_allclose(sample_x.mean(axis=0), sigma_x, rtol=0.1)
    output_covariance = system.C @ sigma_x @ system.C.T + system.Dv @ system.Dv.T
    assert _within(_outer(outputs, outputs).mean(axis=1), output_covariance)


@pytest.mark.parametrize(
    ("n_datasets", "length", "match"), [(0, 5, "n_datasets"), (2, 0, "length")]
)
def test_empty_requests_are_refused(system, n_datasets, length, match):
    with pytest.raises(ValueError, match=match):
        simulate(system, random_key(0), n_datasets, length)


def test_one_generator_call_gives_each_arrays_own_draw():
    """standard_normals(keys, shapes)[i] is jax.random.normal(keys[i], shapes[i]), bit for bit,
    for the shapes a simulation asks for (an empty one among them)."""
    keys = jax.random.split(random_key(4), 4)
    shapes = [(3,), (21, 2), (20, 3), (20, 0)]
    for key, shape, draw in zip(keys, shapes, standard_normals(keys, shapes), strict=True):
        assert draw.shape == shape
        np.testing.assert_array_equal(draw, jax.random.normal(key, shape))


def test_each_dataset_draws_x0_inputs_and_noises_from_its_own_four_keys(system):
    """Dataset i: split(keys[i], 4) gives the keys of x_0, u_0..u_N, w and v, in that order.

    The simulation and ``jax.random.normal`` are two programs, which may be compiled with
    other options (``msbook.models.compile_options``): the draws agree to rounding, while
    another key would change every one of them by O(1)."""
    keys = dataset_keys(random_key(9), 3)
    data = simulate_from_keys(system, keys, 6)
    for key, inputs in zip(keys, data.inputs, strict=True):
        key_u = jax.random.split(key, 4)[1]
        expected = jax.random.normal(key_u, (7, 2))[1:]
        np.testing.assert_allclose(inputs, expected, rtol=1e-14, atol=1e-15)
