"""The three H-step estimators of Section II, computed from Gram matrices.

* SS, eq. (single-step LS): [Ĝ_y, Ĝ_u] = argmin sum_{t=1}^{N-1} ||y_{t+1} - G_y y_t - G_u u_t||^2,
  rolled out to Ĝ^SS = G(Ĝ_y, Ĝ_u).
* MS, eq. (multistep LS): Ĝ^MS = argmin_G sum_{t=1}^{N-H} ||Y_t - G z_t||^2 = S_Yz S_zz^{-1}.
* I, eq. (multistep LS) with S the rolled-out class: (Ĝ^I_y, Ĝ^I_u) minimises the multi-step
  loss over single-step models. Since

      sum_t ||Y_t - G z_t||^2 = ||(G - Ĝ^MS) S_zz^{1/2}||_F^2 + const,

  it is a small nonlinear least-squares problem in (G_y, G_u) whose data enter only through
  S_zz and Ĝ^MS. It is solved by Levenberg-Marquardt with the exact Hessian
  (:mod:`msbook.fit.levenberg_marquardt`), initialised at SS, or by the paper's Adam (optax,
  step 1e-2, initialised at SS). Both report whether they converged: whether the gradient, in
  the units of data of unit second moment, is within ``GRADIENT_TOLERANCE`` (the same verdict
  and the same fit for y as for 1000 y).

All functions accept any leading batch shape (datasets, grid of N) on the Gram arrays.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from msbook.fit.intermediate_objective import Derivatives
from msbook.fit.levenberg_marquardt import (
    minimise_rollout_distance,
    scaled_gradient_norm,
    step_bytes,
)
from msbook.models.compile_options import streaming_jit
from msbook.models.grams import RegressionGrams
from msbook.models.loss import loss_up_to_constant
from msbook.models.predictors import ESTIMATORS as ESTIMATORS  # importable from here too
from msbook.models.rollout import rollout_predictor

__all__ = [
    "DEFAULT_STEPS",
    "ESTIMATORS",
    "GRADIENT_TOLERANCE",
    "IntermediateFit",
    "IntermediateMethod",
    "fit_bytes",
    "intermediate_model",
    "intermediate_predictor",
    "least_squares",
    "multi_step_predictor",
    "pad_grams",
    "single_step_model",
    "single_step_predictor",
]

IntermediateMethod = Literal["levenberg-marquardt", "levenberg-marquardt-autodiff", "adam"]
_LEVENBERG_MARQUARDT: dict[str, Derivatives] = {
    "levenberg-marquardt": "structured",
    "levenberg-marquardt-autodiff": "autodiff",
}
"""The Levenberg-Marquardt methods and how each differentiates f (the same steps to rounding):
closed-form derivatives on compressed blocks (default), or autodiff, the baseline."""
GRADIENT_TOLERANCE = 1e-8
"""A fit of I counts as converged (and Levenberg-Marquardt stops) when the scaled gradient norm
sqrt(||grad_{G_y} f||^2 / s_y^2 + ||grad_{G_u} f||^2 / (s_y s_u)) <= this, f the per-sample
multi-step loss and s_y, s_u the mean per-sample second moments of an output and an input
(:func:`msbook.fit.levenberg_marquardt.scaled_gradient_norm`). It is ||grad f|| of the data
rescaled to unit second moments: free of the data's units, and ||grad f|| itself on unit-scale
data. An absolute test on ||grad f|| flags most fits of a series in its own units (an
electricity demand in MW: 631 to 662 of 706) unconverged, and none of the same series divided
by its standard deviation."""
DEFAULT_STEPS = {"levenberg-marquardt": 60, "levenberg-marquardt-autodiff": 60, "adam": 2000}
"""Iteration budgets. LM stops as soon as the gradient tolerance is met (usually a handful of
steps from SS; long horizons of ill-conditioned problems take tens); Adam with step 1e-2
always takes its full budget."""


class IntermediateFit(NamedTuple):
    """Result of fitting the intermediate predictor I.

    Each parameter is a field of the same name.

    Parameters
    ----------
    G_y, G_u : jax.Array
        The fitted single-step model, shapes (..., d_y, d_y) and (..., d_y, d_u).
    converged : jax.Array of bool
        Whether the scaled gradient norm is at most the tolerance (``GRADIENT_TOLERANCE``).
    steps : jax.Array of int
        Accepted Levenberg-Marquardt steps, or the number of Adam steps.
    gradient_norm : jax.Array
        ||grad_theta f(Ĝ_y, Ĝ_u)|| at the returned point, f the per-sample multi-step loss.
    scaled_gradient_norm : jax.Array
        The same gradient weighted by the data's scale
        (:func:`msbook.fit.levenberg_marquardt.scaled_gradient_norm`): what ``converged`` reads.
    """

    G_y: jax.Array
    G_u: jax.Array
    converged: jax.Array
    steps: jax.Array
    gradient_norm: jax.Array
    scaled_gradient_norm: jax.Array


def least_squares(grams: RegressionGrams) -> jax.Array:
    """The unconstrained least-squares coefficient S_Yz S_zz^{-1}, shape (..., d_Y, d_z).

    Parameters
    ----------
    grams : RegressionGrams
        Gram matrices with S_zz positive definite, any leading batch shape.

    Returns
    -------
    jax.Array, shape (..., d_Y, d_z)
        S_Yz S_zz^{-1}, by a Cholesky solve.
    """
    factor = jax.scipy.linalg.cho_factor(grams.zz, lower=True)
    solution = jax.scipy.linalg.cho_solve(factor, jnp.swapaxes(grams.Yz, -1, -2))
    return jnp.swapaxes(solution, -1, -2)


@jax.jit
def single_step_model(single_step_grams: RegressionGrams) -> tuple[jax.Array, jax.Array]:
    """(Ĝ_y, Ĝ_u) of eq. (single-step LS) from the H = 1 Gram matrices.

    Parameters
    ----------
    single_step_grams : RegressionGrams
        The H = 1 Gram matrices (z_t = [y_t; u_t], Y_t = y_{t+1}), any leading batch shape.

    Returns
    -------
    G_y : jax.Array, shape (..., d_y, d_y)
        Ĝ_y.
    G_u : jax.Array, shape (..., d_y, d_u)
        Ĝ_u.

    Examples
    --------
    On population Grams, SS of a fully observed system is (A, B):

    >>> import msbook as ms
    >>> system = ms.well_specified_system(0.5)
    >>> G_y, G_u = ms.single_step_model(ms.population_grams(system, 1))
    >>> bool(np.allclose(G_y, system.A)), bool(np.allclose(G_u, system.B))
    (True, True)

    On data, one fit per dataset and length:

    >>> data = ms.simulate(ms.scalar_system(0.5), ms.random_key(0), 2, 50)
    >>> grams = ms.regression_grams(data.outputs, data.inputs, 1, [25, 50])
    >>> G_y, G_u = ms.single_step_model(grams)
    >>> G_y.shape, G_u.shape
    ((2, 2, 1, 1), (2, 2, 1, 0))
    """
    coefficient = least_squares(single_step_grams)
    d_y = coefficient.shape[-2]
    return coefficient[..., :d_y], coefficient[..., d_y:]


@partial(jax.jit, static_argnames="horizon")
def single_step_predictor(single_step_grams: RegressionGrams, horizon: int) -> jax.Array:
    """Ĝ^SS = G(Ĝ_y, Ĝ_u), eq. (single-step rolled out G).

    Parameters
    ----------
    single_step_grams : RegressionGrams
        The H = 1 Gram matrices (z_t = [y_t; u_t], Y_t = y_{t+1}), any leading batch shape.
    horizon : int
        H, the steps of the rollout.

    Returns
    -------
    jax.Array, shape (..., H d_y, d_y + H d_u)
        Ĝ^SS.

    Examples
    --------
    On population Grams of x_{t+1} = 0.5 x_t + w_t, SS rolls out Ĝ_y = 0.5:

    >>> import msbook as ms
    >>> grams = ms.population_grams(ms.scalar_system(0.5), 1)
    >>> np.round(np.asarray(ms.single_step_predictor(grams, 3)), 6).tolist()
    [[0.5], [0.25], [0.125]]
    """
    G_y, G_u = single_step_model(single_step_grams)
    return _batched_rollout(G_y, G_u, horizon)


@jax.jit
def multi_step_predictor(grams: RegressionGrams) -> jax.Array:
    """Ĝ^MS = S_Yz S_zz^{-1}, eq. (multistep LS) with S unconstrained.

    Parameters
    ----------
    grams : RegressionGrams
        The H-step Gram matrices (z_t = [y_t; u_t; ...; u_{t+H-1}],
        Y_t = [y_{t+1}; ...; y_{t+H}]), any leading batch shape.

    Returns
    -------
    jax.Array, shape (..., H d_y, d_y + H d_u)
        Ĝ^MS.

    Examples
    --------
    On population Grams of a fully observed system, MS is G*:

    >>> import msbook as ms
    >>> grams = ms.population_grams(ms.scalar_system(0.5), 3)
    >>> np.round(np.asarray(ms.multi_step_predictor(grams)), 6).tolist()
    [[0.5], [0.25], [0.125]]

    Observed through noise, MS is not a rolled-out model: 0.601686 is not 0.748156^2.

    >>> grams = ms.population_grams(ms.misspecified_system(0.5), 2)
    >>> np.round(np.asarray(ms.multi_step_predictor(grams)), 6).tolist()
    [[0.748156], [0.601686]]
    """
    return least_squares(grams)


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


def _fitted_part(G_y: jax.Array, G_u: jax.Array, grams: RegressionGrams, horizon: int):
    """The multi-step loss less its constant: what Adam descends (no S_YY needed)."""
    return loss_up_to_constant(rollout_predictor(G_y, G_u, horizon), grams)


def _gradient_norms(G_y: jax.Array, G_u: jax.Array, grams: RegressionGrams, horizon: int):
    """||grad f|| and the scaled norm of the convergence test, at one dataset's (G_y, G_u)."""
    grad_y, grad_u = jax.grad(_fitted_part, argnums=(0, 1))(G_y, G_u, grams, horizon)
    gradient = jnp.concatenate([grad_y.ravel(), grad_u.ravel()])
    second_moment = jnp.asarray(grams.zz / grams.count)
    scaled = scaled_gradient_norm(gradient, second_moment, *G_u.shape)
    return jnp.linalg.norm(gradient), scaled


def _fit_levenberg_marquardt(
    grams, G_y0, G_u0, horizon, max_steps, tolerance, row_weights=None, method="levenberg-marquardt"
) -> IntermediateFit:
    """A flat batch: LM on f = tr((G - Ĝ^MS)(S_zz / n)(G - Ĝ^MS)^T), the loss up to a constant."""
    second_moment = grams.zz / grams.count[..., None, None]
    fit = minimise_rollout_distance(
        least_squares(grams),
        second_moment,
        G_y0,
        G_u0,
        horizon,
        max_steps,
        tolerance,
        row_weights,
        _LEVENBERG_MARQUARDT[method],
        scale_free=True,
    )
    # f is the per-sample multi-step loss up to a constant: the same gradient.
    converged = fit.scaled_gradient_norm <= tolerance
    return IntermediateFit(
        fit.G_y, fit.G_u, converged, fit.steps, fit.gradient_norm, fit.scaled_gradient_norm
    )


def _fit_adam(grams, G_y0, G_u0, horizon, max_steps, tolerance, learning_rate):
    """One dataset: the paper's method, Adam on the per-sample multi-step loss."""
    optimizer = optax.adam(learning_rate)
    params = (G_y0, G_u0)
    loss_and_grad = jax.value_and_grad(lambda p: _fitted_part(p[0], p[1], grams, horizon))

    def step(carry, _):
        params, state = carry
        _, grads = loss_and_grad(params)
        updates, state = optimizer.update(grads, state, params)
        return (optax.apply_updates(params, updates), state), None

    (params, _), _ = jax.lax.scan(step, (params, optimizer.init(params)), None, length=max_steps)
    gradient_norm, scaled = _gradient_norms(params[0], params[1], grams, horizon)
    steps = jnp.asarray(max_steps)
    return IntermediateFit(params[0], params[1], scaled <= tolerance, steps, gradient_norm, scaled)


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
    method : {"levenberg-marquardt", "levenberg-marquardt-autodiff", "adam"}
        Levenberg-Marquardt (default; converges to machine precision in a few steps) with
        closed-form derivatives (:mod:`msbook.fit.intermediate_objective`), the same with autodiff
        derivatives (the benchmark's baseline), or Adam with a fixed step size, the paper's
        choice.
    max_steps : int, optional
        Iteration budget: at most this many LM attempts, or exactly this many Adam steps
        (default ``DEFAULT_STEPS[method]``).
    tolerance : float
        A fit is reported converged (and Levenberg-Marquardt stops) when the scaled gradient
        norm of the per-sample multi-step loss (``GRADIENT_TOLERANCE``) is at most this.
    learning_rate : float
        Adam's step size (the paper's 1e-2).
    padded_horizon : int, optional
        Levenberg-Marquardt only: fit at the shapes of this horizon H' >= H, with the Gram
        matrices padded (:func:`pad_grams`) and the block rows beyond H weighted zero. The
        objective, and so the minimiser, is the same up to rounding; what changes is that one
        compilation serves every H <= H' (a sweep over H compiles once instead of per H), H'
        itself included.

    Returns
    -------
    IntermediateFit
        (Ĝ^I_y, Ĝ^I_u), whether each fit converged, its steps and its gradient norms.

    Raises
    ------
    ValueError
        If ``method`` is unknown, or ``padded_horizon`` is given with Adam or is below H.

    Examples
    --------
    On population Grams of the partially observed system of Section IV-B at H = 2, from SS:

    >>> import msbook as ms
    >>> system = ms.misspecified_system(0.5)
    >>> G_y, G_u = ms.single_step_model(ms.population_grams(system, 1))
    >>> fit = ms.intermediate_model(ms.population_grams(system, 2), G_y, G_u, 2)
    >>> bool(fit.converged), round(float(G_y[0, 0]), 6), round(float(fit.G_y[0, 0]), 6)
    (True, 0.748156, 0.767513)
    """
    if padded_horizon is None:
        return _intermediate_model(
            grams, G_y0, G_u0, horizon, method, max_steps, tolerance, learning_rate
        )
    if method not in _LEVENBERG_MARQUARDT:
        raise ValueError(f"padded_horizon needs a Levenberg-Marquardt method, got {method!r}")
    max_steps = DEFAULT_STEPS[method] if max_steps is None else max_steps
    row_weights = jnp.asarray(np.arange(padded_horizon) < horizon, dtype=G_y0.dtype)
    padded = pad_grams(grams, horizon, padded_horizon, G_u0.shape[-1])
    return _intermediate_model_padded(
        padded, G_y0, G_u0, row_weights, padded_horizon, max_steps, tolerance, method
    )


def fit_bytes(method: str, G_u0: jax.Array, horizon: int) -> float:
    """The data a batch of I fits works through, for its compile options.

    Parameters
    ----------
    method : str
        The method of :func:`intermediate_model`.
    G_u0 : array
        The starting G_u of every fit (only its shape is read).
    horizon : int
        H (H' for a padded fit).

    Returns
    -------
    float
        The fits' Levenberg-Marquardt step temporaries
        (:func:`msbook.fit.levenberg_marquardt.step_bytes`) summed over the batch; infinite for
        Adam, which takes its full number of steps on every fit. Calls of at least
        :data:`msbook.models.compile_options.AT_SCALE_BYTES` compile as streaming programs.
    """
    if method not in _LEVENBERG_MARQUARDT:
        return math.inf
    n_fits = math.prod(G_u0.shape[:-2])
    return n_fits * step_bytes(horizon, *G_u0.shape[-2:])


def pad_grams(
    grams: RegressionGrams, horizon: int, padded_horizon: int, input_dim: int
) -> RegressionGrams:
    """The H-step Gram matrices embedded in those of a longer horizon H' (for padded fits).

    The H' - H extra input blocks of z get S_zz = count I (so least squares stays well posed)
    and no cross terms; the extra output rows of Y get zeros. Least squares on the padded
    Grams returns Ĝ^MS in its leading block and zeros elsewhere, and the rolled-out rows
    k <= H never touch the extra input columns, so with the rows k > H weighted zero the
    multi-step objective of :func:`intermediate_model` is unchanged.

    Parameters
    ----------
    grams : RegressionGrams
        The H-step Gram matrices, any leading batch shape.
    horizon : int
        H.
    padded_horizon : int
        H' >= H.
    input_dim : int
        d_u.

    Returns
    -------
    RegressionGrams
        The H'-step Gram matrices (S_zz of size d_y + H' d_u, S_Yz with H' d_y rows), as JAX
        arrays; S_YY stays empty where ``grams`` carries none.

    Raises
    ------
    ValueError
        If H' < H.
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
    d_YY = d_Y if YY.shape[-1] else 0  # Grams without S_YY stay without it
    padded_YY = np.zeros((*batch, d_YY, d_YY))
    padded_YY[..., : YY.shape[-2], : YY.shape[-1]] = YY
    return RegressionGrams(*(jnp.asarray(a) for a in (padded_zz, padded_Yz, padded_YY, count)))


def _padded_call_bytes(
    grams, G_y0, G_u0, row_weights, padded_horizon, max_steps, tolerance, method
) -> float:
    """:func:`fit_bytes` of a call of ``_intermediate_model_padded``."""
    return fit_bytes(method, G_u0, padded_horizon)


@streaming_jit(_padded_call_bytes, static_argnames=("padded_horizon", "max_steps", "method"))
def _intermediate_model_padded(
    grams, G_y0, G_u0, row_weights, padded_horizon, max_steps, tolerance, method
) -> IntermediateFit:
    """:func:`intermediate_model` on padded Grams: H enters only through ``row_weights``."""
    batch_shape = G_y0.shape[:-2]
    n_batch = len(batch_shape)
    flat_grams = RegressionGrams(*(_flatten_batch(g, n_batch) for g in grams))
    flat_G_y0, flat_G_u0 = _flatten_batch(G_y0, n_batch), _flatten_batch(G_u0, n_batch)
    fit = _fit_levenberg_marquardt(
        flat_grams, flat_G_y0, flat_G_u0, padded_horizon, max_steps, tolerance, row_weights, method
    )
    return IntermediateFit(*(f.reshape(*batch_shape, *f.shape[1:]) for f in fit))


def _call_bytes(grams, G_y0, G_u0, horizon, method, *_) -> float:
    """:func:`fit_bytes` of a call of ``_intermediate_model``."""
    return fit_bytes(method, G_u0, horizon)


@streaming_jit(_call_bytes, static_argnames=("horizon", "method", "max_steps"))
def _intermediate_model(
    grams, G_y0, G_u0, horizon, method, max_steps, tolerance, learning_rate
) -> IntermediateFit:
    """:func:`intermediate_model` without padding (one compilation per H and shape)."""
    batch_shape = G_y0.shape[:-2]
    n_batch = len(batch_shape)
    flat_grams = RegressionGrams(*(_flatten_batch(g, n_batch) for g in grams))
    flat_G_y0, flat_G_u0 = _flatten_batch(G_y0, n_batch), _flatten_batch(G_u0, n_batch)
    if method not in DEFAULT_STEPS:
        raise ValueError(f"method must be one of {', '.join(DEFAULT_STEPS)}, got {method!r}")
    max_steps = DEFAULT_STEPS[method] if max_steps is None else max_steps
    if method in _LEVENBERG_MARQUARDT:
        fit = _fit_levenberg_marquardt(
            flat_grams, flat_G_y0, flat_G_u0, horizon, max_steps, tolerance, None, method
        )
    else:
        fit_one = lambda g, gy, gu: _fit_adam(  # noqa: E731
            g, gy, gu, horizon, max_steps, tolerance, learning_rate
        )
        fit = jax.vmap(fit_one)(flat_grams, flat_G_y0, flat_G_u0)
    return IntermediateFit(*(f.reshape(*batch_shape, *f.shape[1:]) for f in fit))


@partial(jax.jit, static_argnames="horizon")
def intermediate_predictor(fit: IntermediateFit, horizon: int) -> jax.Array:
    """Ĝ^I = G(Ĝ^I_y, Ĝ^I_u) from a fitted intermediate model.

    Parameters
    ----------
    fit : IntermediateFit
        The fitted single-step model (Ĝ^I_y, Ĝ^I_u) of :func:`intermediate_model`, any leading
        batch shape.
    horizon : int
        H.

    Returns
    -------
    jax.Array, shape (..., H d_y, d_y + H d_u)
        Ĝ^I.

    Examples
    --------
    On population Grams of the system of Section IV-B at H = 2, the loss of I lies between
    those of SS and MS:

    >>> import msbook as ms
    >>> system = ms.misspecified_system(0.5)
    >>> single_step, grams = ms.population_grams(system, 1), ms.population_grams(system, 2)
    >>> fit = ms.intermediate_model(grams, *ms.single_step_model(single_step), 2)
    >>> predictors = (
    ...     ms.single_step_predictor(single_step, 2),
    ...     ms.intermediate_predictor(fit, 2),
    ...     ms.multi_step_predictor(grams),
    ... )
    >>> [round(float(ms.population_loss(np.asarray(G), system, 2)), 4) for G in predictors]
    [9.7611, 9.75, 9.7452]
    """
    return _batched_rollout(fit.G_y, fit.G_u, horizon)
