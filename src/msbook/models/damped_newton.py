"""Levenberg-Marquardt-damped Newton steps: the one solver of the intermediate predictor I.

Both the population limit of I (:mod:`msbook.theory.limits`, NumPy, a few starts) and its
finite-sample fits (:mod:`msbook.fit.levenberg_marquardt`, JAX under ``jit`` and ``vmap``,
thousands of fits) minimise f(theta) over a single-step model theta = (G_y, G_u) by the
iteration of this module. Each step solves

    (nabla^2 f + lambda abs(diag nabla^2 f)) delta = -nabla f,

with the exact Hessian (not only its Gauss-Newton part: the residual G(theta) - G^MS does not
vanish at the optimum, where Gauss-Newton converges only linearly), evaluates f at the
candidate, accepts it when f does not increase beyond rounding (``ROUNDING_SLACK``), divides
lambda by ``DAMPING_DECREASE`` after an accepted step and multiplies it by
``DAMPING_INCREASE`` after a rejected one, and differentiates at the point it keeps. A problem
stops once its stopping norm (||nabla f||, or a scale-free version of it) is at most the
tolerance, after ``MAX_REJECTIONS_IN_A_ROW`` rejected steps in a row, or after its budget of
attempts; whether it converged is whether the norm met the tolerance.

The functions of a step (:func:`propose`, :func:`accepts`, :func:`advance`, :func:`running`)
take the array module ``xp`` (numpy or jax.numpy) and any leading batch axes, as
:mod:`msbook.models.rollout` does, so that one rule serves both: :func:`minimise` is the NumPy
loop over a batch (the closed forms compile nothing), and the fits' pool of slots
(:func:`msbook.fit.levenberg_marquardt.minimise_rollout_distance`) calls the same functions
with jax.numpy inside ``jax.lax.while_loop``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "DAMPING_BOUNDS",
    "DAMPING_DECREASE",
    "DAMPING_INCREASE",
    "DampedNewtonState",
    "Evaluate",
    "INITIAL_DAMPING",
    "MAX_REJECTIONS_IN_A_ROW",
    "Minimum",
    "ROUNDING_SLACK",
    "StoppingNorm",
    "accepts",
    "advance",
    "minimise",
    "minimise_sum_of_squares",
    "propose",
    "running",
    "start",
]

ROUNDING_SLACK = 1e-13
"""Relative increase of f that a step may make and still count: near the optimum f changes by
less than its rounding error, and Newton's quadratic convergence is not cut short by a
rounding-level "increase"."""
MAX_REJECTIONS_IN_A_ROW = 20
"""A problem stops after this many rejected steps in a row (damping grown 4^20-fold), so one
stalled fit cannot hold a pool for the whole budget. The damping is relative to the Hessian's
diagonal, so where the curvature is tiny it takes many rejections to shorten the step enough:
Fig. 2's dataset 1263 at N = 20 starts at gradient -2.7 and curvature 7e-4 (a Newton step of
3,900) and needs 20 (``tests/test_levenberg_marquardt.py``)."""
INITIAL_DAMPING = 1e-3
"""lambda of a problem's first step (relative to the Hessian's diagonal)."""
DAMPING_DECREASE = 5
"""After an accepted step lambda is divided by this: towards the Newton step, which converges
quadratically near the optimum."""
DAMPING_INCREASE = 4
"""After a rejected step lambda is multiplied by this: towards a short, scaled gradient step.
An accepted step followed by a rejected one leaves lambda at 4/5 of what it was, so a problem
that alternates drifts towards the Newton step."""
DAMPING_BOUNDS = (1e-12, 1e12)
"""lambda stays within these: below 1e-12 the damping is under the rounding of the Hessian's
diagonal, above 1e12 the step is zero to rounding (the problem is then stalled, and
``MAX_REJECTIONS_IN_A_ROW`` ends it)."""


class DampedNewtonState(NamedTuple):
    """Per-problem state of the iteration (any leading batch axes).

    Each parameter is a field of the same name.

    Parameters
    ----------
    theta : array, shape (..., p)
        The point kept.
    value : array, shape (...)
        f(theta).
    gradient, hessian : array, shapes (..., p) and (..., p, p)
        nabla f and nabla^2 f at theta.
    damping : array, shape (...)
        lambda of the next step.
    accepted, attempts, rejected_in_a_row : array of int, shape (...)
        Accepted steps, attempted steps, and rejected steps since the last accepted one.
    stopping_norm : array, shape (...)
        The norm the stopping rule reads at theta.
    """

    theta: Any
    value: Any
    gradient: Any
    hessian: Any
    damping: Any
    accepted: Any
    attempts: Any
    rejected_in_a_row: Any
    stopping_norm: Any


def start(theta, value, gradient, hessian, stopping_norm, xp=np) -> DampedNewtonState:
    """The state of problems about to take their first step from ``theta``.

    Parameters
    ----------
    theta, value, gradient, hessian : array
        theta_0, f, nabla f and nabla^2 f there, shapes (..., p), (...), (..., p), (..., p, p).
    stopping_norm : array, shape (...)
        The norm the stopping rule reads at theta_0.
    xp : module
        numpy or jax.numpy.

    Returns
    -------
    DampedNewtonState
        Damping ``INITIAL_DAMPING``, no steps yet.
    """

    def zero():  # one array per counter: the NumPy loop updates them in place
        return xp.zeros(xp.shape(value), dtype=int)

    return DampedNewtonState(
        theta=theta,
        value=value,
        gradient=gradient,
        hessian=hessian,
        damping=xp.full(xp.shape(value), INITIAL_DAMPING, dtype=xp.result_type(value)),
        accepted=zero(),
        attempts=zero(),
        rejected_in_a_row=zero(),
        stopping_norm=stopping_norm,
    )


def _solve(matrix, vector, xp):
    """matrix^{-1} vector over the batch.

    With NumPy, NaN for an exactly singular matrix (JAX gives a non-finite solution): the
    candidate is then rejected.
    """
    if xp is not np:
        return xp.linalg.solve(matrix, vector[..., None])[..., 0]
    try:
        return np.linalg.solve(matrix, vector[..., None])[..., 0]
    except np.linalg.LinAlgError:
        solution = np.full(np.shape(vector), np.nan)
        for index in np.ndindex(np.shape(vector)[:-1]):
            try:
                solution[index] = np.linalg.solve(matrix[index], vector[index])
            except np.linalg.LinAlgError:
                pass
        return solution


def propose(state: DampedNewtonState, xp=np):
    """The candidate theta - (nabla^2 f + lambda abs(diag nabla^2 f))^{-1} nabla f.

    Parameters
    ----------
    state : DampedNewtonState
        The current state.
    xp : module
        numpy or jax.numpy.

    Returns
    -------
    array, shape (..., p)
        The damped Newton candidate.
    """
    hessian = state.hessian
    p = hessian.shape[-1]
    diagonal = xp.abs(xp.diagonal(hessian, axis1=-2, axis2=-1))
    damping = xp.where(
        xp.eye(p, dtype=bool), state.damping[..., None, None] * diagonal[..., None, :], 0.0
    )
    return state.theta - _solve(hessian + damping, state.gradient, xp)


def accepts(state: DampedNewtonState, candidate_value, xp=np):
    """Whether f at the candidate is at most f(theta) plus its rounding (``ROUNDING_SLACK``).

    Parameters
    ----------
    state : DampedNewtonState
        The current state.
    candidate_value : array, shape (...)
        f at the candidate (non-finite: rejected).
    xp : module
        numpy or jax.numpy.

    Returns
    -------
    array of bool, shape (...)
        True where the candidate is kept.
    """
    return candidate_value <= state.value + ROUNDING_SLACK * xp.abs(state.value)


def _select(mask, new, old, xp):
    """``new`` where ``mask``, else ``old``; the mask broadcast over the trailing axes."""
    mask = xp.reshape(mask, xp.shape(mask) + (1,) * (xp.ndim(new) - xp.ndim(mask)))
    return xp.where(mask, new, old)


def advance(
    state: DampedNewtonState,
    improved,
    candidate,
    candidate_value,
    gradient,
    hessian,
    stopping_norm,
    xp=np,
) -> DampedNewtonState:
    """The state after one step: the candidate kept where ``improved``, lambda adapted.

    Parameters
    ----------
    state : DampedNewtonState
        The state the step started from.
    improved : array of bool, shape (...)
        Whether the candidate is kept (:func:`accepts`).
    candidate, candidate_value : array
        The candidate and f there.
    gradient, hessian, stopping_norm : array
        nabla f, nabla^2 f and the stopping norm at the point kept (the candidate where
        ``improved``, else theta).
    xp : module
        numpy or jax.numpy.

    Returns
    -------
    DampedNewtonState
        One more attempt; where ``improved`` the candidate, lambda / ``DAMPING_DECREASE`` and
        no rejections in a row, elsewhere theta, lambda * ``DAMPING_INCREASE`` and one more
        rejection (lambda within ``DAMPING_BOUNDS``).
    """

    def keep(new, old):
        return _select(improved, new, old, xp)

    damping = xp.clip(
        keep(state.damping / DAMPING_DECREASE, state.damping * DAMPING_INCREASE), *DAMPING_BOUNDS
    )
    return DampedNewtonState(
        theta=keep(candidate, state.theta),
        value=keep(candidate_value, state.value),
        gradient=gradient,
        hessian=hessian,
        damping=damping,
        accepted=state.accepted + improved,
        attempts=state.attempts + 1,
        rejected_in_a_row=keep(0, state.rejected_in_a_row + 1),
        stopping_norm=stopping_norm,
    )


def running(state: DampedNewtonState, max_steps: int, tolerance: float):
    """Whether each problem goes on: attempts left, stopping norm above tolerance, not stalled.

    Parameters
    ----------
    state : DampedNewtonState
        The current state.
    max_steps : int
        The budget of attempted steps.
    tolerance : float
        The stopping norm at which a problem has converged.

    Returns
    -------
    array of bool, shape (...)
        A non-finite stopping norm stops a problem (unconverged).
    """
    return (
        (state.attempts < max_steps)
        & (state.stopping_norm > tolerance)
        & (state.rejected_in_a_row < MAX_REJECTIONS_IN_A_ROW)
    )


class Minimum(NamedTuple):
    """Result of :func:`minimise`, one entry per problem of the batch.

    Each parameter is a field of the same name.

    Parameters
    ----------
    theta : numpy.ndarray, shape (S, p)
        The end points.
    value : numpy.ndarray, shape (S,)
        f there.
    gradient : numpy.ndarray, shape (S, p)
        nabla f there.
    stopping_norm : numpy.ndarray, shape (S,)
        What the stopping rule read there.
    converged : numpy.ndarray of bool, shape (S,)
        Whether the stopping norm is at most the tolerance.
    steps : numpy.ndarray of int, shape (S,)
        Accepted steps.
    """

    theta: np.ndarray
    value: np.ndarray
    gradient: np.ndarray
    stopping_norm: np.ndarray
    converged: np.ndarray
    steps: np.ndarray


Evaluate = Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]
"""The ``evaluate`` of :func:`minimise`: ``(thetas, *data)`` -> (f, nabla f, nabla^2 f)."""
StoppingNorm = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""The ``stopping_norm`` of :func:`minimise`: (nabla f (S, p), f (S,)) -> the norms (S,)."""


def _gradient_norm(gradient: np.ndarray, value: np.ndarray) -> np.ndarray:
    """||nabla f||, the default stopping norm of :func:`minimise` (``value`` unused)."""
    return np.linalg.norm(gradient, axis=-1)


def minimise(
    evaluate: Evaluate,
    thetas: np.ndarray,
    max_steps: int,
    tolerance: float,
    stopping_norm: StoppingNorm = _gradient_norm,
    data: tuple[np.ndarray, ...] = (),
) -> Minimum:
    """Minimise f from every start of a batch at once (NumPy): the steps of this module.

    Each problem steps on its own (its own lambda, its own stop); only the problems still
    running are evaluated, once per step, at their candidates (f and its derivatives in one
    call: the derivatives are kept where the candidate is accepted, as the rule
    differentiates at the point it keeps).

    Parameters
    ----------
    evaluate : callable
        ``(thetas, *data)`` -> (f, nabla f, nabla^2 f): thetas of shape (S, p), the results of
        shapes (S,), (S, p) and (S, p, p); f non-finite where it is not defined. nabla^2 f
        may stand for an approximation of the Hessian (Gauss-Newton's J^T J in
        :func:`minimise_sum_of_squares`).
    thetas : numpy.ndarray, shape (S, p)
        The starts.
    max_steps : int
        Attempted steps per problem, at most.
    tolerance : float
        A problem stops (converged) once its stopping norm is at most this; with 0 it runs to
        the rounding floor of f (``MAX_REJECTIONS_IN_A_ROW``) or to ``max_steps``.
    stopping_norm : callable
        (nabla f, f) -> the norm the stopping rule reads (default ||nabla f||).
    data : tuple of numpy.ndarray
        Each problem's own data (each array with a leading axis of S), passed to ``evaluate``
        for the problems it evaluates (default none: every problem has the same f).

    Returns
    -------
    Minimum
        Each problem's end point, f, nabla f and stopping norm there, whether it converged
        and its accepted steps.
    """
    thetas = np.array(thetas, dtype=float)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        values, gradient, hessian = (np.asarray(a, dtype=float) for a in evaluate(thetas, *data))
        state = start(thetas, values, gradient, hessian, stopping_norm(gradient, values))
        active = running(state, max_steps, tolerance)
        while active.any():
            moving = np.flatnonzero(active)
            current = DampedNewtonState(*(np.asarray(field)[moving] for field in state))
            candidate = propose(current)
            candidate_value, gradient, hessian = evaluate(
                candidate, *(array[moving] for array in data)
            )
            improved = accepts(current, candidate_value)
            norm = stopping_norm(gradient, candidate_value)
            stepped = advance(
                current,
                improved,
                candidate,
                candidate_value,
                _select(improved, gradient, current.gradient, np),
                _select(improved, hessian, current.hessian, np),
                np.where(improved, norm, current.stopping_norm),
            )
            for field, new in zip(state, stepped, strict=True):
                field[moving] = new
            active[moving] = running(stepped, max_steps, tolerance)
    return Minimum(
        theta=state.theta,
        value=state.value,
        gradient=state.gradient,
        stopping_norm=state.stopping_norm,
        converged=state.stopping_norm <= tolerance,
        steps=state.accepted,
    )


def minimise_sum_of_squares(
    residuals: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    thetas: np.ndarray,
    max_steps: int = 200,
    tolerance: float = 0.0,
) -> Minimum:
    """:func:`minimise` of f = ||r(theta)||^2 / 2 with the Gauss-Newton Hessian J^T J.

    The classic Levenberg-Marquardt method for a nonlinear least-squares problem given its
    residuals and their Jacobian (nabla f = J^T r).

    Parameters
    ----------
    residuals : callable
        thetas (S, p) -> (r, J): residuals (S, m) and their Jacobians (S, m, p).
    thetas : numpy.ndarray, shape (S, p)
        The starts.
    max_steps : int
        Attempted steps per problem, at most.
    tolerance : float
        On ||J^T r|| (default 0: to the rounding floor of f).

    Returns
    -------
    Minimum
        ``value`` is ||r||^2 / 2 at the end points.
    """

    def evaluate(thetas):
        r, J = residuals(thetas)
        gradient, hessian = np.einsum("smp,sm->sp", J, r), np.einsum("smp,smq->spq", J, J)
        return 0.5 * np.sum(r**2, axis=1), gradient, hessian

    return minimise(evaluate, thetas, max_steps, tolerance)
