"""Stationary second moments, against an explicit linear-map construction and a simulation."""

import numpy as np
import pytest
import scipy.linalg

from msbook.models.grams import regression_grams
from msbook.models.koopman import (
    lagged_output_moments,
    misspecified_koopman,
    well_specified_koopman,
)
from msbook.models.moments import (
    output_input_window_covariance,
    population_grams,
    regressor_covariance,
    regressor_cross_covariance,
    state_input_covariance,
    stationary_state_covariance,
)
from msbook.models.rollout import noise_response, true_predictor
from msbook.models.seeds import random_key
from msbook.models.simulation import simulate
from msbook.models.systems import (
    LinearSystem,
    example_system,
    misspecified_system,
    scalar_system,
    well_specified_system,
)


@pytest.fixture(scope="module")
def observed_with_inputs() -> LinearSystem:
    """Partially observed (d_y = 2 < d_x = 3), two inputs, correlated sensor noise."""
    return LinearSystem(
        A=np.array([[0.5, 0.3, 0.0], [-0.2, 0.6, 0.2], [0.1, 0.0, 0.4]]),
        B=np.array([[1.0, 0.0], [0.0, 0.5], [0.3, 1.0]]),
        Bw=np.array([[0.6, 0.0], [0.2, 0.4], [0.0, 0.5]]),
        C=np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.0]]),
        Dv=np.array([[0.5, 0.0], [0.2, 0.3]]),
    )


def _lyapunov_by_kron(system):
    """vec Sigma = (I - A kron A)^{-1} vec(B B^T + B_w B_w^T): an independent linear solve."""
    A, d_x = system.A, system.state_dim
    drive = system.B @ system.B.T + system.Bw @ system.Bw.T
    vec = np.linalg.solve(np.eye(d_x * d_x) - np.kron(A, A), drive.ravel())
    return vec.reshape(d_x, d_x)


class _LinearMap:
    """Every quantity of a window starting at t as a matrix acting on the independent vector
    xi = [x_t; u_t..u_{t+K-1}; w_t..w_{t+K-1}; v_t..v_{t+K}], Cov(xi) = diag(Sigma_x, I)."""

    def __init__(self, system, steps):
        self.system, self.steps = system, steps
        d_x, d_u, d_w, d_v = (
            system.state_dim,
            system.input_dim,
            system.noise_dim,
            system.sensor_noise_dim,
        )
        self.offsets = np.cumsum([0, d_x, steps * d_u, steps * d_w, (steps + 1) * d_v])
        self.size = self.offsets[-1]
        self.dims = (d_x, d_u, d_w, d_v)

    def _pick(self, part, index):
        start = self.offsets[part] + index * self.dims[part]
        picked = np.zeros((self.dims[part], self.size))
        picked[:, start : start + self.dims[part]] = np.eye(self.dims[part])
        return picked

    def input(self, i):
        return self._pick(1, i)

    def state(self, i):
        s = self.system
        state = self._pick(0, 0)
        for k in range(i):
            state = s.A @ state + s.B @ self.input(k) + s.Bw @ self._pick(2, k)
        return state

    def output(self, i):
        return self.system.C @ self.state(i) + self.system.Dv @ self._pick(3, i)

    def covariance(self, rows_a, rows_b):
        sigma = scipy.linalg.block_diag(
            _lyapunov_by_kron(self.system), np.eye(self.size - self.dims[0])
        )
        return np.vstack(rows_a) @ sigma @ np.vstack(rows_b).T


SYSTEMS = {
    "well-specified": well_specified_system(0.9),
    "misspecified": misspecified_system(0.5),
    "scalar": scalar_system(0.8),
}


@pytest.mark.parametrize("name", SYSTEMS)
def test_stationary_state_covariance_solves_the_lyapunov_equation(name):
    system = SYSTEMS[name]
    sigma = stationary_state_covariance(system)
    np.testing.assert_allclose(sigma, _lyapunov_by_kron(system), rtol=1e-10)
    np.testing.assert_array_equal(sigma, sigma.T)
    assert np.linalg.eigvalsh(sigma).min() > 0


def test_stationary_state_covariance_of_the_rich_system(rich_system):
    np.testing.assert_allclose(
        stationary_state_covariance(rich_system), _lyapunov_by_kron(rich_system), rtol=1e-10
    )


def test_scalar_stationary_variance_is_one_over_one_minus_a_squared():
    a = 0.8
    assert stationary_state_covariance(scalar_system(a))[0, 0] == pytest.approx(
        1 / (1 - a**2), rel=1e-12
    )


def test_regressor_covariances_are_block_diagonal(rich_system):
    sigma_x = stationary_state_covariance(rich_system)
    d_x, d_u, horizon = 3, 2, 4
    sigma_z = regressor_covariance(rich_system, horizon)
    assert sigma_z.shape == (d_x + horizon * d_u,) * 2
    np.testing.assert_array_equal(sigma_z[:d_x, :d_x], sigma_x)
    np.testing.assert_array_equal(sigma_z[d_x:, d_x:], np.eye(horizon * d_u))
    assert not np.any(sigma_z[:d_x, d_x:]) and not np.any(sigma_z[d_x:, :d_x])
    np.testing.assert_array_equal(
        state_input_covariance(rich_system), regressor_covariance(rich_system, 1)
    )
    # no inputs: Sigma_z is Sigma_x for every H
    system = misspecified_system(0.5)
    np.testing.assert_array_equal(
        regressor_covariance(system, 3), stationary_state_covariance(system)
    )


@pytest.mark.parametrize("lag", [0, 1, 2, 4, 5])
def test_regressor_cross_covariance_matches_the_linear_map_route(rich_system, lag):
    """R_z(tau) = E[z_t z_{t+tau}^T] with z_t = [x_t; u_{t:t+H-1}], z_{t+tau} built by hand."""
    horizon = 3
    route = _LinearMap(rich_system, lag + horizon)
    z_now = [route.state(0)] + [route.input(i) for i in range(horizon)]
    z_later = [route.state(lag)] + [route.input(lag + i) for i in range(horizon)]
    expected = route.covariance(z_now, z_later)
    cross = regressor_cross_covariance(rich_system, horizon, lag)
    np.testing.assert_allclose(cross, expected, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(regressor_cross_covariance(rich_system, horizon, -lag), cross.T)
    if lag == 0:
        np.testing.assert_allclose(cross, regressor_covariance(rich_system, horizon), rtol=1e-14)


@pytest.mark.parametrize("horizon", [1, 3])
def test_output_input_window_covariance_matches_the_linear_map_route(observed_with_inputs, horizon):
    route = _LinearMap(observed_with_inputs, horizon)
    rows = [route.output(i) for i in range(horizon + 1)]
    rows += [route.input(i) for i in range(horizon)]
    window = output_input_window_covariance(observed_with_inputs, horizon)
    assert window.shape == ((horizon + 1) * 2 + horizon * 2,) * 2
    np.testing.assert_allclose(window, route.covariance(rows, rows), rtol=1e-10, atol=1e-12)


def test_output_window_without_inputs_matches_the_linear_map_route():
    system, horizon = example_system(), 4
    route = _LinearMap(system, horizon)
    rows = [route.output(i) for i in range(horizon + 1)]
    window = output_input_window_covariance(system, horizon)
    np.testing.assert_allclose(window, route.covariance(rows, rows), rtol=1e-10, atol=1e-12)


def test_well_specified_population_grams_are_the_predictor_and_noise_moments(rich_system):
    """C = I, D_v = 0: Y = G* z + Gamma_w w with w independent of z, so
    E[Y z^T] = G* Sigma_z and E[Y Y^T] = G* Sigma_z G*^T + Gamma_w Gamma_w^T."""
    horizon = 4
    blocks = population_grams(rich_system, horizon)
    assert float(blocks.count) == 1
    g_star = true_predictor(rich_system.A, rich_system.B, horizon)
    gamma_w = noise_response(rich_system.A, rich_system.Bw, horizon)
    sigma_z = regressor_covariance(rich_system, horizon)
    np.testing.assert_allclose(blocks.zz, sigma_z, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(blocks.Yz, g_star @ sigma_z, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(
        blocks.YY, g_star @ sigma_z @ g_star.T + gamma_w @ gamma_w.T, rtol=1e-10, atol=1e-12
    )


def test_population_grams_are_the_limits_of_simulated_grams(observed_with_inputs):
    """S / n of stationary rollouts against the population Grams, within 5 standard errors
    over independent datasets (a partially observed system with inputs and sensor noise)."""
    horizon, length = 2, 2000
    trajectories = simulate(
        observed_with_inputs,
        random_key(11),
        n_datasets=40,
        length=length,
        stationary_start=True,
    )
    grams = regression_grams(trajectories.outputs, trajectories.inputs, horizon, [length])
    population = population_grams(observed_with_inputs, horizon)
    for name in ("zz", "Yz", "YY"):
        per_dataset = np.asarray(getattr(grams, name))[:, 0] / float(grams.count[0, 0])
        mean = per_dataset.mean(axis=0)
        error = per_dataset.std(axis=0, ddof=1) / np.sqrt(per_dataset.shape[0])
        limit = np.asarray(getattr(population, name))
        assert limit.shape == mean.shape
        assert np.all(np.abs(mean - limit) <= 5 * error + 1e-12), name


@pytest.mark.parametrize("factory", [well_specified_koopman, misspecified_koopman])
def test_population_grams_of_the_lifted_system_are_its_lagged_output_moments(factory):
    """One population_grams for both kinds of system: for the lifted system of Section VI
    (z_t = y_t, no inputs) zz = R_0, block h of Yz = R_h and block (j, k) of YY = R_{j-k}."""
    system, horizon = factory(), 3
    lagged = lagged_output_moments(system, horizon)
    d_y = system.output_dim
    grams = population_grams(system, horizon)
    assert float(grams.count) == 1 and grams.zz.shape == (d_y, d_y)
    np.testing.assert_array_equal(grams.zz, lagged[0])
    np.testing.assert_array_equal(grams.Yz, np.concatenate(list(lagged[1:])))
    for j in range(horizon):
        for k in range(horizon):
            block = grams.YY[j * d_y : (j + 1) * d_y, k * d_y : (k + 1) * d_y]
            np.testing.assert_array_equal(block, lagged[j - k] if j >= k else lagged[k - j].T)
    with pytest.raises(TypeError, match="no population Gram matrices"):
        population_grams(system.C, horizon)
