"""Levenberg-Marquardt for the intermediate predictor's problem, batched over many fits.

Fitting I means minimising f(theta) = tr((G(G_y, G_u) - T) S (G(G_y, G_u) - T)^T) over a single-step
model theta = (G_y, G_u), with T = Ĝ^MS and S = S_zz / n (the multi-step loss up to a constant, see
:mod:`msbook.fit.estimators`). This module solves that problem for a whole batch of (T, S) at once,
in JAX: the damped Newton steps of :mod:`msbook.models.damped_newton` (the population limits'
solver too), with the exact Hessian (closed form on compressed blocks by default,
forward-over-reverse autodiff as the baseline; both from :mod:`msbook.fit.intermediate_objective`),
worked through by a pool of a bounded number of slots that refill from a queue as their fits stop.
It knows nothing of data or Gram matrices. The step's constants (``INITIAL_DAMPING``,
``DAMPING_DECREASE``, ``DAMPING_INCREASE``, ``DAMPING_BOUNDS``, ``ROUNDING_SLACK``,
``MAX_REJECTIONS_IN_A_ROW``) are :mod:`msbook.models.damped_newton`'s, importable from here too.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from msbook.fit.intermediate_objective import (
    Derivatives,
    RolloutBlocks,
    autodiff_derivatives,
    compress,
    structured_derivatives,
    uses_scan,
    weighted_rollout_distance,
)
from msbook.models import damped_newton
from msbook.models.damped_newton import DAMPING_BOUNDS as DAMPING_BOUNDS
from msbook.models.damped_newton import DAMPING_DECREASE as DAMPING_DECREASE
from msbook.models.damped_newton import DAMPING_INCREASE as DAMPING_INCREASE
from msbook.models.damped_newton import INITIAL_DAMPING as INITIAL_DAMPING
from msbook.models.damped_newton import MAX_REJECTIONS_IN_A_ROW as MAX_REJECTIONS_IN_A_ROW
from msbook.models.damped_newton import ROUNDING_SLACK as ROUNDING_SLACK
from msbook.models.damped_newton import DampedNewtonState

__all__ = [
    "DAMPING_BOUNDS",
    "DAMPING_DECREASE",
    "DAMPING_INCREASE",
    "FIT_QUEUE_BYTES",
    "FIT_SLOTS",
    "FIT_WORKING_SET",
    "INITIAL_DAMPING",
    "MAX_REJECTIONS_IN_A_ROW",
    "ROUNDING_SLACK",
    "RolloutFit",
    "minimise_rollout_distance",
    "pool_slots",
    "queue_size",
    "scaled_gradient_norm",
    "step_bytes",
]


class _Pool(NamedTuple):
    """Slots stepping together, each holding one fit of the queue, and the finished results.

    ``fit[s]`` is the queue index of the fit in slot s (n_fits: empty); ``fresh[s]``: that fit
    starts at the next step. ``next_fit``: the first fit not yet started.
    """

    state: DampedNewtonState
    fit: jax.Array
    fresh: jax.Array
    next_fit: jax.Array
    theta: jax.Array
    gradient_norm: jax.Array
    scaled_gradient_norm: jax.Array
    steps: jax.Array


class _SolverSettings(NamedTuple):
    """What fixes one batch's solve, all static under ``jax.jit``.

    ``tolerance``: on ||grad f||, or with ``scale_free`` on :func:`scaled_gradient_norm`;
    ``derivatives``: "structured" (closed form on compressed blocks,
    :func:`msbook.fit.intermediate_objective.structured_derivatives`) or "autodiff"
    (forward-over-reverse of the explicit f); ``scan`` (autodiff only): see
    :func:`weighted_rollout_distance`; ``slots``: the fits that step together.
    """

    horizon: int
    max_steps: int
    tolerance: float
    derivatives: str
    scan: bool
    slots: int
    d_y: int
    d_u: int
    scale_free: bool

    @property
    def n_params(self) -> int:
        """The entries of theta = (G_y, G_u): d_y^2 + d_y d_u."""
        return self.d_y * self.d_y + self.d_y * self.d_u

    def unpack(self, theta: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(G_y, G_u) of theta."""
        n_y = self.d_y * self.d_y
        return theta[:n_y].reshape(self.d_y, self.d_y), theta[n_y:].reshape(self.d_y, self.d_u)


def _gradient_scales(second_moment: jax.Array, d_y: int, d_u: int) -> jax.Array:
    """Per-entry weights w of theta's gradient that make its norm free of the data's units.

    With s_y = tr(S_yy) / d_y and s_u = tr(S_uu) / d_u the mean second moments of an output
    y_t and an input u_t (the y block and the first u block of S = S_zz / n), the weights are
    1 / s_y on the entries of G_y and 1 / sqrt(s_y s_u) on those of G_u. Scaling the outputs
    by a and the inputs by b leaves G_y and G_u / (a / b) at the minimiser, scales f by a^2,
    the G_y gradient by a^2 and the G_u gradient by a b: the weighted gradient is unchanged.
    On data of unit second moment (s_y = s_u = 1) every weight is 1.

    Parameters
    ----------
    second_moment : jax.Array
        S, shape (..., d_y + H d_u, d_y + H d_u), z_t = [y_t; u_t; ...; u_{t+H-1}].
    d_y, d_u : int
        The output and input dimensions.

    Returns
    -------
    jax.Array, shape (..., d_y^2 + d_y d_u)
        The weights, in the order of theta = (vec G_y, vec G_u).
    """
    s_y = jnp.trace(second_moment[..., :d_y, :d_y], axis1=-2, axis2=-1) / d_y
    weights = [jnp.broadcast_to((1 / s_y)[..., None], (*s_y.shape, d_y * d_y))]
    if d_u:
        inputs = second_moment[..., d_y : d_y + d_u, d_y : d_y + d_u]
        s_u = jnp.trace(inputs, axis1=-2, axis2=-1) / d_u
        weights.append(
            jnp.broadcast_to((1 / jnp.sqrt(s_y * s_u))[..., None], (*s_y.shape, d_y * d_u))
        )
    return jnp.concatenate(weights, axis=-1)


def scaled_gradient_norm(
    gradient: jax.Array, second_moment: jax.Array, d_y: int, d_u: int
) -> jax.Array:
    """||w * grad f||, with per-entry weights w: the norm the convergence test reads.

    With s_y = tr(S_yy) / d_y and s_u = tr(S_uu) / d_u the mean second moments of an output
    y_t and an input u_t (the y block and the first u block of S = S_zz / n), w is 1 / s_y on
    the entries of G_y and 1 / sqrt(s_y s_u) on those of G_u. It is ||grad f|| in the units
    of data of unit second moment, so a fit of y and one of c y stop at the same step and
    are flagged alike; on such data it is ||grad f||.

    Parameters
    ----------
    gradient : jax.Array
        grad f, shape (..., d_y^2 + d_y d_u).
    second_moment : jax.Array
        S, shape (..., d_y + H d_u, d_y + H d_u).
    d_y, d_u : int
        The output and input dimensions.

    Returns
    -------
    jax.Array, shape (...)
        ||w * grad f|| of each fit.
    """
    return jnp.linalg.norm(gradient * _gradient_scales(second_moment, d_y, d_u), axis=-1)


def _objective(settings: _SolverSettings, row_weights: jax.Array | None):
    """The functions theta, data -> f and theta, data -> (∇f, ∇²f) of one fit."""

    def value(theta, data):
        return weighted_rollout_distance(
            *settings.unpack(theta), data[0], data[1], settings.horizon, row_weights, scan=False
        )

    def differentiate(theta, data):
        if settings.derivatives == "structured":
            return structured_derivatives(theta, data[2], settings.d_y)
        objective = lambda t: weighted_rollout_distance(  # noqa: E731
            *settings.unpack(t), data[0], data[1], settings.horizon, row_weights, settings.scan
        )
        return autodiff_derivatives(objective, theta)

    return value, differentiate


def _stopping_norm(gradient, second_moment, settings: _SolverSettings) -> jax.Array:
    """The norm the stopping rule reads: ||grad f||, or (``scale_free``) the scaled norm."""
    if settings.scale_free:
        return scaled_gradient_norm(gradient, second_moment, settings.d_y, settings.d_u)
    return jnp.linalg.norm(gradient, axis=-1)


def _step(state, data, fresh, theta_start, value, differentiate, settings) -> DampedNewtonState:
    """One damped Newton step of one slot, or (``fresh``) the start of a new fit.

    A fresh slot's candidate is ``theta_start``, so that one evaluation of f and of its
    derivatives serves both (under ``vmap`` every slot evaluates once per step).
    """
    candidate = jnp.where(fresh, theta_start, damped_newton.propose(state, jnp))
    candidate_value = value(candidate, data)
    improved = fresh | damped_newton.accepts(state, candidate_value, jnp)
    theta = jnp.where(improved, candidate, state.theta)
    gradient, hessian = differentiate(theta, data)
    norm = _stopping_norm(gradient, data[1], settings)
    stepped = damped_newton.advance(
        state, improved, candidate, candidate_value, gradient, hessian, norm, jnp
    )
    started = damped_newton.start(theta, candidate_value, gradient, hessian, norm, jnp)
    return jax.tree.map(lambda new, carried: jnp.where(fresh, new, carried), started, stepped)


def _batch_data(target, second_moment, settings: _SolverSettings, row_weights):
    """Each fit's data: (T, S), and for structured derivatives its compressed blocks."""
    data: tuple[jax.Array, jax.Array] | tuple[jax.Array, jax.Array, RolloutBlocks]
    data = (target, second_moment)
    weights = jnp.ones(settings.horizon, target.dtype) if row_weights is None else row_weights
    if settings.derivatives == "structured":
        compressed = jax.vmap(lambda t, s: compress(t, s, settings.d_u, weights))
        data += (compressed(target, second_moment),)
    elif settings.derivatives != "autodiff":
        raise ValueError(
            f"derivatives must be 'structured' or 'autodiff', got {settings.derivatives!r}"
        )
    return data


def _initial_pool(settings: _SolverSettings, n_fits: int, dtype) -> _Pool:
    """Every slot empty and fresh, holding the first ``slots`` fits of the queue."""
    slots, n_params = settings.slots, settings.n_params
    empty = damped_newton.start(
        theta=jnp.zeros((slots, n_params), dtype),
        value=jnp.zeros(slots, dtype),
        gradient=jnp.zeros((slots, n_params), dtype),
        hessian=jnp.broadcast_to(jnp.eye(n_params, dtype=dtype), (slots, n_params, n_params)),
        stopping_norm=jnp.zeros(slots, dtype),
        xp=jnp,
    )
    return _Pool(
        state=empty,
        fit=jnp.arange(slots),
        fresh=jnp.ones(slots, dtype=bool),
        next_fit=jnp.asarray(slots),
        theta=jnp.zeros((n_fits, n_params), dtype),
        gradient_norm=jnp.zeros(n_fits, dtype),
        scaled_gradient_norm=jnp.zeros(n_fits, dtype),
        steps=jnp.zeros(n_fits, dtype=int),
    )


def _refill(pool: _Pool, state: DampedNewtonState, settings, n_fits: int) -> _Pool:
    """Store the fits that stopped in this step, and give their slots the next of the queue."""
    running = damped_newton.running(state, settings.max_steps, settings.tolerance)
    finished = (pool.fit < n_fits) & ~running
    stored = jnp.where(finished, pool.fit, n_fits)  # out of range: dropped
    refill = jnp.minimum(pool.next_fit + jnp.cumsum(finished) - 1, n_fits)
    fit = jnp.where(finished, refill, pool.fit)
    return _Pool(
        state=state,
        fit=fit,
        fresh=finished & (fit < n_fits),
        next_fit=pool.next_fit + jnp.sum(finished),
        theta=pool.theta.at[stored].set(state.theta, mode="drop"),
        gradient_norm=pool.gradient_norm.at[stored].set(
            jnp.linalg.norm(state.gradient, axis=-1), mode="drop"
        ),
        scaled_gradient_norm=pool.scaled_gradient_norm.at[stored].set(
            state.stopping_norm, mode="drop"
        ),
        steps=pool.steps.at[stored].set(state.accepted, mode="drop"),
    )


def _minimise_batch(
    target, second_moment, G_y0, G_u0, row_weights, settings: _SolverSettings
) -> RolloutFit:
    """A batch of problems: Levenberg-Marquardt-damped Newton steps on f(theta).

    f(theta) = tr((G(theta) - T) S (G(theta) - T)^T) with T = ``target`` and S =
    ``second_moment`` (for I: Ĝ^MS and S_zz / n, so f is the multi-step loss up to a
    constant). The steps are those of :mod:`msbook.models.damped_newton`: each solves
    (nabla^2 f + lambda abs(diag nabla^2 f)) delta = -nabla f, evaluates f (explicitly, so to
    rounding level) at the candidate, accepts it if f decreases, adapts lambda, and
    differentiates at the kept point (deciding on the value alone keeps the acceptance out of
    the derivative code). A fit stops once its gradient norm (``settings.scale_free``:
    :func:`scaled_gradient_norm`) is at most ``tolerance``, after ``MAX_REJECTIONS_IN_A_ROW``
    rejected steps in a row, or after ``max_steps`` attempts; ``steps`` counts accepted steps.

    Fits need different numbers of steps (at H = 5 from SS mostly 4, a few 11), and a vmapped
    loop runs until its slowest member stops. So the batch is a queue worked through by a
    *pool* of ``slots`` fits stepping together: a slot whose fit stops stores its result and
    takes the next fit of the queue, whose first step is its start (f and derivatives at
    theta_0). Every slot does useful work until the queue is empty; one loop body compiles.
    ``row_weights``: see :func:`weighted_rollout_distance`.
    """
    n_fits, d_y, d_u = G_u0.shape
    value, differentiate = _objective(settings, row_weights)

    def step(state, data, fresh, theta_start):
        return _step(state, data, fresh, theta_start, value, differentiate, settings)

    batched_step = jax.vmap(step)
    data = _batch_data(target, second_moment, settings, row_weights)
    theta0 = jnp.concatenate([G_y0.reshape(n_fits, -1), G_u0.reshape(n_fits, -1)], 1)

    def take(tree, index):
        return jax.tree.map(lambda a: a.at[index].get(mode="clip"), tree)

    def iterate(pool):
        state = batched_step(pool.state, take(data, pool.fit), pool.fresh, take(theta0, pool.fit))
        return _refill(pool, state, settings, n_fits)

    pool = _initial_pool(settings, n_fits, target.dtype)
    pool = jax.lax.while_loop(lambda p: jnp.any(p.fit < n_fits), iterate, pool)
    n_y = d_y * d_y
    return RolloutFit(
        pool.theta[:, :n_y].reshape(n_fits, d_y, d_y),
        pool.theta[:, n_y:].reshape(n_fits, d_y, d_u),
        pool.gradient_norm,
        pool.steps,
        pool.scaled_gradient_norm,
    )


class RolloutFit(NamedTuple):
    """Result of :func:`minimise_rollout_distance`, one entry per problem of the batch.

    Each parameter is a field of the same name.

    Parameters
    ----------
    G_y : jax.Array, shape (n, d_y, d_y)
        The output blocks of the minimising single-step models.
    G_u : jax.Array, shape (n, d_y, d_u)
        Their input blocks.
    gradient_norm : jax.Array, shape (n,)
        ||grad f|| at the returned point.
    steps : jax.Array of int, shape (n,)
        Accepted Levenberg-Marquardt steps.
    scaled_gradient_norm : jax.Array, shape (n,)
        What the stopping rule read at the returned point: :func:`scaled_gradient_norm` for a
        ``scale_free`` solve, else ||grad f|| again.
    """

    G_y: jax.Array
    G_u: jax.Array
    gradient_norm: jax.Array
    steps: jax.Array
    scaled_gradient_norm: jax.Array


FIT_WORKING_SET = 2e8
"""Bytes of the largest per-step temporaries (Hessian directions times the H-step matrix) that
the slots of a pool may use together."""
FIT_SLOTS = 1024
"""At most this many fits step together (the slots of a pool), which keeps the step's state in
cache and memory bounded at every H. On two cores a step of about a thousand fits is the
fastest batch size at H = 5 and at H = 20."""
FIT_QUEUE_BYTES = 4e8
"""Bytes of per-fit data (T, S and the compressed blocks) one pool's queue may hold; longer
batches are worked through queue after queue (``lax.map``). Each queue ends with a drain,
steps in which the last fits run while other slots are empty, so queues are long: Fig. 1's
50,250 fits of a chunk (H = 5) form one, Fig. 4's (H = 20) queues of about 18,000."""


def step_bytes(horizon: int, d_y: int, d_u: int) -> int:
    """Bytes of one fit's largest per-step temporaries: Hessian directions times G's size.

    Parameters
    ----------
    horizon : int
        H.
    d_y, d_u : int
        The output and input dimensions.

    Returns
    -------
    int
        8 p H d_y (d_y + H d_u), p = d_y^2 + d_y d_u the entries of theta (float64).
    """
    n_params = d_y * d_y + d_y * d_u
    return 8 * n_params * horizon * d_y * (d_y + horizon * d_u)


def pool_slots(n_fits: int, horizon: int, d_y: int, d_u: int) -> int:
    """Slots of a pool: at most ``FIT_SLOTS`` and within ``FIT_WORKING_SET`` bytes.

    Parameters
    ----------
    n_fits : int
        Fits of the queue.
    horizon : int
        H.
    d_y, d_u : int
        The output and input dimensions.

    Returns
    -------
    int
        min(n_fits, ``FIT_SLOTS``, max(256, ``FIT_WORKING_SET`` / :func:`step_bytes`)).
    """
    per_fit = step_bytes(horizon, d_y, d_u)
    return min(n_fits, FIT_SLOTS, max(256, int(FIT_WORKING_SET // per_fit)))


def queue_size(n_fits: int, horizon: int, d_y: int, d_u: int) -> int:
    """Fits per queue: all of them, or equal shares of them, each within ``FIT_QUEUE_BYTES``.

    A queue is never shorter than a pool's slots.

    Parameters
    ----------
    n_fits : int
        Fits of the batch.
    horizon : int
        H.
    d_y, d_u : int
        The output and input dimensions.

    Returns
    -------
    int
        Fits per queue: the fewest queues of equal length within ``FIT_QUEUE_BYTES`` (or of
        a pool's slots) that hold the batch, ceil(n_fits / n_queues) fits each.
    """
    d_z = d_y + horizon * d_u
    blocks = d_y * d_y * (horizon + 1) + horizon * d_u * (horizon * d_y + horizon * d_u + d_y)
    per_fit = 8 * (horizon * d_y * d_z + d_z * d_z + blocks)
    slots = pool_slots(n_fits, horizon, d_y, d_u)
    longest = max(slots, int(FIT_QUEUE_BYTES // per_fit))
    n_queues = -(-n_fits // longest)
    return -(-n_fits // n_queues)  # queues of equal length: padding below n_queues fits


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
    scale_free: bool = False,
) -> RolloutFit:
    """Minimise tr((G(G_y, G_u) - T) S (G(G_y, G_u) - T)^T) over (G_y, G_u), for a batch.

    At most :func:`pool_slots` fits step together, on queues of at most :func:`queue_size`.
    Traceable: call it inside ``jax.jit`` (``msbook.fit.estimators.intermediate_model`` does).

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
        A problem stops once ||grad f|| (``scale_free``: :func:`scaled_gradient_norm`) is at
        most this.
    row_weights : jax.Array, optional
        Shape (H,): weight of each block row (zero for the padded rows of a padded fit).
    derivatives : {"structured", "autodiff"}
        Closed-form derivatives on compressed blocks (default) or forward-over-reverse
        autodiff of the explicit f (the baseline); the same steps up to rounding.
    scale_free : bool
        Stop on :func:`scaled_gradient_norm` (||grad f|| in the units of data of unit second
        moment, read from S) rather than on ||grad f||: the rule of the I fit, under which a
        problem and the same problem with its outputs or inputs rescaled stop at the same step
        (static).

    Returns
    -------
    RolloutFit
        The end point of every problem, its gradient norms and its accepted steps.
    """
    n_fits, d_y, d_u = G_u0.shape
    scan = uses_scan(horizon, n_fits)
    size = queue_size(n_fits, horizon, d_y, d_u)
    slots = pool_slots(size, horizon, d_y, d_u)
    settings = _SolverSettings(
        horizon, max_steps, tolerance, derivatives, scan, slots, d_y, d_u, scale_free
    )
    solve = lambda t, m, gy, gu: _minimise_batch(t, m, gy, gu, row_weights, settings)  # noqa: E731
    if n_fits <= size:
        return solve(target, second_moment, G_y0, G_u0)
    n_queues = -(-n_fits // size)
    padding = n_queues * size - n_fits

    def queued(array):
        padded = jnp.concatenate([array, jnp.repeat(array[-1:], padding, axis=0)])
        return padded.reshape(n_queues, size, *array.shape[1:])

    arguments = tuple(queued(a) for a in (target, second_moment, G_y0, G_u0))
    fits = jax.lax.map(lambda a: solve(*a), arguments)
    return RolloutFit(*(f.reshape(n_queues * size, *f.shape[2:])[:n_fits] for f in fits))
