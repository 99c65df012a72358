"""The steady-state Kalman filter: Riccati fixed point, covariance identities, a filtered run."""

import numpy as np
import pytest
import scipy.linalg

from msbook.models.kalman import innovations_form, innovations_matrices, symmetric_sqrt
from msbook.models.moments import stationary_state_covariance
from msbook.models.seeds import random_generator, random_key
from msbook.models.simulation import simulate
from msbook.models.systems import (
    LinearSystem,
    example_system,
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)


def _two_output_system() -> LinearSystem:
    """d_x = 3, d_y = 2, one input, correlated sensor noise D_v D_v^T (not diagonal)."""
    return LinearSystem(
        A=np.array([[0.7, 0.3, 0.0], [-0.2, 0.5, 0.4], [0.0, 0.1, 0.6]]),
        B=np.array([[0.0], [1.0], [0.5]]),
        Bw=np.array([[0.5, 0.0, 0.0], [0.1, 0.6, 0.0], [0.0, 0.2, 0.4]]),
        C=np.array([[1.0, 0.0, 0.0], [0.0, 0.5, 1.0]]),
        Dv=np.array([[0.6, 0.0], [0.3, 0.5]]),
    )


SYSTEMS = {
    "example": example_system(),
    "misspecified": misspecified_system(0.5),
    "with input": misspecified_controlled_system(0.75),
    "two outputs": _two_output_system(),
}


def _riccati_by_iteration(system, steps=5000):
    """S as the limit of the filter's prediction-error recursion from S_0 = 0."""
    A, C = system.A, system.C
    Q, R = system.Bw @ system.Bw.T, system.Dv @ system.Dv.T
    S = np.zeros_like(A)
    for _ in range(steps):
        innovation = C @ S @ C.T + R
        S = A @ S @ A.T - A @ S @ C.T @ np.linalg.solve(innovation, C @ S @ A.T) + Q
    return S


def test_symmetric_sqrt_squares_back_and_clips_null_directions():
    rng = random_generator(0)
    factor = rng.standard_normal((4, 2))
    matrix = factor @ factor.T  # rank 2, positive semidefinite
    root = symmetric_sqrt(matrix)
    np.testing.assert_allclose(root, root.T, rtol=0, atol=1e-14)
    np.testing.assert_allclose(root @ root, matrix, rtol=1e-10, atol=1e-12)
    assert np.linalg.eigvalsh(root).min() > -1e-12
    assert np.all(np.isfinite(root))
    np.testing.assert_allclose(symmetric_sqrt(np.diag([4.0, 9.0])), np.diag([2.0, 3.0]))


@pytest.mark.parametrize("name", SYSTEMS)
def test_error_covariance_is_the_fixed_point_of_the_riccati_recursion(name):
    system = SYSTEMS[name]
    form = innovations_form(system)
    np.testing.assert_allclose(
        form.error_covariance, _riccati_by_iteration(system), rtol=1e-9, atol=1e-12
    )
    np.testing.assert_array_equal(form.error_covariance, form.error_covariance.T)


@pytest.mark.parametrize("name", SYSTEMS)
def test_gain_and_innovation_factor_follow_from_the_error_covariance(name):
    system = SYSTEMS[name]
    form = innovations_form(system)
    A, C, S = system.A, system.C, form.error_covariance
    innovation = C @ S @ C.T + system.Dv @ system.Dv.T
    np.testing.assert_allclose(
        form.gain, A @ S @ C.T @ np.linalg.inv(innovation), rtol=1e-10, atol=1e-13
    )
    D_e = form.innovation_factor
    np.testing.assert_allclose(D_e, D_e.T, rtol=0, atol=1e-14)
    np.testing.assert_allclose(D_e @ D_e, innovation, rtol=1e-10, atol=1e-13)
    assert np.linalg.eigvalsh(D_e).min() > 0
    # the filter's error dynamics A - K C are stable
    assert np.max(np.abs(np.linalg.eigvals(A - form.gain @ C))) < 1


@pytest.mark.parametrize("name", SYSTEMS)
def test_state_covariance_splits_into_predictor_and_error(name):
    """Sigma_x = Sigma_x̂ + S (x̂_t and x_t - x̂_t are uncorrelated), and y has the same
    covariance in both forms: C Sigma_x̂ C^T + D_e^2 = C Sigma_x C^T + D_v D_v^T."""
    system = SYSTEMS[name]
    form = innovations_form(system)
    sigma_x = stationary_state_covariance(system)
    np.testing.assert_allclose(
        form.predictor_covariance + form.error_covariance, sigma_x, rtol=1e-10, atol=1e-12
    )
    C, D_e = system.C, form.innovation_factor
    np.testing.assert_allclose(
        C @ form.predictor_covariance @ C.T + D_e @ D_e,
        C @ sigma_x @ C.T + system.Dv @ system.Dv.T,
        rtol=1e-10,
    )
    predictor = form.predictor_covariance
    lyapunov = scipy.linalg.solve_discrete_lyapunov(
        system.A, form.gain @ D_e @ D_e @ form.gain.T + system.B @ system.B.T
    )
    np.testing.assert_allclose(predictor, lyapunov, rtol=1e-10, atol=1e-12)


def test_singular_sensor_noise_is_refused():
    with pytest.raises(ValueError, match="Dv"):
        innovations_form(well_specified_system(0.5))


def test_a_filtered_simulation_has_white_innovations_of_the_predicted_size():
    """Run x̂_{t+1} = A x̂_t + B u_t + K (y_t - C x̂_t) on simulated data: after a burn-in the
    innovations have covariance D_e^2 and no lag-one correlation, and x_t - x̂_t has
    covariance S (within 5 standard errors over independent datasets)."""
    system = SYSTEMS["two outputs"]
    form = innovations_form(system)
    trajectories = simulate(system, random_key(7), n_datasets=40, length=1500)
    states, inputs, outputs = (np.asarray(a) for a in trajectories)
    A, B, C, K = system.A, system.B, system.C, form.gain
    # x̂_1 = 0 is the filter's start; x_1 = B u_0 + B_w w_0 has a transient that dies out
    estimate = np.zeros((states.shape[0], system.state_dim))
    innovations, errors = [], []
    for t in range(states.shape[1]):
        innovation = outputs[:, t] - estimate @ C.T
        innovations.append(innovation)
        errors.append(states[:, t] - estimate)
        estimate = estimate @ A.T + inputs[:, t] @ B.T + innovation @ K.T
    burn_in = 100
    innovations = np.stack(innovations, axis=1)[:, burn_in:]
    errors = np.stack(errors, axis=1)[:, burn_in:]

    def check(per_dataset, expected):
        mean = per_dataset.mean(axis=0)
        error = per_dataset.std(axis=0, ddof=1) / np.sqrt(per_dataset.shape[0])
        assert np.all(np.abs(mean - expected) <= 5 * error)

    n = innovations.shape[1]
    D_e = form.innovation_factor
    check(np.einsum("bti,btj->bij", innovations, innovations) / n, D_e @ D_e)
    lagged = np.einsum("bti,btj->bij", innovations[:, 1:], innovations[:, :-1]) / (n - 1)
    check(lagged, np.zeros((2, 2)))
    check(np.einsum("bti,btj->bij", errors, errors) / n, form.error_covariance)


def test_innovations_matrices_reproduce_a_window_stepped_by_hand():
    """y_{t+1:t+H} = Phi x̂_t + G* y_t + Gamma_e e_{t+1:t+H} for the innovations form
    x̂_{t+1} = A x̂_t + K D_e e_t, y_t = C x̂_t + D_e e_t."""
    system, horizon = example_system(), 4
    form = innovations_form(system)
    phi, g_star, gamma_e = innovations_matrices(system, horizon)
    d_x, d_y = system.state_dim, system.output_dim
    assert phi.shape == (horizon * d_y, d_x)
    assert g_star.shape == (horizon * d_y, d_y)
    assert gamma_e.shape == (horizon * d_y, horizon * d_y)
    A, C, K, D_e = system.A, system.C, form.gain, form.innovation_factor
    rng = random_generator(3)
    for _ in range(3):
        start, noise = rng.standard_normal(d_x), rng.standard_normal((horizon + 1, d_y))
        y_now = C @ start + D_e @ noise[0]
        window, estimate = [], start
        for k in range(horizon):
            estimate = A @ estimate + K @ D_e @ noise[k]
            window.append(C @ estimate + D_e @ noise[k + 1])
        predicted = phi @ start + g_star @ y_now + gamma_e @ noise[1:].ravel()
        np.testing.assert_allclose(predicted, np.concatenate(window), rtol=1e-12, atol=1e-13)
    assert np.all(gamma_e[:d_y, d_y:] == 0)  # block lower triangular


def test_innovations_matrices_refuse_inputs():
    with pytest.raises(ValueError, match="B"):
        innovations_matrices(misspecified_controlled_system(0.75), 3)
