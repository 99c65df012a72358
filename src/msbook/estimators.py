"""The three H-step estimators of Section II, computed from Gram matrices.

* SS, eq. (single-step LS): [Ĝ_y, Ĝ_u] = argmin sum_{t=1}^{N-1} ||y_{t+1} - G_y y_t - G_u u_t||^2,
  rolled out to Ĝ^SS = G(Ĝ_y, Ĝ_u).
* MS, eq. (multistep LS): Ĝ^MS = argmin_G sum_{t=1}^{N-H} ||Y_t - G z_t||^2 = S_Yz S_zz^{-1}.
* I, eq. (multistep LS) with S the rolled-out class: (Ĝ^I_y, Ĝ^I_u) minimises the multi-step
  loss over single-step models. Since

      sum_t ||Y_t - G z_t||^2 = ||(G - Ĝ^MS) S_zz^{1/2}||_F^2 + const,

  it is a small nonlinear least-squares problem in (G_y, G_u) whose data enter only through
  S_zz and Ĝ^MS. It is solved by Levenberg-Marquardt (optimistix), initialised at SS, or by
  the paper's Adam (optax, step 1e-2, initialised at SS). Both report whether they converged.

All functions accept any leading batch shape (datasets, grid of N) on the Gram arrays.
"""

from __future__ import annotations

from functools import partial
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from msbook.loss import empirical_loss
from msbook.rollout import rollout_predictor
from msbook.statistics import RegressionGrams

ESTIMATORS = ("SS", "I", "MS")
"""The three predictor classes: single-step rolled out, intermediate, multi-step."""
IntermediateMethod = Literal["levenberg-marquardt", "adam"]
GRADIENT_TOLERANCE = 1e-8
"""A fit of I counts as converged when ||grad f|| <= this, f the per-sample multi-step loss."""
ROUNDING_SLACK = 1e-13
"""Relative increase of the loss that a Levenberg-Marquardt step may make and still count."""
MAX_REJECTIONS_IN_A_ROW = 12
"""LM gives up on a dataset after this many rejected steps in a row (damping grown 4^12-fold:
the loss no longer decreases at rounding level), so one stalled fit cannot hold a vmapped
batch for the whole budget."""
TAIL_FRACTION = 0.1
"""The whole batch steps together while more than this share of it (at least ``MIN_TAIL``
datasets) is still running; the stragglers are then gathered and finished on their own."""
MIN_TAIL = 32
SINGLE_LOOP_UP_TO = 128
"""Batches of at most this many fits step together to the end in one loop: the stragglers
cost them little, and one loop body compiles in about two thirds of the time of two (the
book's chapters fit batches of 100 at a dozen horizons)."""
DEFAULT_STEPS = {"levenberg-marquardt": 60, "adam": 2000}
"""Iteration budgets. LM stops as soon as the gradient tolerance is met (usually a handful of
steps from SS; long horizons of ill-conditioned problems take tens); Adam with step 1e-2
always takes its full budget."""


class IntermediateFit(NamedTuple):
    """Result of fitting the intermediate predictor I.

    Attributes
    ----------
    G_y, G_u : jax.Array
        The fitted single-step model, shapes (..., d_y, d_y) and (..., d_y, d_u).
    converged : jax.Array of bool
        Whether the gradient norm of the per-sample loss is at most the tolerance.
    steps : jax.Array of int
        Accepted Levenberg-Marquardt steps, or the number of Adam steps.
    gradient_norm : jax.Array
        ||grad_theta f(Ĝ_y, Ĝ_u)|| at the returned point.
    """

    G_y: jax.Array
    G_u: jax.Array
    converged: jax.Array
    steps: jax.Array
    gradient_norm: jax.Array


def least_squares(grams: RegressionGrams) -> jax.Array:
    """The unconstrained least-squares coefficient S_Yz S_zz^{-1}, shape (..., d_Y, d_z)."""
    factor = jax.scipy.linalg.cho_factor(grams.zz, lower=True)
    solution = jax.scipy.linalg.cho_solve(factor, jnp.swapaxes(grams.Yz, -1, -2))
    return jnp.swapaxes(solution, -1, -2)


def single_step_model(single_step_grams: RegressionGrams) -> tuple[jax.Array, jax.Array]:
    """(Ĝ_y, Ĝ_u) of eq. (single-step LS) from the H = 1 Gram matrices."""
    coefficient = least_squares(single_step_grams)
    d_y = coefficient.shape[-2]
    return coefficient[..., :d_y], coefficient[..., d_y:]


@partial(jax.jit, static_argnames="horizon")
def single_step_predictor(single_step_grams: RegressionGrams, horizon: int) -> jax.Array:
    """Ĝ^SS = G(Ĝ_y, Ĝ_u), eq. (single-step rolled out G)."""
    G_y, G_u = single_step_model(single_step_grams)
    return _batched_rollout(G_y, G_u, horizon)


multi_step_predictor = jax.jit(least_squares)
"""Ĝ^MS = S_Yz S_zz^{-1}, eq. (multistep LS) with S unconstrained."""


def _flatten_batch(array: jax.Array, n_batch: int) -> jax.Array:
    """Merge the first ``n_batch`` axes into one."""
    leading = int(np.prod(array.shape[:n_batch], dtype=int))
    return array.reshape(leading, *array.shape[n_batch:])


def _batched_rollout(G_y: jax.Array, G_u: jax.Array, horizon: int) -> jax.Array:
    batch_shape = G_y.shape[:-2]
    n_batch = len(batch_shape)
    flat = jax.vmap(lambda gy, gu: rollout_predictor(gy, gu, horizon))(
        _flatten_batch(G_y, n_batch), _flatten_batch(G_u, n_batch)
    )
    return flat.reshape(*batch_shape, *flat.shape[-2:])


def multi_step_loss(
    G_y: jax.Array, G_u: jax.Array, grams: RegressionGrams, horizon: int
) -> jax.Array:
    """Per-sample multi-step loss (1/n) sum_t ||Y_t - G(G_y, G_u) z_t||^2 of one dataset."""
    return empirical_loss(rollout_predictor(G_y, G_u, horizon), grams)


def _gradient_norm(G_y: jax.Array, G_u: jax.Array, grams: RegressionGrams, horizon: int):
    grad_y, grad_u = jax.grad(multi_step_loss, argnums=(0, 1))(G_y, G_u, grams, horizon)
    return jnp.sqrt(jnp.sum(grad_y**2) + jnp.sum(grad_u**2))


SCAN_FROM_HORIZON = 21
"""From this H on, the I objective is evaluated by a scan over block rows (compile time
independent of H); below it, G(G_y, G_u) is built explicitly: 1.5 to 3.5 times faster to
run at H = 20 (measured on Fig. 4's and Fig. 5's problems), at a longer compile."""

FEW_FITS = 5000
"""A batch of at most this many fits uses the scan from ``SCAN_FOR_FEW_FITS_FROM`` on: there
compilation, not running, dominates (Fig. 4's 900 fits at H = 20: 4.9 s of compilation
explicitly, 3.0 s by the scan, against well under a second of running either way)."""
SCAN_FOR_FEW_FITS_FROM = 10


def uses_scan(horizon: int, n_fits: int) -> bool:
    """Whether the I objective of ``n_fits`` fits at horizon H is evaluated by the row scan."""
    return horizon >= SCAN_FROM_HORIZON or (
        horizon >= SCAN_FOR_FEW_FITS_FROM and n_fits <= FEW_FITS
    )


def _weighted_rollout_distance(
    G_y,
    G_u,
    target,
    second_moment,
    horizon: int,
    row_weights: jax.Array | None = None,
    scan: bool | None = None,
) -> jax.Array:
    """tr((G(G_y, G_u) - T) S (G(G_y, G_u) - T)^T), block row k weighted by ``row_weights[k]``.

    Without ``scan`` (default: H >= ``SCAN_FROM_HORIZON``) G(G_y, G_u) is built explicitly.
    With it, one block row at a time: row k + 1 is [G_y^{k+1}, G_y^k G_u, (input part of row
    k)] with the input part shifted right by one block, so a ``lax.scan`` over k carries G_y^k
    and the previous input row, and the traced graph (and the compile time of its Hessian)
    does not grow with H.
    ``row_weights`` (shape (H,), default all ones) masks the padded rows of a padded fit.
    """
    if not (horizon >= SCAN_FROM_HORIZON if scan is None else scan):
        difference = rollout_predictor(G_y, G_u, horizon) - target
        if row_weights is None:
            return jnp.sum((difference @ second_moment) * difference)
        row_losses = jnp.sum(
            ((difference @ second_moment) * difference).reshape(horizon, -1), axis=1
        )
        return jnp.sum(row_weights * row_losses)
    d_y, d_u = G_u.shape
    target_rows = target.reshape(horizon, d_y, target.shape[-1])

    def row_step(carry, target_row):
        power, input_row = carry
        next_input_row = jnp.concatenate([power @ G_u, input_row[:, : input_row.shape[1] - d_u]], 1)
        next_power = power @ G_y
        difference = jnp.concatenate([next_power, next_input_row], axis=1) - target_row
        return (next_power, next_input_row), jnp.sum((difference @ second_moment) * difference)

    initial = (jnp.eye(d_y, dtype=G_y.dtype), jnp.zeros((d_y, horizon * d_u), G_y.dtype))
    _, row_losses = jax.lax.scan(row_step, initial, target_rows)
    return jnp.sum(row_losses if row_weights is None else row_weights * row_losses)


class _LevenbergMarquardtState(NamedTuple):
    """Per-dataset state of the damped Newton iteration (leading axis: datasets)."""

    theta: jax.Array
    value: jax.Array
    gradient: jax.Array
    hessian: jax.Array
    damping: jax.Array
    accepted: jax.Array
    attempts: jax.Array
    rejected_in_a_row: jax.Array


def _derivatives(objective, theta):
    """f, nabla f and nabla^2 f at theta: one forward-over-reverse pass per direction."""
    gradient_of = jax.grad(objective)
    gradients, hessian = jax.vmap(lambda v: jax.jvp(gradient_of, (theta,), (v,)))(
        jnp.eye(theta.size, dtype=theta.dtype)
    )
    return objective(theta), gradients[0], hessian


def _fit_levenberg_marquardt(
    grams, G_y0, G_u0, horizon, max_steps, tolerance, row_weights=None, scan=None
):
    """A batch of datasets: Levenberg-Marquardt-damped Newton steps on the multi-step loss.

    With S = S_zz / n and the target Ĝ^MS, the loss is f(theta) = tr((G - Ĝ) S (G - Ĝ)^T)
    up to a constant. Each step solves (nabla^2 f + lambda abs(diag nabla^2 f)) delta = -nabla f,
    accepts it if f decreases and adapts lambda. The exact Hessian (not only its
    Gauss-Newton part) is used because the residual G(theta) - Ĝ^MS does not vanish at the
    optimum, where plain Gauss-Newton converges only linearly. A dataset stops once its
    gradient norm is at most ``tolerance``, after ``MAX_REJECTIONS_IN_A_ROW`` rejected steps in
    a row, or after ``max_steps`` attempts; ``steps`` counts accepted steps.

    Under ``vmap`` a loop runs until its slowest member stops, and a few datasets need many
    more steps than the rest. So a batch larger than ``SINGLE_LOOP_UP_TO`` steps together
    only while more than ``TAIL_FRACTION`` of it is running; the datasets still running are
    then gathered (that many at a time) and iterated to the end on their own.

    ``row_weights`` (shape (H,), padded fits) and ``scan``: see :func:`_weighted_rollout_distance`.
    """
    second_moment = grams.zz / grams.count[..., None, None]
    target = least_squares(grams)
    n_datasets, d_y, d_u = G_u0.shape
    n_y = d_y * d_y

    def objective(theta, target, second_moment):
        G_y, G_u = theta[:n_y].reshape(d_y, d_y), theta[n_y:].reshape(d_y, d_u)
        return _weighted_rollout_distance(
            G_y, G_u, target, second_moment, horizon, row_weights, scan
        )

    def start(theta, target, second_moment):
        value, gradient, hessian = _derivatives(
            lambda t: objective(t, target, second_moment), theta
        )
        zero = jnp.zeros((), dtype=int)
        return _LevenbergMarquardtState(
            theta, value, gradient, hessian, jnp.asarray(1e-3), zero, zero, zero
        )

    def running(state):
        return (
            (state.attempts < max_steps)
            & (jnp.linalg.norm(state.gradient, axis=-1) > tolerance)
            & (state.rejected_in_a_row < MAX_REJECTIONS_IN_A_ROW)
        )

    def step(state, target, second_moment):
        hessian = state.hessian
        scaled = hessian + state.damping * jnp.diag(jnp.abs(jnp.diag(hessian)))
        candidate = state.theta - jnp.linalg.solve(scaled, state.gradient)
        value, gradient, hessian = _derivatives(
            lambda t: objective(t, target, second_moment), candidate
        )
        # Near the optimum f changes by less than its rounding error; allow that slack so
        # Newton's quadratic convergence is not cut short by a rounding-level "increase".
        improved = value <= state.value + ROUNDING_SLACK * jnp.abs(state.value)
        keep = lambda new, old: jnp.where(improved, new, old)  # noqa: E731
        return _LevenbergMarquardtState(
            theta=keep(candidate, state.theta),
            value=keep(value, state.value),
            gradient=keep(gradient, state.gradient),
            hessian=keep(hessian, state.hessian),
            damping=jnp.clip(keep(state.damping / 5, state.damping * 4), 1e-12, 1e12),
            accepted=state.accepted + improved,
            attempts=state.attempts + 1,
            rejected_in_a_row=keep(0, state.rejected_in_a_row + 1),
        )

    batched_step = jax.vmap(step)

    def advance(state, target, second_moment):
        """One step for the datasets still running; the others are left as they are."""
        active = running(state)
        stepped = batched_step(state, target, second_moment)
        return jax.tree.map(
            lambda new, old: jnp.where(active.reshape(-1, *[1] * (new.ndim - 1)), new, old),
            stepped,
            state,
        )

    theta0 = jnp.concatenate([G_y0.reshape(n_datasets, -1), G_u0.reshape(n_datasets, -1)], 1)
    state = jax.vmap(start)(theta0, target, second_moment)
    if n_datasets <= SINGLE_LOOP_UP_TO:
        state = jax.lax.while_loop(
            lambda s: jnp.any(running(s)), lambda s: advance(s, target, second_moment), state
        )
        return _fit_result(state, n_datasets, d_y, d_u, tolerance)
    tail = max(MIN_TAIL, int(np.ceil(TAIL_FRACTION * n_datasets)))
    state = jax.lax.while_loop(
        lambda s: jnp.sum(running(s)) > tail, lambda s: advance(s, target, second_moment), state
    )

    def finish_some(state):
        active = running(state)
        index = jnp.nonzero(active, size=tail, fill_value=n_datasets)[0]
        take = lambda a: a.at[index].get(mode="fill", fill_value=0)  # noqa: E731
        sub = jax.tree.map(take, state)
        sub_target, sub_moment = take(target), take(second_moment)
        valid = index < n_datasets
        sub = sub._replace(attempts=jnp.where(valid, sub.attempts, max_steps))
        sub = jax.lax.while_loop(
            lambda s: jnp.any(running(s)), lambda s: advance(s, sub_target, sub_moment), sub
        )
        return jax.tree.map(lambda a, b: a.at[index].set(b, mode="drop"), state, sub)

    state = jax.lax.while_loop(lambda s: jnp.any(running(s)), finish_some, state)
    return _fit_result(state, n_datasets, d_y, d_u, tolerance)


def _fit_result(state, n_datasets, d_y, d_u, tolerance) -> IntermediateFit:
    """The fitted models and convergence flags from the final Levenberg-Marquardt state."""
    n_y = d_y * d_y
    G_y = state.theta[:, :n_y].reshape(n_datasets, d_y, d_y)
    G_u = state.theta[:, n_y:].reshape(n_datasets, d_y, d_u)
    # f(theta) is the per-sample multi-step loss up to a constant: same gradient.
    gradient_norm = jnp.linalg.norm(state.gradient, axis=-1)
    return IntermediateFit(G_y, G_u, gradient_norm <= tolerance, state.accepted, gradient_norm)


FIT_WORKING_SET = 2e8
"""Bytes of the largest per-step temporaries (Hessian directions times the H-step matrix) that
one slice of the Levenberg-Marquardt batch may use; larger batches are fitted slice after
slice (``lax.map``), which keeps them in cache and their memory bounded (a 50,000-fit batch at
H = 20 ran 6 times slower per fit than a 10,000-fit one)."""


def _fit_in_slices(
    grams, G_y0, G_u0, horizon, max_steps, tolerance, row_weights=None
) -> IntermediateFit:
    """:func:`_fit_levenberg_marquardt` over slices of at most ``FIT_WORKING_SET`` bytes."""
    n_fits, d_y, d_u = G_u0.shape
    scan = uses_scan(horizon, n_fits)
    n_params = d_y * d_y + d_y * d_u
    per_fit = 8 * n_params * grams.Yz.shape[-2] * grams.Yz.shape[-1]
    size = max(256, int(FIT_WORKING_SET // per_fit))
    if n_fits <= size:
        return _fit_levenberg_marquardt(
            grams, G_y0, G_u0, horizon, max_steps, tolerance, row_weights, scan
        )
    n_slices = -(-n_fits // size)
    padding = n_slices * size - n_fits

    def sliced(array):
        padded = jnp.concatenate([array, jnp.repeat(array[-1:], padding, axis=0)])
        return padded.reshape(n_slices, size, *array.shape[1:])

    arguments = (RegressionGrams(*(sliced(g) for g in grams)), sliced(G_y0), sliced(G_u0))
    fits = jax.lax.map(
        lambda a: _fit_levenberg_marquardt(*a, horizon, max_steps, tolerance, row_weights, scan),
        arguments,
    )
    return IntermediateFit(*(f.reshape(n_slices * size, *f.shape[2:])[:n_fits] for f in fits))


def _fit_adam(grams, G_y0, G_u0, horizon, max_steps, tolerance, learning_rate):
    """One dataset: the paper's method, Adam on the per-sample multi-step loss."""
    optimizer = optax.adam(learning_rate)
    params = (G_y0, G_u0)
    loss_and_grad = jax.value_and_grad(lambda p: multi_step_loss(p[0], p[1], grams, horizon))

    def step(carry, _):
        params, state = carry
        _, grads = loss_and_grad(params)
        updates, state = optimizer.update(grads, state, params)
        return (optax.apply_updates(params, updates), state), None

    (params, _), _ = jax.lax.scan(step, (params, optimizer.init(params)), None, length=max_steps)
    gradient_norm = _gradient_norm(params[0], params[1], grams, horizon)
    steps = jnp.asarray(max_steps)
    return IntermediateFit(params[0], params[1], gradient_norm <= tolerance, steps, gradient_norm)


def intermediate_model(
    grams: RegressionGrams,
    G_y0: jax.Array,
    G_u0: jax.Array,
    horizon: int,
    method: IntermediateMethod = "levenberg-marquardt",
    max_steps: int | None = None,
    tolerance: float = GRADIENT_TOLERANCE,
    learning_rate: float = 1e-2,
    padded_horizon: int | None = None,
) -> IntermediateFit:
    """Fit the intermediate predictor I: the rolled-out class with the multi-step loss.

    Parameters
    ----------
    grams : RegressionGrams
        H-step Gram matrices, any leading batch shape.
    G_y0, G_u0 : jax.Array
        Initial single-step model (the book uses the SS estimate), same batch shape.
    horizon : int
        H.
    method : {"levenberg-marquardt", "adam"}
        Levenberg-Marquardt (default; converges to machine precision in a few steps) or
        Adam with a fixed step size, the paper's choice.
    max_steps : int, optional
        Iteration budget: at most this many LM attempts, or exactly this many Adam steps
        (default ``DEFAULT_STEPS[method]``).
    tolerance : float
        A fit is reported converged when the gradient norm of the per-sample multi-step
        loss is at most this.
    learning_rate : float
        Adam's step size (the paper's 1e-2).
    padded_horizon : int, optional
        Levenberg-Marquardt only: fit at the shapes of this horizon H' >= H, with the Gram
        matrices padded (:func:`pad_grams`) and the block rows beyond H weighted zero. The
        objective, and so the minimiser, is the same up to rounding; what changes is that one
        compilation serves every H <= H' (a sweep over H compiles once instead of per H).

    Returns
    -------
    IntermediateFit
    """
    if padded_horizon is None or padded_horizon == horizon:
        return _intermediate_model(
            grams, G_y0, G_u0, horizon, method, max_steps, tolerance, learning_rate
        )
    if method != "levenberg-marquardt":
        raise ValueError(f"padded_horizon needs method 'levenberg-marquardt', got {method!r}")
    max_steps = DEFAULT_STEPS[method] if max_steps is None else max_steps
    row_weights = jnp.asarray(np.arange(padded_horizon) < horizon, dtype=G_y0.dtype)
    padded = pad_grams(grams, horizon, padded_horizon, G_u0.shape[-1])
    return _intermediate_model_padded(
        padded, G_y0, G_u0, row_weights, padded_horizon, max_steps, tolerance
    )


def pad_grams(
    grams: RegressionGrams, horizon: int, padded_horizon: int, input_dim: int
) -> RegressionGrams:
    """The H-step Gram matrices embedded in those of a longer horizon H' (for padded fits).

    The H' - H extra input blocks of z get S_zz = count I (so least squares stays well posed)
    and no cross terms; the extra output rows of Y get zeros. Least squares on the padded
    Grams returns Ĝ^MS in its leading block and zeros elsewhere, and the rolled-out rows
    k <= H never touch the extra input columns, so with the rows k > H weighted zero the
    multi-step objective of :func:`intermediate_model` is unchanged.
    """
    if not horizon <= padded_horizon:
        raise ValueError(f"padded_horizon must be >= H = {horizon}, got {padded_horizon}")
    zz, Yz, YY, count = (np.asarray(g) for g in grams)
    d_Y = Yz.shape[-2] * padded_horizon // horizon
    d_z = zz.shape[-1] + (padded_horizon - horizon) * input_dim
    batch = zz.shape[:-2]
    padded_zz = np.zeros((*batch, d_z, d_z))
    padded_zz[..., : zz.shape[-1], : zz.shape[-1]] = zz
    extra = np.arange(zz.shape[-1], d_z)
    padded_zz[..., extra, extra] = count[..., None]
    padded_Yz = np.zeros((*batch, d_Y, d_z))
    padded_Yz[..., : Yz.shape[-2], : Yz.shape[-1]] = Yz
    padded_YY = np.zeros((*batch, d_Y, d_Y))
    padded_YY[..., : YY.shape[-2], : YY.shape[-1]] = YY
    return RegressionGrams(*(jnp.asarray(a) for a in (padded_zz, padded_Yz, padded_YY, count)))


@partial(jax.jit, static_argnames=("padded_horizon", "max_steps"))
def _intermediate_model_padded(
    grams, G_y0, G_u0, row_weights, padded_horizon, max_steps, tolerance
) -> IntermediateFit:
    """:func:`intermediate_model` on padded Grams: H enters only through ``row_weights``."""
    batch_shape = G_y0.shape[:-2]
    n_batch = len(batch_shape)
    flat_grams = RegressionGrams(*(_flatten_batch(g, n_batch) for g in grams))
    flat_G_y0, flat_G_u0 = _flatten_batch(G_y0, n_batch), _flatten_batch(G_u0, n_batch)
    fit = _fit_in_slices(
        flat_grams, flat_G_y0, flat_G_u0, padded_horizon, max_steps, tolerance, row_weights
    )
    return IntermediateFit(*(f.reshape(*batch_shape, *f.shape[1:]) for f in fit))


@partial(jax.jit, static_argnames=("horizon", "method", "max_steps"))
def _intermediate_model(
    grams, G_y0, G_u0, horizon, method, max_steps, tolerance, learning_rate
) -> IntermediateFit:
    """:func:`intermediate_model` without padding (one compilation per H and shape)."""
    batch_shape = G_y0.shape[:-2]
    n_batch = len(batch_shape)
    flat_grams = RegressionGrams(*(_flatten_batch(g, n_batch) for g in grams))
    flat_G_y0, flat_G_u0 = _flatten_batch(G_y0, n_batch), _flatten_batch(G_u0, n_batch)
    if method not in DEFAULT_STEPS:
        raise ValueError(f"method must be 'levenberg-marquardt' or 'adam', got {method!r}")
    max_steps = DEFAULT_STEPS[method] if max_steps is None else max_steps
    if method == "levenberg-marquardt":
        fit = _fit_in_slices(flat_grams, flat_G_y0, flat_G_u0, horizon, max_steps, tolerance)
    else:
        fit_one = lambda g, gy, gu: _fit_adam(  # noqa: E731
            g, gy, gu, horizon, max_steps, tolerance, learning_rate
        )
        fit = jax.vmap(fit_one)(flat_grams, flat_G_y0, flat_G_u0)
    return IntermediateFit(*(f.reshape(*batch_shape, *f.shape[1:]) for f in fit))


@partial(jax.jit, static_argnames="horizon")
def intermediate_predictor(fit: IntermediateFit, horizon: int) -> jax.Array:
    """Ĝ^I = G(Ĝ^I_y, Ĝ^I_u) from a fitted intermediate model."""
    return _batched_rollout(fit.G_y, fit.G_u, horizon)
