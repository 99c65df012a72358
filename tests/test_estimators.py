import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

from msbook.fit import estimators
from msbook.fit.estimators import (
    fit_bytes,
    intermediate_model,
    intermediate_predictor,
    multi_step_predictor,
    single_step_model,
    single_step_predictor,
)
from msbook.fit.levenberg_marquardt import step_bytes
from msbook.models.compile_options import AT_SCALE_BYTES
from msbook.models.grams import RegressionGrams, regression_grams
from msbook.models.loss import empirical_loss
from msbook.models.rollout import rollout_predictor, rollout_predictor_numpy
from msbook.models.seeds import random_generator, random_key
from msbook.models.simulation import simulate
from msbook.models.systems import well_specified_system

HORIZON = 4


def multi_step_loss(G_y, G_u, grams: RegressionGrams, horizon: int):
    """The I objective as written in the paper, the oracle of the fits below: the per-sample
    multi-step loss (1/n) sum_t ||Y_t - G(G_y, G_u) z_t||^2 of one dataset."""
    return empirical_loss(rollout_predictor(G_y, G_u, horizon), grams)


@pytest.fixture(scope="module")
def data():
    system = well_specified_system(0.75)
    trajectories = simulate(system, random_key(3), n_datasets=3, length=700)
    lengths = np.array([20, 21, 64, 65, 128, 300, 513, 700])
    return system, trajectories, lengths


def _from_scratch_regression(outputs, inputs, horizon, length):
    """Plain numpy least squares on the explicit regressor and target matrices."""
    n = length - horizon
    regressors = np.hstack([outputs[:n]] + [inputs[i : i + n] for i in range(horizon)])
    targets = np.hstack([outputs[k : k + n] for k in range(1, horizon + 1)])
    coefficient, *_ = np.linalg.lstsq(regressors, targets, rcond=None)
    return coefficient.T


@pytest.mark.parametrize("horizon", [1, HORIZON])
def test_prefix_sum_estimates_equal_refit(data, horizon):
    system, trajectories, lengths = data
    outputs, inputs = np.asarray(trajectories.outputs), np.asarray(trajectories.inputs)
    grams = regression_grams(trajectories.outputs, trajectories.inputs, horizon, lengths)
    estimates = np.asarray(multi_step_predictor(grams))
    for dataset in range(outputs.shape[0]):
        for g, length in enumerate(lengths):
            refit = _from_scratch_regression(outputs[dataset], inputs[dataset], horizon, length)
            assert np.max(np.abs(estimates[dataset, g] - refit)) < 1e-10


def test_single_step_predictor_is_the_rollout(data):
    _, trajectories, lengths = data
    grams = regression_grams(trajectories.outputs, trajectories.inputs, 1, lengths)
    G_y, G_u = single_step_model(grams)
    G = np.asarray(single_step_predictor(grams, HORIZON))
    expected = np.asarray(rollout_predictor(G_y[1, 2], G_u[1, 2], HORIZON))
    # explicit atol: numpy's default 1e-8 would hide any difference at the stated 1e-13
    assert np.allclose(G[1, 2], expected, rtol=1e-13, atol=1e-14)
    # manual rollout of a forecast
    z = np.array([0.3, -1.0, 0.5, 0.2, -0.4, 1.1])
    forecast, state = [], z[:2]
    gy, gu = np.asarray(G_y[1, 2]), np.asarray(G_u[1, 2])
    for k in range(HORIZON):
        state = gy @ state + gu @ z[2 + k : 3 + k]
        forecast.append(state)
    assert np.allclose(G[1, 2] @ z, np.concatenate(forecast), rtol=1e-12, atol=1e-13)


@pytest.fixture(scope="module")
def intermediate_fits(data):
    _, trajectories, lengths = data
    single = regression_grams(trajectories.outputs, trajectories.inputs, 1, lengths)
    multi = regression_grams(trajectories.outputs, trajectories.inputs, HORIZON, lengths)
    G_y, G_u = single_step_model(single)
    return multi, (G_y, G_u), intermediate_model(multi, G_y, G_u, HORIZON)


def _scipy_intermediate(grams_one, G_y0, G_u0, horizon):
    """I by scipy's least_squares on the same Grams: residual vec((G(theta) - Ĝ^MS) L),
    S_zz / n = L L^T, so ||residual||^2 is the multi-step loss up to a constant."""
    d_y, d_u = G_u0.shape
    second_moment = np.asarray(grams_one.zz) / float(grams_one.count)
    root = np.linalg.cholesky(second_moment)
    target = np.linalg.solve(np.asarray(grams_one.zz), np.asarray(grams_one.Yz).T).T

    def residual(theta):
        G_y, G_u = theta[: d_y * d_y].reshape(d_y, d_y), theta[d_y * d_y :].reshape(d_y, d_u)
        return ((rollout_predictor_numpy(G_y, G_u, horizon) - target) @ root).ravel()

    start = np.concatenate([np.ravel(G_y0), np.ravel(G_u0)])
    result = scipy.optimize.least_squares(residual, start, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return result.x


def _flat_fits(array):
    """Merge the (dataset, N) axes of a batch of fits."""
    array = np.asarray(array)
    return array.reshape(array.shape[0] * array.shape[1], *array.shape[2:])


class _LocalGeometry:
    """Gradient norm and smallest Hessian eigenvalue of the per-sample multi-step loss, by
    jax.grad / jax.hessian of :func:`multi_step_loss` (YY included, not the LM objective).

    Near a minimiser theta*, ||theta - theta*|| <= ||grad f(theta)|| / lambda_min; the
    distance bounds below use a factor 2 for the variation of lambda_min nearby.
    """

    def __init__(self, d_y, d_u, horizon):
        self.d_y, self.d_u, self.horizon = d_y, d_u, horizon
        self._gradient = jax.jit(jax.grad(self._loss))
        self._hessian = jax.jit(jax.hessian(self._loss))

    def _loss(self, theta, grams):
        n_y = self.d_y * self.d_y
        G_y = theta[:n_y].reshape(self.d_y, self.d_y)
        G_u = theta[n_y:].reshape(self.d_y, self.d_u)
        return multi_step_loss(G_y, G_u, grams, self.horizon)

    def gradient_norm(self, theta, grams):
        return float(np.linalg.norm(self._gradient(jnp.asarray(theta), grams)))

    def scaled_gradient_norm(self, theta, grams):
        """sqrt(||grad_{G_y}||^2 / s_y^2 + ||grad_{G_u}||^2 / (s_y s_u)), s_y and s_u the mean
        per-sample second moments of an output y_t and an input u_t: the convergence test."""
        gradient = np.asarray(self._gradient(jnp.asarray(theta), grams))
        moments = np.diag(np.asarray(grams.zz)) / float(grams.count)
        s_y = moments[: self.d_y].mean()
        norm = np.sum(gradient[: self.d_y**2] ** 2) / s_y**2
        if self.d_u:
            s_u = moments[self.d_y : self.d_y + self.d_u].mean()
            norm += np.sum(gradient[self.d_y**2 :] ** 2) / (s_y * s_u)
        return float(np.sqrt(norm))

    def curvature(self, theta, grams):
        return float(np.linalg.eigvalsh(np.asarray(self._hessian(jnp.asarray(theta), grams)))[0])


def _check_against_independent_routes(multi, G_y0, G_u0, fit, horizon):
    """Every fit of the batch: the gradient recomputed independently, and the minimiser
    against scipy's from the same start (within the distance bound of one minimiser; another
    local minimum would lie far outside it)."""
    grams = RegressionGrams(*(_flat_fits(g) for g in multi))
    G_y, G_u, starts_y, starts_u = (_flat_fits(a) for a in (fit.G_y, fit.G_u, G_y0, G_u0))
    assert bool(np.all(fit.converged))
    geometry = _LocalGeometry(G_y.shape[1], G_u.shape[2], horizon)
    for index in range(G_y.shape[0]):
        one = RegressionGrams(*(g[index] for g in grams))
        theta = np.concatenate([G_y[index].ravel(), G_u[index].ravel()])
        ours = geometry.gradient_norm(theta, one)
        # the stored norm is of the LM objective (same gradient up to rounding): 1 % slack
        assert geometry.scaled_gradient_norm(theta, one) <= 1.01e-8
        other = _scipy_intermediate(one, starts_y[index], starts_u[index], horizon)
        theirs = geometry.gradient_norm(other, one)
        curvature = geometry.curvature(theta, one)
        assert curvature > 0
        assert np.linalg.norm(theta - other) <= 2 * (ours + theirs) / curvature + 1e-12


@pytest.mark.checks("Prop. III.3")
def test_intermediate_fits_are_the_minimisers_found_by_scipy(intermediate_fits):
    """Prop. III.3's estimator: every fit of the batch is a stationary point by jax.grad and
    the minimiser scipy.optimize.least_squares finds from the same start."""
    multi, (G_y, G_u), fit = intermediate_fits
    _check_against_independent_routes(multi, G_y, G_u, fit, HORIZON)
    rolled = rollout_predictor(fit.G_y[0, -1], fit.G_u[0, -1], HORIZON)
    np.testing.assert_allclose(
        intermediate_predictor(fit, HORIZON)[0, -1], rolled, rtol=1e-13, atol=1e-14
    )
    one = RegressionGrams(*(g[0, -1] for g in multi))
    loss_i = float(multi_step_loss(fit.G_y[0, -1], fit.G_u[0, -1], one, HORIZON))
    rng = random_generator(1)
    for _ in range(5):
        bump = 1e-4 * rng.standard_normal(fit.G_y[0, -1].shape)
        assert float(multi_step_loss(fit.G_y[0, -1] + bump, fit.G_u[0, -1], one, HORIZON)) > loss_i


@pytest.mark.parametrize("output_scale, input_scale", [(1000, 1000), (1000, 1), (1e-3, 1)])
def test_the_fit_of_I_does_not_depend_on_the_units_of_the_data(
    data, intermediate_fits, output_scale, input_scale
):
    """y in other units (a y, b u): the same verdicts and steps, the same G_y and G_u (b / a) to
    rounding, so the same predictor in the new units. An absolute gradient tolerance fails
    this: at a = 1000 the gradient is 10^6 times larger and the fits run on, at a = 1e-3 they
    stop early."""
    _, trajectories, lengths = data
    multi, _, fit = intermediate_fits
    outputs, inputs = output_scale * trajectories.outputs, input_scale * trajectories.inputs
    single = regression_grams(outputs, inputs, 1, lengths)
    rescaled = regression_grams(outputs, inputs, HORIZON, lengths)
    G_y, G_u = single_step_model(single)
    other = intermediate_model(rescaled, G_y, G_u, HORIZON)
    assert 0 < int(np.min(fit.steps))  # the fits move, and do so alike
    np.testing.assert_array_equal(other.steps, fit.steps)
    np.testing.assert_array_equal(other.converged, fit.converged)
    np.testing.assert_allclose(other.G_y, fit.G_y, rtol=1e-9, atol=1e-12)
    ratio = output_scale / input_scale
    np.testing.assert_allclose(other.G_u / ratio, fit.G_u, rtol=1e-9, atol=1e-12)
    d_y = G_y.shape[-1]
    units = np.where(np.arange(d_y + HORIZON * G_u.shape[-1]) < d_y, 1.0, ratio)
    np.testing.assert_allclose(
        intermediate_predictor(other, HORIZON) / units,
        intermediate_predictor(fit, HORIZON),
        rtol=1e-9,
        atol=1e-12,
    )


@pytest.mark.parametrize(("horizon", "with_inputs"), [(21, True), (25, False)])
def test_scanned_objective_fits_long_horizons(data, horizon, with_inputs):
    """H >= SCAN_FROM_HORIZON: the fits the scan carries (Fig. 6, the nonlinear chapter)."""
    from msbook.fit.intermediate_objective import SCAN_FROM_HORIZON

    assert horizon >= SCAN_FROM_HORIZON
    _, trajectories, _ = data
    outputs = trajectories.outputs[:2]
    inputs = trajectories.inputs[:2] if with_inputs else jnp.zeros((2, outputs.shape[1], 0))
    lengths = np.array([300, 700])
    single = regression_grams(outputs, inputs, 1, lengths)
    multi = regression_grams(outputs, inputs, horizon, lengths)
    G_y, G_u = single_step_model(single)
    fit = intermediate_model(multi, G_y, G_u, horizon)
    _check_against_independent_routes(multi, G_y, G_u, fit, horizon)


def test_intermediate_with_horizon_one_is_single_step(data):
    _, trajectories, lengths = data
    single = regression_grams(trajectories.outputs, trajectories.inputs, 1, lengths)
    G_y, G_u = single_step_model(single)
    fit = intermediate_model(single, G_y + 0.05, G_u - 0.05, 1)
    assert np.allclose(fit.G_y, G_y, atol=1e-9) and np.allclose(fit.G_u, G_u, atol=1e-9)


def test_adam_approaches_the_same_minimiser(intermediate_fits):
    """The paper's Adam (fixed step 1e-2): every fit lies within the distance bound
    2 (||grad f(Adam)|| + ||grad f(LM)||) / lambda_min of the LM minimiser, and Adam does
    not reach LM's gradient tolerance (both measured as the convergence test does)."""
    multi, (G_y, G_u), fit = intermediate_fits
    adam = intermediate_model(multi, G_y, G_u, HORIZON, method="adam", max_steps=3000)
    grams = RegressionGrams(*(_flat_fits(g) for g in multi))
    geometry = _LocalGeometry(G_y.shape[-1], G_u.shape[-1], HORIZON)
    theta = lambda f: np.concatenate(  # noqa: E731
        [
            _flat_fits(f.G_y).reshape(grams.count.size, -1),
            _flat_fits(f.G_u).reshape(grams.count.size, -1),
        ],
        axis=1,
    )
    theta_lm, theta_adam = theta(fit), theta(adam)
    for index in range(theta_lm.shape[0]):
        one = RegressionGrams(*(g[index] for g in grams))
        bound = (
            2
            * (
                geometry.gradient_norm(theta_adam[index], one)
                + geometry.gradient_norm(theta_lm[index], one)
            )
            / geometry.curvature(theta_lm[index], one)
        )
        assert np.linalg.norm(theta_adam[index] - theta_lm[index]) <= bound
    assert float(np.median(adam.scaled_gradient_norm)) > 10 * float(
        np.max(fit.scaled_gradient_norm)
    )


def test_unknown_method(intermediate_fits):
    multi, (G_y, G_u), _ = intermediate_fits
    with pytest.raises(ValueError, match="method"):
        intermediate_model(multi, G_y, G_u, HORIZON, method="sgd")


@pytest.mark.parametrize("slots, queue_bytes", [(7, 1.0), (7, 4e8)])
def test_large_batches_through_a_small_pool_give_the_same_fits(
    intermediate_fits, monkeypatch, slots, queue_bytes
):
    """A pool of 7 slots refilled from the queue (one queue, or queues of 7 fits with
    padding) gives every fit the same minimiser, verdict and step count as the default."""
    import msbook.fit.levenberg_marquardt as levenberg_marquardt

    multi, (G_y, G_u), whole = intermediate_fits
    repeat = lambda a: jnp.concatenate([a] * 15)  # noqa: E731  (3 x 15 = 45 datasets)
    big = RegressionGrams(*(repeat(g) for g in multi))
    monkeypatch.setattr(levenberg_marquardt, "FIT_SLOTS", slots)
    monkeypatch.setattr(levenberg_marquardt, "FIT_QUEUE_BYTES", queue_bytes)
    estimators._intermediate_model.clear_cache()  # it read FIT_SLOTS when traced
    pooled = intermediate_model(big, repeat(G_y), repeat(G_u), HORIZON)
    estimators._intermediate_model.clear_cache()  # it read FIT_SLOTS when traced
    n = whole.G_y.shape[0]
    for index in range(pooled.G_y.shape[0]):
        np.testing.assert_allclose(pooled.G_y[index], whole.G_y[index % n], rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(pooled.converged, repeat(whole.converged))
    np.testing.assert_array_equal(pooled.steps, repeat(whole.steps))


@pytest.mark.parametrize(
    ("horizon", "padded_horizon", "with_inputs"),
    [(3, 7, True), (10, 25, False), (25, 25, True)],
)
def test_padded_fit_has_the_same_minimiser(data, horizon, padded_horizon, with_inputs):
    """A fit at the shapes of a longer horizon (rows beyond H weighted zero) lands on the
    same I as the fit at H: one compilation then serves a whole sweep over H (Fig. 6)."""
    _, trajectories, _ = data
    outputs = trajectories.outputs
    inputs = trajectories.inputs if with_inputs else jnp.zeros((3, outputs.shape[1], 0))
    lengths = np.array([64, 300, 700])
    G_y, G_u = single_step_model(regression_grams(outputs, inputs, 1, lengths))
    multi = regression_grams(outputs, inputs, horizon, lengths)
    plain = intermediate_model(multi, G_y, G_u, horizon)
    padded = intermediate_model(multi, G_y, G_u, horizon, padded_horizon=padded_horizon)
    assert np.allclose(padded.G_y, plain.G_y, rtol=0, atol=1e-10)
    assert np.allclose(padded.G_u, plain.G_u, rtol=0, atol=1e-10)
    assert np.array_equal(padded.converged, plain.converged) and np.all(plain.converged)


def test_padded_grams_keep_the_least_squares_fit(data):
    from msbook.fit.estimators import least_squares, pad_grams

    _, trajectories, _ = data
    lengths = np.array([64, 700])
    grams = regression_grams(trajectories.outputs, trajectories.inputs, 3, lengths)
    padded = pad_grams(grams, 3, 5, trajectories.inputs.shape[-1])
    G, G_padded = np.asarray(least_squares(grams)), np.asarray(least_squares(padded))
    rows, columns = G.shape[-2:]
    assert G_padded.shape[-2:] == (rows * 5 // 3, columns + 2 * trajectories.inputs.shape[-1])
    assert np.allclose(G_padded[..., :rows, :columns], G, atol=1e-12)
    assert np.all(G_padded[..., rows:, :] == 0) and np.allclose(G_padded[..., :, columns:], 0)
    with pytest.raises(ValueError, match="padded_horizon"):
        pad_grams(grams, 3, 2, trajectories.inputs.shape[-1])


def test_large_batches_of_fits_and_adam_compile_as_streaming_programs():
    """``fit_bytes``: a batch's summed step temporaries, at scale from ``AT_SCALE_BYTES`` on."""
    at_least = -(-int(AT_SCALE_BYTES) // step_bytes(5, 2, 1))  # fewest fits that reach it
    for n_fits, at_scale in [(at_least - 1, False), (at_least, True)]:
        G_u0 = np.zeros((n_fits, 2, 1))
        assert fit_bytes("levenberg-marquardt", G_u0, 5) == n_fits * step_bytes(5, 2, 1)
        assert (fit_bytes("levenberg-marquardt-autodiff", G_u0, 5) >= AT_SCALE_BYTES) == at_scale
    assert fit_bytes("levenberg-marquardt", np.zeros((10, 10, 2, 1)), 5) < AT_SCALE_BYTES  # a test
    assert fit_bytes("levenberg-marquardt", np.zeros((200, 25, 2, 1)), 5) >= AT_SCALE_BYTES  # MC
    assert fit_bytes("levenberg-marquardt", np.zeros((100, 4, 0)), 25) >= AT_SCALE_BYTES  # Fig. 6
    assert fit_bytes("adam", np.zeros((1, 2, 1)), 5) == np.inf


@pytest.mark.parametrize("padded_horizon", [None, HORIZON + 1])
def test_intermediate_model_sizes_its_batch_at_the_fitted_horizon(monkeypatch, padded_horizon):
    """The program of a padded fit is chosen by the size of its fits at H', not at H."""
    name = "_intermediate_model" if padded_horizon is None else "_intermediate_model_padded"
    program = getattr(estimators, name)
    sized = []
    monkeypatch.setattr(
        program, "program_for", lambda *arguments: sized.append(arguments) or (lambda *_: None)
    )
    monkeypatch.setattr(estimators, "pad_grams", lambda grams, *_: grams)
    grams = RegressionGrams(*(np.zeros((3, 1, 1)) for _ in range(4)))
    G_y0, G_u0 = np.zeros((3, 2, 2)), np.zeros((3, 2, 1))
    intermediate_model(grams, G_y0, G_u0, HORIZON, padded_horizon=padded_horizon)
    (arguments,) = sized
    fitted_horizon = padded_horizon or HORIZON
    size = program.data_bytes(*arguments)
    assert (
        size
        == fit_bytes("levenberg-marquardt", G_u0, fitted_horizon)
        == 3 * step_bytes(fitted_horizon, 2, 1)
    )
