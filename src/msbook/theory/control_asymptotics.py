"""Prop. V.1 / Lemma C.1 corrected: the delta-method constants of the closed-loop cost.

For a well-specified system (C = I, D_v = 0) with inputs, let J(K) be the unclipped average
cost of u_t = K y_t (``msbook.theory.control``), K(G) the MPC gain of an H-step predictor G and G*
the true predictor. For an estimator X in {SS, I, MS} with Σ_X = lim N Cov(vec Ĝ_X)
(column-major vec, G-space), a second-order expansion of J(K(G)) about G* gives

    N E[J(K(Ĝ_N)) - J(K(G*))] = N ∇J(K(G*))^T (∇K E[δ] + ½ E ∇²K[δ, δ]) + c_X + o(1),
    c_X = ½ tr(∇_G K(G*)^T ∇²_K J(K(G*)) ∇_G K(G*) Σ_X),

with δ = vec(Ĝ_N - G*). The first term is proportional to the gradient g_H = ∇_K J(K(G*)),
which is not zero at finite H (only K_LQR is a stationary point of J) but decays
geometrically with H; the paper's Lemma C.1 writes the second term without the ½, with the
Hessian at K* = K_LQR instead of K(G*), and inside an absolute value, which makes both sides
of Prop. V.1 infinite at finite H (E|g_H^T ∇K δ| ~ ||g_H|| / sqrt N). Σ_X comes from
Section III (``msbook.theory.asymptotics``):

* SS: D V_SS D^T, V_SS = Sigma_{x,u}^{-1} kron B_w B_w^T (Lemma A.2), D the Jacobian of the
  rollout G(A, B);
* I: D V_I D^T, V_I = J^{-1} Sigma J^{-1} (Lemma A.3);
* MS: (Sigma_z^{-1} kron I) Omega (Sigma_z^{-1} kron I) (the sandwich of Prop. III.1).

Derivatives of K(G) and J(K) are by automatic differentiation (float64).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from msbook.models.moments import regressor_covariance
from msbook.models.predictors import ESTIMATORS
from msbook.models.rollout import true_predictor
from msbook.models.systems import LinearSystem, check_horizon
from msbook.theory.asymptotics import (
    intermediate_parameter_covariance,
    multi_step_score_covariance,
    rollout_jacobian,
    single_step_parameter_covariance,
)
from msbook.theory.control import closed_loop_cost, feedback_gain

__all__ = [
    "cost_derivatives",
    "cost_gradient",
    "cost_gradient_norm",
    "predictor_covariances",
    "second_order_constants",
]


def _check(system: LinearSystem, horizon: int) -> None:
    check_horizon(horizon)
    if not system.is_well_specified:
        raise ValueError("system: the closed-loop constants need C = I and D_v = 0")
    if system.input_dim == 0:
        raise ValueError("B: control needs a system with inputs (d_u >= 1)")


def predictor_covariances(system: LinearSystem, horizon: int) -> dict[str, np.ndarray]:
    """Σ_X = lim N Cov(vec Ĝ_X), column-major vec of the H-step predictor, X in SS, I, MS.

    Parameters
    ----------
    system : LinearSystem
        A well-specified system (C = I, D_v = 0) with inputs (d_u >= 1).
    horizon : int
        H >= 1.

    Returns
    -------
    dict of str to numpy.ndarray
        Σ_X of shape (H d_x d_z, H d_x d_z), d_z = d_x + H d_u, keyed "SS", "I" and "MS".
    """
    _check(system, horizon)
    D = rollout_jacobian(system, horizon)
    sigma_z_inv = np.linalg.inv(regressor_covariance(system, horizon))
    outer = np.kron(sigma_z_inv, np.eye(horizon * system.state_dim))
    return {
        "SS": D @ single_step_parameter_covariance(system) @ D.T,
        "I": D @ intermediate_parameter_covariance(system, horizon) @ D.T,
        "MS": outer @ multi_step_score_covariance(system, horizon) @ outer,
    }


def _vec_gain(vec_G: jax.Array, horizon: int, d_x: int, d_u: int) -> jax.Array:
    """The map vec G -> vec K(G) (both column-major)."""
    rows, cols = horizon * d_x, d_x + horizon * d_u
    return feedback_gain(vec_G.reshape(cols, rows).T, d_x, d_u).T.ravel()


def _vec_cost(vec_K: jax.Array, matrices: tuple[jax.Array, ...]) -> jax.Array:
    """The map vec K -> J(K), the unclipped average cost, for (A, B, B_w, C, D_v)."""
    d_x, d_u = matrices[1].shape
    return closed_loop_cost(matrices, vec_K.reshape(d_x, d_u).T)


@partial(jax.jit, static_argnames="horizon")
def _derivatives(vec_G: jax.Array, matrices: tuple[jax.Array, ...], horizon: int):
    """∇_G K, ∇_K J and ∇²_K J at vec G (one compilation per shape and H)."""
    d_x, d_u = matrices[1].shape
    vec_K = _vec_gain(vec_G, horizon, d_x, d_u)
    jacobian = jax.jacfwd(_vec_gain)(vec_G, horizon, d_x, d_u)
    return jacobian, jax.grad(_vec_cost)(vec_K, matrices), jax.hessian(_vec_cost)(vec_K, matrices)


def cost_derivatives(system: LinearSystem, horizon: int) -> dict[str, np.ndarray]:
    """At G*: "gain_jacobian" ∇_G K, "cost_gradient" g_H = ∇_K J and "cost_hessian" ∇²_K J.

    Parameters
    ----------
    system : LinearSystem
        A well-specified system (C = I, D_v = 0) with inputs (d_u >= 1).
    horizon : int
        H >= 1.

    Returns
    -------
    dict of str to numpy.ndarray
        ``"gain_jacobian"`` of shape (d_u d_x, H d_x d_z), ``"cost_gradient"`` of shape
        (d_u d_x,) and ``"cost_hessian"`` of shape (d_u d_x, d_u d_x), every vec column-major
        (d_z = d_x + H d_u).
    """
    _check(system, horizon)
    G_star = true_predictor(system.A, system.B, horizon)
    matrices = tuple(jnp.asarray(getattr(system, name)) for name in ("A", "B", "Bw", "C", "Dv"))
    jacobian, gradient, hessian = _derivatives(jnp.asarray(G_star.T.ravel()), matrices, horizon)
    return {
        "gain_jacobian": np.asarray(jacobian),
        "cost_gradient": np.asarray(gradient),
        "cost_hessian": np.asarray(hessian),
    }


def second_order_constants(system: LinearSystem, horizon: int) -> dict[str, float]:
    """c_X = ½ tr(∇_G K^T ∇²_K J ∇_G K Σ_X) at G*, for X in SS, I, MS.

    The second-order term of lim N E[J(K(Ĝ_N)) - J(K(G*))], the 1/N constant of the
    closed-loop cost, as :attr:`msbook.theory.finite_sample.FiniteSampleConstants.second_order`
    is of the reducible error v_X of the forecast: the limit up to the first-order term,
    proportional to ``cost_gradient_norm(system, horizon)``, which decays geometrically with H.

    Parameters
    ----------
    system : LinearSystem
        A well-specified system (C = I, D_v = 0) with inputs (d_u >= 1).
    horizon : int
        H >= 1.

    Returns
    -------
    dict of str to float
        c_X, keyed "SS", "I" and "MS".

    Examples
    --------
    x_{t+1} = 0.5 x_t + u_t + w_t, observed without noise (compiling the derivatives takes
    about two seconds):

    >>> import msbook as ms
    >>> system = ms.LinearSystem(A=[[0.5]], B=[[1.0]], Bw=[[1.0]], C=[[1.0]], Dv=[[0.0]])
    >>> constants = ms.second_order_constants(system, 2)
    >>> {name: round(value, 6) for name, value in constants.items()}
    {'SS': 0.291731, 'I': 0.325049, 'MS': 0.309655}
    """
    derivatives = cost_derivatives(system, horizon)
    jacobian = derivatives["gain_jacobian"]
    pulled_back = jacobian.T @ derivatives["cost_hessian"] @ jacobian
    covariances = predictor_covariances(system, horizon)
    return {name: 0.5 * float(np.trace(pulled_back @ covariances[name])) for name in ESTIMATORS}


def cost_gradient(system: LinearSystem, K: np.ndarray) -> np.ndarray:
    """∇_K J(K) in closed form for the fully observed loop u_t = K x_t (NumPy).

    With A_K = A + B K, the state covariance Σ_K = A_K Σ_K A_K^T + B_w B_w^T and the cost
    matrix P_K = A_K^T P_K A_K + I + K^T K (so J = tr(P_K B_w B_w^T)), differentiating
    J = tr((I + K^T K) Σ_K) gives ∇_K J = 2 ((I + B^T P_K B) K + B^T P_K A) Σ_K (the
    policy-gradient formula of LQR). A second route to the autodiff ``cost_gradient`` of
    :func:`cost_derivatives` (vec column-major), with no JAX compilation.

    Parameters
    ----------
    system : LinearSystem
        A well-specified system (C = I, D_v = 0).
    K : numpy.ndarray, shape (d_u, d_x)
        A stabilising gain of u_t = K x_t (rho(A + B K) < 1).

    Returns
    -------
    numpy.ndarray, shape (d_u, d_x)
        ∇_K J(K).

    Raises
    ------
    ValueError
        If ``system`` is not well specified.
    """
    if not system.is_well_specified:
        raise ValueError("system: the closed-form cost gradient is for C = I and D_v = 0")
    A, B = system.A, system.B
    closed = A + B @ K
    sigma = scipy.linalg.solve_discrete_lyapunov(closed, system.Bw @ system.Bw.T)
    cost_matrix = scipy.linalg.solve_discrete_lyapunov(closed.T, np.eye(A.shape[0]) + K.T @ K)
    return 2 * ((np.eye(B.shape[1]) + B.T @ cost_matrix @ B) @ K + B.T @ cost_matrix @ A) @ sigma


def cost_gradient_norm(system: LinearSystem, horizon: int) -> float:
    """||∇_K J(K(G*))||, the size of the first-order term the constants leave out.

    By the closed form :func:`cost_gradient` at the MPC gain of G* (no JAX compilation per
    H; the tests check it against the autodiff gradient of :func:`cost_derivatives`).

    Parameters
    ----------
    system : LinearSystem
        A well-specified system (C = I, D_v = 0) with inputs (d_u >= 1).
    horizon : int
        H >= 1.

    Returns
    -------
    float
        ||g_H||, the Frobenius norm of g_H = ∇_K J(K(G*)).

    Examples
    --------
    The first-order term decays geometrically with H:

    >>> import msbook as ms
    >>> system = ms.well_specified_system(0.5)
    >>> [round(ms.cost_gradient_norm(system, horizon), 6) for horizon in (2, 3)]
    [0.447219, 0.028014]
    """
    _check(system, horizon)
    G_star = true_predictor(system.A, system.B, horizon)
    K = np.asarray(feedback_gain(G_star, system.state_dim, system.input_dim))
    return float(np.linalg.norm(cost_gradient(system, K)))
