"""Levenberg-Marquardt for the intermediate predictor's problem, batched over many fits.

Fitting I means minimising f(theta) = tr((G(G_y, G_u) - T) S (G(G_y, G_u) - T)^T) over a
single-step model theta = (G_y, G_u), with T = Ĝ^MS and S = S_zz / n (the multi-step loss up
to a constant, see :mod:`msbook.estimators`). This module solves that problem for a whole
batch of (T, S) at once: damped Newton steps with the exact Hessian (closed form on
compressed blocks by default, forward-over-reverse autodiff as the baseline; both from
:mod:`msbook.rollout_distance`), one ``lax.while_loop`` for small batches, a gathered tail
for large ones, and slices of bounded size. It knows nothing of data or Gram matrices.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from msbook.rollout_distance import (
    Derivatives,
    autodiff_derivatives,
    compress,
    structured_derivatives,
    uses_scan,
    weighted_rollout_distance,
)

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


def _minimise_batch(
    target, second_moment, G_y0, G_u0, horizon, max_steps, tolerance, row_weights, derivatives, scan
) -> RolloutFit:
    """A batch of problems: Levenberg-Marquardt-damped Newton steps on f(theta).

    f(theta) = tr((G(theta) - T) S (G(theta) - T)^T) with T = ``target`` and S =
    ``second_moment`` (for I: Ĝ^MS and S_zz / n, so f is the multi-step loss up to a
    constant). Each step solves (nabla^2 f + lambda abs(diag nabla^2 f)) delta = -nabla f,
    evaluates f (explicitly, so to rounding level) at the candidate, accepts it if f
    decreases, adapts lambda, and differentiates at the kept point (deciding on the value
    alone keeps the acceptance out of the derivative code). The exact Hessian (not only its
    Gauss-Newton part) is used because the residual G(theta) - Ĝ^MS does not vanish at the
    optimum, where plain Gauss-Newton converges only linearly. A dataset stops once its
    gradient norm is at most ``tolerance``, after ``MAX_REJECTIONS_IN_A_ROW`` rejected steps in
    a row, or after ``max_steps`` attempts; ``steps`` counts accepted steps.

    Under ``vmap`` a loop runs until its slowest member stops, and a few datasets need many
    more steps than the rest. So a batch larger than ``SINGLE_LOOP_UP_TO`` steps together
    only while more than ``TAIL_FRACTION`` of it is running; the datasets still running are
    then gathered (that many at a time) and iterated to the end on their own.

    ``derivatives``: "structured" (closed form on compressed blocks,
    :func:`msbook.rollout_distance.structured_derivatives`) or "autodiff" (forward-over-reverse
    of the explicit f). ``row_weights`` and ``scan`` (autodiff only): see
    :func:`weighted_rollout_distance`.
    """
    n_datasets, d_y, d_u = G_u0.shape
    n_y = d_y * d_y
    weights = jnp.ones(horizon, target.dtype) if row_weights is None else row_weights

    def unpack(theta):
        return theta[:n_y].reshape(d_y, d_y), theta[n_y:].reshape(d_y, d_u)

    def value(theta, data):
        return weighted_rollout_distance(
            *unpack(theta), data[0], data[1], horizon, row_weights, scan=False
        )

    def differentiate(theta, data):
        if derivatives == "structured":
            return structured_derivatives(theta, data[2], d_y)
        objective = lambda t: weighted_rollout_distance(  # noqa: E731
            *unpack(t), data[0], data[1], horizon, row_weights, scan
        )
        return autodiff_derivatives(objective, theta)

    def start(theta, data):
        gradient, hessian = differentiate(theta, data)
        zero = jnp.zeros((), dtype=int)
        return _LevenbergMarquardtState(
            theta, value(theta, data), gradient, hessian, jnp.asarray(1e-3), zero, zero, zero
        )

    def running(state):
        return (
            (state.attempts < max_steps)
            & (jnp.linalg.norm(state.gradient, axis=-1) > tolerance)
            & (state.rejected_in_a_row < MAX_REJECTIONS_IN_A_ROW)
        )

    def step(state, data):
        hessian = state.hessian
        scaled = hessian + state.damping * jnp.diag(jnp.abs(jnp.diag(hessian)))
        candidate = state.theta - jnp.linalg.solve(scaled, state.gradient)
        candidate_value = value(candidate, data)
        # Near the optimum f changes by less than its rounding error; allow that slack so
        # Newton's quadratic convergence is not cut short by a rounding-level "increase".
        improved = candidate_value <= state.value + ROUNDING_SLACK * jnp.abs(state.value)
        keep = lambda new, old: jnp.where(improved, new, old)  # noqa: E731
        theta = keep(candidate, state.theta)
        gradient, hessian = differentiate(theta, data)
        return _LevenbergMarquardtState(
            theta=theta,
            value=keep(candidate_value, state.value),
            gradient=gradient,
            hessian=hessian,
            damping=jnp.clip(keep(state.damping / 5, state.damping * 4), 1e-12, 1e12),
            accepted=state.accepted + improved,
            attempts=state.attempts + 1,
            rejected_in_a_row=keep(0, state.rejected_in_a_row + 1),
        )

    batched_step = jax.vmap(step)

    def advance(state, data):
        """One step for the datasets still running; the others are left as they are."""
        active = running(state)
        stepped = batched_step(state, data)
        return jax.tree.map(
            lambda new, old: jnp.where(active.reshape(-1, *[1] * (new.ndim - 1)), new, old),
            stepped,
            state,
        )

    data = (target, second_moment)
    if derivatives == "structured":
        data += (jax.vmap(lambda t, s: compress(t, s, d_u, weights))(target, second_moment),)
    elif derivatives != "autodiff":
        raise ValueError(f"derivatives must be 'structured' or 'autodiff', got {derivatives!r}")
    theta0 = jnp.concatenate([G_y0.reshape(n_datasets, -1), G_u0.reshape(n_datasets, -1)], 1)
    state = jax.vmap(start)(theta0, data)
    if n_datasets <= SINGLE_LOOP_UP_TO:
        state = jax.lax.while_loop(lambda s: jnp.any(running(s)), lambda s: advance(s, data), state)
        return _fit_result(state, n_datasets, d_y, d_u)
    tail = max(MIN_TAIL, int(np.ceil(TAIL_FRACTION * n_datasets)))
    state = jax.lax.while_loop(
        lambda s: jnp.sum(running(s)) > tail, lambda s: advance(s, data), state
    )

    def finish_some(state):
        active = running(state)
        index = jnp.nonzero(active, size=tail, fill_value=n_datasets)[0]
        take = lambda a: a.at[index].get(mode="fill", fill_value=0)  # noqa: E731
        sub = jax.tree.map(take, state)
        sub_data = jax.tree.map(take, data)
        valid = index < n_datasets
        sub = sub._replace(attempts=jnp.where(valid, sub.attempts, max_steps))
        sub = jax.lax.while_loop(lambda s: jnp.any(running(s)), lambda s: advance(s, sub_data), sub)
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
one slice of a batch may use."""
FIT_SLICE = 1024
"""At most this many fits step together: larger batches are fitted slice after slice
(``lax.map``), which keeps each slice's state in cache and memory bounded at every H. Fig. 4's
50,000 fits at H = 20 ran at 960 fits/s in slices of 16,384, 1,800 in slices of 4,096 and
3,000 in slices of 1,024 (512: the same); Fig. 1's at H = 5 at 31k, 41k and 31k fits/s in
slices of 512, 1,024 and 4,096 (structured fit, this 2-core machine)."""


def slice_size(n_fits: int, horizon: int, d_y: int, d_u: int) -> int:
    """Fits per slice: at most ``FIT_SLICE`` and within ``FIT_WORKING_SET`` bytes."""
    n_params = d_y * d_y + d_y * d_u
    per_fit = 8 * n_params * horizon * d_y * (d_y + horizon * d_u)
    return min(n_fits, FIT_SLICE, max(256, int(FIT_WORKING_SET // per_fit)))


def minimise_rollout_distance(
    target: jax.Array,
    second_moment: jax.Array,
    G_y0: jax.Array,
    G_u0: jax.Array,
    horizon: int,
    max_steps: int,
    tolerance: float,
    row_weights: jax.Array | None = None,
    derivatives: Derivatives = "structured",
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
    derivatives : {"structured", "autodiff"}
        Closed-form derivatives on compressed blocks (default) or forward-over-reverse
        autodiff of the explicit f (the baseline); the same steps up to rounding.

    Returns
    -------
    RolloutFit

    Batches are solved in slices of at most :func:`slice_size` fits.
    Traceable: call it inside ``jax.jit`` (``msbook.estimators.intermediate_model`` does).
    """
    n_fits, d_y, d_u = G_u0.shape
    scan = uses_scan(horizon, n_fits)
    size = slice_size(n_fits, horizon, d_y, d_u)
    solve = lambda t, m, gy, gu: _minimise_batch(  # noqa: E731
        t, m, gy, gu, horizon, max_steps, tolerance, row_weights, derivatives, scan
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
