"""Levenberg-Marquardt for the intermediate predictor's problem, batched over many fits.

Fitting I means minimising f(theta) = tr((G(G_y, G_u) - T) S (G(G_y, G_u) - T)^T) over a
single-step model theta = (G_y, G_u), with T = Ĝ^MS and S = S_zz / n (the multi-step loss up
to a constant, see :mod:`msbook.estimators`). This module solves that problem for a whole
batch of (T, S) at once: damped Newton steps with the exact Hessian (forward-over-reverse
autodiff), one ``lax.while_loop`` for small batches, a gathered tail for large ones, and
slices of bounded memory for very large ones. It knows nothing of data or Gram matrices.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from msbook.rollout import rollout_predictor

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


def weighted_rollout_distance(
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


def _minimise_batch(
    target, second_moment, G_y0, G_u0, horizon, max_steps, tolerance, row_weights, scan
) -> RolloutFit:
    """A batch of problems: Levenberg-Marquardt-damped Newton steps on f(theta).

    f(theta) = tr((G(theta) - T) S (G(theta) - T)^T) with T = ``target`` and S =
    ``second_moment`` (for I: Ĝ^MS and S_zz / n, so f is the multi-step loss up to a
    constant). Each step solves (nabla^2 f + lambda abs(diag nabla^2 f)) delta = -nabla f,
    accepts it if f decreases and adapts lambda. The exact Hessian (not only its
    Gauss-Newton part) is used because the residual G(theta) - Ĝ^MS does not vanish at the
    optimum, where plain Gauss-Newton converges only linearly. A dataset stops once its
    gradient norm is at most ``tolerance``, after ``MAX_REJECTIONS_IN_A_ROW`` rejected steps in
    a row, or after ``max_steps`` attempts; ``steps`` counts accepted steps.

    Under ``vmap`` a loop runs until its slowest member stops, and a few datasets need many
    more steps than the rest. So a batch larger than ``SINGLE_LOOP_UP_TO`` steps together
    only while more than ``TAIL_FRACTION`` of it is running; the datasets still running are
    then gathered (that many at a time) and iterated to the end on their own.

    ``row_weights`` (shape (H,), padded fits) and ``scan``: see :func:`weighted_rollout_distance`.
    """
    n_datasets, d_y, d_u = G_u0.shape
    n_y = d_y * d_y

    def objective(theta, target, second_moment):
        G_y, G_u = theta[:n_y].reshape(d_y, d_y), theta[n_y:].reshape(d_y, d_u)
        return weighted_rollout_distance(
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
        return _fit_result(state, n_datasets, d_y, d_u)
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
    return _fit_result(state, n_datasets, d_y, d_u)


class RolloutFit(NamedTuple):
    """Result of :func:`minimise_rollout_distance`, one entry per problem of the batch.

    Attributes
    ----------
    G_y, G_u : jax.Array
        The minimising single-step model, shapes (n, d_y, d_y) and (n, d_y, d_u).
    gradient_norm : jax.Array
        ||grad f|| at the returned point.
    steps : jax.Array
        Accepted Levenberg-Marquardt steps.
    """

    G_y: jax.Array
    G_u: jax.Array
    gradient_norm: jax.Array
    steps: jax.Array


def _fit_result(state, n_datasets, d_y, d_u) -> RolloutFit:
    """The fitted models from the final Levenberg-Marquardt state."""
    n_y = d_y * d_y
    G_y = state.theta[:, :n_y].reshape(n_datasets, d_y, d_y)
    G_u = state.theta[:, n_y:].reshape(n_datasets, d_y, d_u)
    return RolloutFit(G_y, G_u, jnp.linalg.norm(state.gradient, axis=-1), state.accepted)


FIT_WORKING_SET = 2e8
"""Bytes of the largest per-step temporaries (Hessian directions times the H-step matrix) that
one slice of a batch may use; larger batches are fitted slice after
slice (``lax.map``), which keeps them in cache and their memory bounded (a 50,000-fit batch at
H = 20 ran 6 times slower per fit than a 10,000-fit one)."""


def minimise_rollout_distance(
    target: jax.Array,
    second_moment: jax.Array,
    G_y0: jax.Array,
    G_u0: jax.Array,
    horizon: int,
    max_steps: int,
    tolerance: float,
    row_weights: jax.Array | None = None,
) -> RolloutFit:
    """Minimise tr((G(G_y, G_u) - T) S (G(G_y, G_u) - T)^T) over (G_y, G_u), for a batch.

    Parameters
    ----------
    target, second_moment : jax.Array
        T, shape (n, H d_y, d_y + H d_u), and S, shape (n, d_y + H d_u, d_y + H d_u).
    G_y0, G_u0 : jax.Array
        Starting models, shapes (n, d_y, d_y) and (n, d_y, d_u).
    horizon : int
        H (static).
    max_steps : int
        At most this many attempted steps per problem.
    tolerance : float
        A problem stops once ||grad f|| <= this.
    row_weights : jax.Array, optional
        Shape (H,): weight of each block row (zero for the padded rows of a padded fit).

    Returns
    -------
    RolloutFit

    Batches larger than fit in ``FIT_WORKING_SET`` bytes are solved slice after slice.
    Traceable: call it inside ``jax.jit`` (``msbook.estimators.intermediate_model`` does).
    """
    n_fits, d_y, d_u = G_u0.shape
    scan = uses_scan(horizon, n_fits)
    n_params = d_y * d_y + d_y * d_u
    per_fit = 8 * n_params * target.shape[-2] * target.shape[-1]
    size = max(256, int(FIT_WORKING_SET // per_fit))
    solve = lambda t, m, gy, gu: _minimise_batch(  # noqa: E731
        t, m, gy, gu, horizon, max_steps, tolerance, row_weights, scan
    )
    if n_fits <= size:
        return solve(target, second_moment, G_y0, G_u0)
    n_slices = -(-n_fits // size)
    padding = n_slices * size - n_fits

    def sliced(array):
        padded = jnp.concatenate([array, jnp.repeat(array[-1:], padding, axis=0)])
        return padded.reshape(n_slices, size, *array.shape[1:])

    arguments = tuple(sliced(a) for a in (target, second_moment, G_y0, G_u0))
    fits = jax.lax.map(lambda a: solve(*a), arguments)
    return RolloutFit(*(f.reshape(n_slices * size, *f.shape[2:])[:n_fits] for f in fits))
