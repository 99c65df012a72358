"""Identification: the eq. (1) form of an innovations model, and recovery of known systems."""

import numpy as np
import pytest

from msbook.experiments.control_checks import wilson_interval
from msbook.fit.identification import InnovationsModel, identify, observable_basis
from msbook.models.moments import stationary_state_covariance
from msbook.models.seeds import random_generator, random_key
from msbook.models.simulation import simulate
from msbook.models.systems import LinearSystem, misspecified_controlled_system, misspecified_system
from msbook.theory.finite_sample import finite_sample_constants

TWO_OUTPUTS = LinearSystem(
    A=[[0.8, 0.2], [-0.3, 0.5]],
    B=np.zeros((2, 0)),
    Bw=np.eye(2),
    C=[[1.0, 0.0], [0.5, 1.0]],
    Dv=0.5 * np.eye(2),
)
RECOVERY_SYSTEMS = {
    "paper misspecified, a = 0.75": misspecified_system(0.75),
    "with an input, a = 0.9": misspecified_controlled_system(0.9),
    "d_y = 2": TWO_OUTPUTS,
}
REPLICATES = 20
HORIZON = 5


def innovations_autocovariances(model: InnovationsModel, lags: int) -> np.ndarray:
    """R_y(k) = E[y_{t+k} y_t^T], k = 0..lags, of the innovations form with u_t ~ N(0, I).

    Sigma = A Sigma A^T + B B^T + K Sigma_e K^T; R_y(0) = C Sigma C^T + Sigma_e and
    R_y(k) = C A^{k-1} (A Sigma C^T + K Sigma_e) for k >= 1 (the oracle, independent of the
    mapping).
    """
    A, B, C, K, S = model.A, model.B, model.C, model.K, model.innovation_covariance
    sigma = np.eye(len(A))
    for _ in range(5000):
        sigma = A @ sigma @ A.T + B @ B.T + K @ S @ K.T
    cross = A @ sigma @ C.T + K @ S
    rows = [C @ sigma @ C.T + S]
    power = np.eye(len(A))
    for _ in range(lags):
        rows.append(C @ power @ cross)
        power = A @ power
    return np.array(rows)


def system_autocovariances(system: LinearSystem, lags: int) -> np.ndarray:
    """R_y(k), k = 0..lags, of a system of eq. (1) at stationarity."""
    sigma = stationary_state_covariance(system)
    noise = system.Dv @ system.Dv.T
    return np.array(
        [
            system.C @ np.linalg.matrix_power(system.A, k) @ sigma @ system.C.T
            + (noise if k == 0 else 0)
            for k in range(lags + 1)
        ]
    )


def example_model(d_u: int = 1) -> InnovationsModel:
    rng = random_generator(3)
    return InnovationsModel(
        A=np.array([[0.7, 0.3], [-0.2, 0.4]]),
        B=rng.standard_normal((2, d_u)),
        C=np.array([[1.0, 0.5]]),
        K=np.array([[0.4], [0.1]]),
        innovation_covariance=np.array([[0.8]]),
    )


@pytest.mark.checks("Identification")
@pytest.mark.parametrize("d_u", [0, 1])
def test_the_mapped_system_has_the_output_autocovariances_of_the_model(d_u):
    """Equal autocovariances of y (and, with an input, equal responses to u) mean equal Grams,
    so equal B(X) and v_X: the population quantities of the book see only these moments."""
    model = example_model(d_u)
    system = model.to_system()
    assert not np.any(system.Dv)
    np.testing.assert_allclose(
        system_autocovariances(system, 12), innovations_autocovariances(model, 12), atol=1e-10
    )
    markov = [system.C @ np.linalg.matrix_power(system.A, k) @ system.B for k in range(6)]
    expected = [model.C @ np.linalg.matrix_power(model.A, k) @ model.B for k in range(6)]
    np.testing.assert_allclose(markov, expected, atol=1e-12)


def test_an_autoregression_maps_to_a_well_specified_system():
    """y_{t+1} = a y_t + e_{t+1}: x̂_t = a y_{t-1} and A - K C = 0, so the observable part of
    [x̂; e] is y itself: the eq. (1) form is x_{t+1} = a x_t + sigma w_t, y_t = x_t."""
    model = InnovationsModel(
        A=np.array([[0.6]]),
        B=np.zeros((1, 0)),
        C=np.array([[1.0]]),
        K=np.array([[0.6]]),
        innovation_covariance=np.array([[2.25]]),
    )
    system = model.to_system()
    assert system.is_well_specified
    np.testing.assert_allclose(system.A, [[0.6]], atol=1e-12)
    np.testing.assert_allclose(np.abs(system.Bw), [[1.5]], atol=1e-12)


def test_observable_basis_drops_exactly_the_unobservable_directions():
    A = np.diag([0.5, 0.2, 0.1])
    C = np.array([[1.0, 1.0, 0.0]])
    basis = observable_basis(A, C)
    assert basis.shape == (3, 2)
    np.testing.assert_allclose(basis.T @ basis, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(basis[2], 0, atol=1e-12)


def test_an_unstable_model_is_refused():
    model = example_model()
    unstable = InnovationsModel(
        2.0 * model.A, model.B, model.C, model.K, model.innovation_covariance
    )
    with pytest.raises(ValueError, match="unstable"):
        unstable.to_system()


@pytest.mark.parametrize(
    ("outputs", "match"),
    [
        (np.r_[np.ones(399), np.nan], "non-finite"),
        (np.ones(400), "constant"),
        (np.arange(20.0), "rows"),
    ],
)
def test_bad_series_are_refused_with_a_reason(outputs, match):
    with pytest.raises(ValueError, match=match):
        identify(outputs, max_order=2)


@pytest.fixture(scope="module")
def recovered():
    """For each system: its true constants at H = 5 and, at T = 500 and 5,000, the orders BIC
    picks and the constants of the model of the true order, on 20 replicate series."""
    results = {}
    for name, system in RECOVERY_SYSTEMS.items():
        truth = finite_sample_constants(system, HORIZON, stationary_start=True)
        by_length = {}
        for length in (500, 5000):
            data = simulate(system, random_key(length), REPLICATES, length, True)
            orders, relative = [], []
            for i in range(REPLICATES):
                outputs, inputs = np.asarray(data.outputs[i]), np.asarray(data.inputs[i])
                inputs = inputs if inputs.shape[1] else None
                if length == 5000:
                    found = identify(outputs, inputs)
                    orders.append(found.order)
                else:
                    found = identify(outputs, inputs, order=system.state_dim)
                model = found.candidates[system.state_dim].to_system()
                found = finite_sample_constants(model, HORIZON, stationary_start=True)
                relative.append(
                    [found.bias[x] / truth.bias[x] - 1 for x in truth.bias]
                    + [
                        found.reducible_error[x] / truth.reducible_error[x] - 1
                        for x in truth.reducible_error
                    ]
                )
            by_length[length] = (np.array(orders), np.median(np.abs(relative), 0))
        results[name] = (system, by_length)
    return results


@pytest.mark.checks("Identification")
@pytest.mark.parametrize("name", list(RECOVERY_SYSTEMS))
def test_bic_picks_the_true_order_most_often_on_series_of_length_5000(recovered, name):
    """BIC's most common order is the true one, and its share of the true order is above 30 %
    by the 3-SE (99.73 %) Wilson bound over the 20 series: what 20 series carry on any seed
    (a share of nine in ten would not hold with margin)."""
    system, by_length = recovered[name]
    orders, _ = by_length[5000]
    values, counts = np.unique(orders, return_counts=True)
    assert values[np.argmax(counts)] == system.state_dim, orders
    hits = np.array([np.sum(orders == system.state_dim)])
    low = wilson_interval(hits, orders.size, confidence=0.9973)[0][0]
    assert low > 0.3, (orders, low)


@pytest.mark.checks("Identification")
@pytest.mark.parametrize("name", list(RECOVERY_SYSTEMS))
def test_identified_constants_approach_the_true_ones_at_the_parametric_rate(recovered, name):
    """The median relative error of B(X) and v_X (X = SS, I, MS) over 20 series is within
    10 / sqrt(T) at T = 500 and 5,000, and smaller at 5,000: the identification error of a
    consistent estimator shrinks as 1/sqrt(T). The constant 10 is not derived from a standard
    error: it is set from the errors these series show under the robustness run's seed shifts
    (the largest, v_SS at T = 5,000, up to 6.9 / sqrt(T)), so the test guards the rate and the
    scale, not a precise bound."""
    _, by_length = recovered[name]
    for length, (_, median) in by_length.items():
        assert np.all(median < 10 / np.sqrt(length)), (length, median)
    assert np.all(by_length[5000][1] < by_length[500][1]), by_length


def test_the_thin_svd_gives_nfoursids_own_model():
    """The package's N4SID (Hankel matrices by strides, one thin SVD for every order) and
    nfoursid's (row by row, a full SVD per order): the same A, B, C, D at each order, asked for
    one after the other of the same fit."""
    import pandas as pd
    from nfoursid.nfoursid import NFourSID

    from msbook.fit.identification import _thin_n4sid

    data = simulate(misspecified_controlled_system(0.75), random_key(9), 1, 400, True)
    frame = pd.DataFrame(np.hstack([data.outputs[0], data.inputs[0]]), columns=["y0", "u0"])
    full, thin = NFourSID(frame, ["y0"], ["u0"], 4), _thin_n4sid(frame, ["y0"], ["u0"], 4)
    for n4sid in (full, thin):
        n4sid.subspace_identification()
    np.testing.assert_array_equal(thin.R32, full.R32)
    for rank in (3, 1, 2):
        (full_fit, full_noise), (thin_fit, thin_noise) = (
            n4sid.system_identification(rank=rank) for n4sid in (full, thin)
        )
        for name in ("a", "b", "c", "d"):
            np.testing.assert_allclose(getattr(thin_fit, name), getattr(full_fit, name), atol=1e-10)
        np.testing.assert_allclose(thin_noise, full_noise, atol=1e-10)


def test_the_block_hankel_matrix_is_nfoursids():
    from nfoursid.utils import Utils

    from msbook.fit.identification import _block_hankel

    series = random_generator(2).standard_normal((37, 3))
    for block_rows in (1, 4, 37):
        np.testing.assert_array_equal(
            _block_hankel(series, block_rows), Utils.block_hankel_matrix(series, block_rows)
        )


def test_prediction_errors_are_the_kalman_predictor_run_step_by_step():
    """The filter form of the one-step errors against the predictor's recursion itself."""
    from msbook.fit.identification import prediction_errors

    model = example_model(d_u=1)
    rng = random_generator(4)
    outputs, inputs = rng.standard_normal((300, 1)), rng.standard_normal((300, 1))
    state, expected = np.zeros(2), []
    for t in range(300):
        expected.append(outputs[t] - model.C @ state)
        state = (model.A - model.K @ model.C) @ state + model.B @ inputs[t] + model.K @ outputs[t]
    np.testing.assert_allclose(prediction_errors(model, outputs, inputs), expected, atol=1e-10)


def _errors_step_by_step(model: InnovationsModel, outputs, inputs) -> np.ndarray:
    """e_t = y_t - C x̂_t of the predictor x̂_{t+1} = (A - K C) x̂_t + B u_t + K y_t, x̂_1 = 0."""
    state, errors = np.zeros(model.order), []
    for y, u in zip(outputs, inputs, strict=True):
        errors.append(y - model.C @ state)
        state = (model.A - model.K @ model.C) @ state + model.B @ u + model.K @ y
    return np.array(errors)


def _innovations_series(model: InnovationsModel, samples: int, seed: int, start=None):
    """(y, u) of the innovations form from x̂_1 = ``start`` (default 0), u_t ~ N(0, I)."""
    rng = random_generator(seed)
    inputs = rng.standard_normal((samples, model.B.shape[1]))
    root = np.linalg.cholesky(model.innovation_covariance)
    innovations = rng.standard_normal((samples, len(root))) @ root.T
    state = np.zeros(model.order) if start is None else np.asarray(start, float)
    outputs = []
    for t in range(samples):
        outputs.append(model.C @ state + innovations[t])
        state = model.A @ state + model.B @ inputs[t] + model.K @ innovations[t]
    return np.array(outputs), inputs


def test_bic_is_that_of_the_one_step_errors_after_the_settle_transient():
    """identify's BIC(n) = T log det Sigma_e + k(n) log T, recomputed from each candidate's
    one-step errors after the first ``settle`` = min(T / 10, 10 i) rows, with k(n) = n (2 d_y +
    d_u) + d_y (d_y + 1) / 2 written out (d_u = 1, so that n (d_y + d_u) would differ)."""
    from msbook.fit.identification import parameter_count

    assert [parameter_count(n, 1, 1) for n in (1, 2)] == [4, 7]
    assert parameter_count(3, 2, 1) == 18
    outputs, inputs = _innovations_series(example_model(d_u=1), 400, 11)
    found = identify(outputs, inputs, max_order=2)
    centred = outputs - outputs.mean(axis=0)
    scaled = (inputs - inputs.mean(axis=0)) / inputs.std(axis=0)
    settle = 40  # min(400 // 10, 10 i), i = max(n_max + 1, 2 n_max / d_y) = 4 block rows
    for order, k in ((1, 4), (2, 7)):
        model = found.candidates[order]
        errors = _errors_step_by_step(model, centred, scaled)[settle:]
        covariance = errors.T @ errors / len(errors)
        np.testing.assert_allclose(model.innovation_covariance, covariance, rtol=1e-9)
        expected = 400 * np.log(np.linalg.det(covariance)) + k * np.log(400)
        assert found.criterion[order] == pytest.approx(expected, rel=1e-9, abs=1e-6)


def test_sigma_e_leaves_out_the_start_up_transient():
    """A series that starts far from stationarity (x̂_1 = [100, -100], the predictor from 0):
    the first errors carry C (A - K C)^t x̂_1 and their covariance is far larger, so Sigma_e
    is that of the errors after ``settle`` rows only."""
    from msbook.fit.identification import _scored

    model = example_model(d_u=1)
    samples, settle = 600, 40
    outputs, inputs = _innovations_series(model, samples, 5, start=[100.0, -100.0])
    errors = _errors_step_by_step(model, outputs, inputs)
    whole = errors.T @ errors / samples
    settled = errors[settle:].T @ errors[settle:] / (samples - settle)
    assert whole[0, 0] > 3 * settled[0, 0]  # the transient is what the settle leaves out
    scored, criterion, _ = _scored(model, outputs, inputs, settle)
    np.testing.assert_allclose(scored.innovation_covariance, settled, rtol=1e-9)
    expected = samples * np.log(settled[0, 0]) + 7 * np.log(samples)
    assert criterion == pytest.approx(expected, rel=1e-9)


def test_a_vector_autoregression_maps_to_the_same_output_process():
    """d_y = 2, A - K C = 0 (x̂_{t+1} = K y_t: y_{t+1} = C K y_t + e_{t+1}) with a C that is not
    orthogonal: the observable part of [x̂; e] has square C, and the system in the coordinates
    x = y has the model's autocovariances and A = C K."""
    C = np.array([[1.0, 0.0], [0.8, 1.5]])
    A = np.array([[0.5, 0.3], [-0.2, 0.4]])
    model = InnovationsModel(
        A=A,
        B=np.zeros((2, 0)),
        C=C,
        K=A @ np.linalg.inv(C),
        innovation_covariance=np.array([[1.0, 0.3], [0.3, 0.5]]),
    )
    system = model.to_system()
    assert system.is_well_specified and system.state_dim == 2
    np.testing.assert_allclose(system.A, C @ model.K, atol=1e-12)
    np.testing.assert_allclose(
        system_autocovariances(system, 3), innovations_autocovariances(model, 3), atol=1e-10
    )


def test_the_prediction_errors_are_those_of_the_predictors_recursion():
    """e_t = y_t - C x̂_t with x̂_{t+1} = (A - K C) x̂_t + B u_t + K y_t from x̂_1 = 0, step by
    step, on a series that spans several of the filter's blocks and ends inside one."""
    from msbook.fit.identification import _FILTER_BLOCK, prediction_errors

    model = example_model()
    rows = 2 * _FILTER_BLOCK + 5
    rng = random_generator(3)
    outputs = rng.standard_normal((rows, model.C.shape[0]))
    inputs = rng.standard_normal((rows, model.B.shape[1]))
    state, expected = np.zeros(model.A.shape[0]), []
    for t in range(rows):
        expected.append(outputs[t] - model.C @ state)
        state = (model.A - model.K @ model.C) @ state + model.B @ inputs[t] + model.K @ outputs[t]
    np.testing.assert_allclose(prediction_errors(model, outputs, inputs), expected, atol=1e-12)
