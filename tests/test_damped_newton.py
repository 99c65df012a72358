"""msbook.models.damped_newton: the one Levenberg-Marquardt-damped Newton solver of I."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from msbook.fit.levenberg_marquardt import minimise_rollout_distance
from msbook.models import damped_newton
from msbook.models.grams import per_sample
from msbook.models.moments import population_grams
from msbook.models.systems import misspecified_controlled_system
from msbook.theory.limits import least_squares_limit, rolled_out_minimum


def _rosenbrock(thetas):
    """Rosenbrock's valley as residuals, r = (10 (x_2 - x_1^2), 1 - x_1), for every start."""
    x1, x2 = thetas[:, 0], thetas[:, 1]
    r = np.stack([10 * (x2 - x1**2), 1 - x1], axis=1)
    J = np.zeros((thetas.shape[0], 2, 2))
    J[:, 0, 0], J[:, 0, 1], J[:, 1, 0] = -20 * x1, 10.0, -1.0
    return r, J


def _rosenbrock_exact(thetas):
    """f = ||r||^2 / 2 of the valley with its exact gradient and Hessian."""
    r, J = _rosenbrock(thetas)
    hessian = np.einsum("smp,smq->spq", J, J)
    hessian[:, 0, 0] += -20 * r[:, 0]  # r_0 d^2 r_0 / dx_1^2
    return 0.5 * np.sum(r**2, axis=1), np.einsum("smp,sm->sp", J, r), hessian


STARTS = np.array([[-1.2, 1.0], [2.0, -1.0], [0.0, 0.0], [1.0, 1.0]])


def test_gauss_newton_finds_the_valley_floor_and_flags_a_non_finite_start():
    starts = np.vstack([STARTS, [[np.inf, 0.0]]])
    minimum = damped_newton.minimise_sum_of_squares(_rosenbrock, starts, tolerance=1e-12)
    np.testing.assert_allclose(minimum.theta[:4], 1.0, atol=1e-9)
    assert minimum.converged[:4].all() and not minimum.converged[4]
    assert minimum.steps[3] == 0  # the start at the minimum takes no step
    assert np.isinf(minimum.theta[4, 0]) and minimum.steps[4] == 0  # stays put


def test_exact_hessian_converges_and_a_short_budget_says_it_did_not():
    minimum = damped_newton.minimise(_rosenbrock_exact, STARTS, 100, 1e-10)
    np.testing.assert_allclose(minimum.theta, 1.0, atol=1e-9)
    assert minimum.converged.all()
    assert np.all(minimum.stopping_norm == np.linalg.norm(minimum.gradient, axis=1))
    short = damped_newton.minimise(_rosenbrock_exact, STARTS[:3], 2, 1e-10)
    assert not short.converged.any() and np.all(short.stopping_norm > 1e-10)


def test_a_singular_step_is_rejected_not_raised():
    """A zero Hessian makes the damped system singular: NumPy's solve would raise, the step
    gives NaN (as in JAX) and is rejected until the problem stalls, unconverged."""

    def flat(thetas):  # f = theta_1 with a zero Hessian
        n = thetas.shape[0]
        return thetas[:, 0], np.tile([1.0, 0.0], (n, 1)), np.zeros((n, 2, 2))

    minimum = damped_newton.minimise(flat, np.zeros((2, 2)), 50, 1e-10)
    assert not minimum.converged.any() and np.all(minimum.steps == 0)
    np.testing.assert_array_equal(minimum.theta, 0.0)


def test_one_step_is_the_same_in_numpy_and_in_jax():
    """The step functions take the array module: the same candidate, verdict and state."""
    value, gradient, hessian = _rosenbrock_exact(STARTS[:3])
    state = damped_newton.start(
        STARTS[:3], value, gradient, hessian, np.linalg.norm(gradient, axis=1)
    )
    candidate = damped_newton.propose(state)
    new = _rosenbrock_exact(candidate)
    new_norm = np.linalg.norm(new[1], axis=1)

    def step(state, new, new_norm, xp):
        improved = damped_newton.accepts(state, new[0], xp)
        return damped_newton.advance(state, improved, candidate, *new, new_norm, xp)

    ours = step(state, new, new_norm, np)
    assert ours.accepted.tolist() == [1, 1, 0]  # the third start's step overshoots
    as_jax = jax.tree.map(jnp.asarray, state)
    theirs = jax.jit(lambda s: damped_newton.propose(s, jnp))(as_jax)
    np.testing.assert_allclose(theirs, candidate, rtol=1e-14)
    theirs = jax.jit(lambda s, n, m: step(s, n, m, jnp))(as_jax, new, new_norm)
    for field, mine, jax_field in zip(ours._fields, ours, theirs, strict=True):
        np.testing.assert_allclose(np.asarray(jax_field), mine, rtol=1e-14, err_msg=field)


def test_the_limit_of_i_is_the_fit_of_i_on_population_grams():
    """theory.limits and fit.levenberg_marquardt share the solver: from the same start on the
    population Grams (T = G_MS, S = Sigma_z), the fit lands on the population limit of I."""
    system, horizon = misspecified_controlled_system(0.6), 3
    grams = per_sample(population_grams(system, horizon))
    single = least_squares_limit(population_grams(system, 1))
    start = (single[None, :, :1], single[None, :, 1:])
    limit = rolled_out_minimum(grams, horizon, *start)
    target = least_squares_limit(grams)
    fit = jax.jit(minimise_rollout_distance, static_argnums=(4, 5))(
        jnp.asarray(target[None]), jnp.asarray(grams.zz[None]), *start, horizon, 60, 1e-12
    )
    assert limit.converged and bool(fit.gradient_norm[0] <= 1e-12)
    np.testing.assert_allclose(fit.G_y[0], limit.G_y, rtol=1e-9)
    np.testing.assert_allclose(fit.G_u[0], limit.G_u, rtol=1e-9)


def test_running_reads_budget_tolerance_and_stalls():
    state = damped_newton.start(
        np.zeros((3, 1)),
        np.zeros(3),
        np.zeros((3, 1)),
        np.ones((3, 1, 1)),
        np.array([1.0, 1e-12, 1.0]),
    )
    state = state._replace(
        rejected_in_a_row=np.array([0, 0, damped_newton.MAX_REJECTIONS_IN_A_ROW])
    )
    assert damped_newton.running(state, 10, 1e-10).tolist() == [True, False, False]
    assert not damped_newton.running(state, 0, 1e-10).any()


@pytest.mark.parametrize("accepted", [True, False])
def test_damping_moves_by_its_factors_within_its_bounds(accepted):
    one = np.ones((1, 1))
    state = damped_newton.start(np.zeros((1, 1)), np.ones(1), one, one[None], np.ones(1))
    improved = np.array([accepted])
    new = damped_newton.advance(state, improved, one, np.zeros(1), one, one[None], np.ones(1))
    factor = 1 / damped_newton.DAMPING_DECREASE if accepted else damped_newton.DAMPING_INCREASE
    assert new.damping[0] == pytest.approx(damped_newton.INITIAL_DAMPING * factor)
    assert new.theta[0, 0] == float(accepted) and new.value[0] == float(not accepted)
    assert new.attempts[0] == 1 and new.accepted[0] == int(accepted)
    low, high = damped_newton.DAMPING_BOUNDS
    at_bound = state._replace(damping=np.array([high if not accepted else low]))
    bounded = damped_newton.advance(
        at_bound, improved, one, np.zeros(1), one, one[None], np.ones(1)
    )
    assert bounded.damping[0] == at_bound.damping[0]


def test_each_problem_is_evaluated_with_its_own_data():
    """``data`` rides with the problems: f_i(theta) = ||theta - c_i||^4 (a quartic, so each
    problem takes its own number of steps and the running set shrinks) ends at c_i."""
    from msbook.models.damped_newton import minimise

    centres = np.array([[1.0, -2.0], [0.5, 3.0], [-4.0, 0.25]])

    def evaluate(thetas, centres):
        difference = thetas - centres
        norm2 = np.sum(difference**2, axis=1)
        gradient = 4 * norm2[:, None] * difference
        eye = np.eye(2)[None]
        hessian = 4 * norm2[:, None, None] * eye + 8 * difference[:, :, None] * difference[:, None]
        return norm2**2, gradient, hessian

    starts = np.array([[0.0, 0.0], [0.4, 2.9], [10.0, -10.0]])
    minimum = minimise(evaluate, starts, 200, 1e-10, data=(centres,))
    assert np.all(minimum.converged)
    assert len(set(minimum.steps.tolist())) > 1  # the problems stop at different steps
    np.testing.assert_allclose(minimum.theta, centres, atol=1e-3)
