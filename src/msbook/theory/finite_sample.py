"""Finite-sample expected losses: E L(Ĝ_N) = B(X) + v_X / N + o(1/N) for X in {SS, I, MS}.

v_X = lim N (E L(Ĝ^X_N) - B(X)) is the reducible error of X (the paper's lim N E ε(Ĝ_N)),
:attr:`FiniteSampleConstants.reducible_error`.

Setting: any system of eq. (1) (partially observed with noisy outputs, or well specified),
ONE training rollout of length N per dataset, started at x_0 = 0 (the book's and the paper's
choice) or at stationarity. L is the population multi-step loss of the book
(:func:`msbook.models.loss.loss_from_grams` on the stationary Grams, per sample, no 1/H factor) and
B(X) = L(lim Ĝ^X_N) (:attr:`msbook.theory.limits.PopulationLimits.losses`).

**The estimators as functions of a sample second moment.** Stack w_t = [z_t; Y_t] = [y_t; u_t; ...;
u_{t+H-1}; y_{t+1}; ...; y_{t+H}] (the ordering of :func:`msbook.models.grams.regression_vectors`)
and let Σ̂ = (1/n) sum_{t=1}^{n} w_t w_t^T with n = N - H, Σ = E[w_t w_t^T] its stationary value.
Least squares is invariant to the scale of the Grams, so Ĝ^MS = φ_MS(Σ̂) = Σ̂_Yz Σ̂_zz^{-1} and Ĝ^I
= G(φ_I(Σ̂)), where φ_I(Σ) = argmin_θ f(θ; Σ), f(θ; Σ) = tr(Σ Q(θ)), Q(θ) = [-G(θ), I]^T [-G(θ), I]
(the per-sample multi-step loss, linear in Σ). SS uses its OWN Gram: the single-step regression on
v_t = [y_t; u_t; y_{t+1}] over t = 1..N-1 (:func:`msbook.experiments.montecarlo.fit_from_data` fits
it with ``regression_grams(..., 1, lengths)``), i.e. H - 1 more samples than the matching sub-block
of the H-step Gram; Ĝ^SS = G(φ_SS(Σ̂_1)) with φ_SS(Σ_1) = Σ_1,{y+ z} Σ_1,zz^{-1}. The H - 1 extra
samples change Σ̂_1 by O(1/N) with mean O(e^{-N}) and covariance O(1/N^2), so they do not enter
v_SS; the separate Gram is modelled anyway (SS's lags are those of v_t).

**Expansion.** With h_X = L ∘ G ∘ φ_X and δ = Σ̂ - Σ,

    N (E L(Ĝ^X_N) - B(X)) -> <∇h_X, lim N E δ> + ½ <∇²h_X, Ω>,

Ω = lim N Cov(vec Σ̂) the LONG-RUN covariance. By Isserlis' theorem (every signal is
Gaussian) Ω_{ab,cd} = sum_{τ in Z} Γ_ac(τ) Γ_bd(τ) + Γ_ad(τ) Γ_bc(τ), Γ(τ) = E[w_t w_{t+τ}^T],
and for a Hessian written as D²h[E, E] = sum_ij c_ij tr(q_i E) tr(q_j E) (q_i symmetric),

    ½ <∇²h, Ω> = sum_{τ in Z} sum_ij c_ij tr(q_i Γ(τ) q_j Γ(τ)^T)

(:meth:`LossExpansion.second_order_term`). The residuals are serially correlated at every lag in the
misspecified setting, so the lag sum is infinite. It is done in closed form (:func:`long_run_sum`):
lags 0..H explicitly (from the 2H-window of
:func:`msbook.models.moments.output_input_window_covariance`), and for τ = H + k, k >= 1, all noise
in w_t is older than w_{t+τ}'s, so Γ(H + k) = a (A^k)^T Ψ^T with a = E[w_t x_{t+H}^T] and w_s = Ψ
x_s + (noise independent of the past); the tail sum of any quadratic q is then sum_m λ_m [q(a V_m
Ψ^T) + q(Ψ V_m^T a^T)] with (λ_m, V_m) the eigenpairs of the d_x^2 x d_x^2 Lyapunov solution T =
sum_{k>=1} vec(A^k^T) vec(A^k^T)^T. No truncation.

**First-order (start-up) term.** From x_0 = 0, Cov(x_t) = Σ_x - A^t Σ_x A^t^T, so
E Σ̂ = Σ - (1/n) Ψ (Z - A^n Z A^n^T) Ψ^T with Z = sum_{t>=1} A^t Σ_x A^t^T, and
lim N E δ = -Ψ Z Ψ^T =: -D (:func:`start_deficit`; zero from a stationary start). Only the
start-up transient matters: the sample counts N - 1 and N - H change nothing at O(1/N).
∇h_MS = 0 and ∇h_I = 0 (G_MS minimises L, θ_I minimises L over the rolled-out class), so
the term is there only for SS, whose limit is not a minimiser of the multi-step loss
(∇h_SS[E] = ∇ℓ(θ_SS) · Dφ_SS[E], ℓ = L ∘ G); it vanishes in the well-specified case.

**Hessians.** ℓ(θ) = L(G(θ)) with θ the row-major vec of [G_y, G_u]; its gradient and Hessian
come from exact first and second derivatives of the rollout
(:func:`msbook.models.rollout.rollout_derivatives`, a hyper-dual recursion on the powers G_y^m).

* I: F(θ, Σ) = ∇_θ f(θ; Σ) = 0 defines φ_I; by the implicit function theorem
  Dφ_I[E] = -J^{-1} g(E), g_i(E) = tr(q_i E), q_i = ∂Q/∂θ_i, J = ∇²ℓ(θ_I) (the full Hessian,
  residual curvature included: the residual does not vanish when misspecified). Since
  ∇ℓ(θ_I) = 0, D²h_I[E, E] = g(E)^T J^{-1} g(E): c = J^{-1}, and
  v_I = tr(J^{-1} S) / 2 with S = lim N Cov g(Σ̂) the long-run score covariance.
* MS: the same with θ = vec G: v_MS = sum_τ tr(Σ_zz^{-1} Γ_zz(τ)) tr(Γ_ee(τ))
  + tr(Γ_ez(τ) Σ_zz^{-1} Γ_ze(τ)), e = Y - G_MS z (the second term, zero when well specified,
  pairs the residual with later regressors).
* SS: D²h_SS[E, E] = ∇²ℓ[Dφ E, Dφ E] + ∇ℓ · D²φ_SS[E, E] with
  D²φ_SS[E, E] = -2 Dφ_SS[E] E_zz Σ_1,zz^{-1}: the "cross term" ½ sum_k ∂L/∂θ_k ∇²φ_k[δ, δ]
  that a non-minimising limit brings is part of the Hessian of the composite h_SS, so it is
  covered automatically (c is the d_1^2 x d_1^2 Hessian on the single-step Gram's entries).

In the well-specified case these reduce to Section III (Props III.1-III.3,
:mod:`msbook.theory.asymptotics`): there the residual is independent of the current regressor, so
only lags abs(τ) < H contribute and the start-up term vanishes. :func:`finite_sample_constants`,
the one entry point for B(X) and v_X, then returns Section III's closed forms (B(X) = ‖Γ_w‖²,
the reducible error v_X = ``reducible_errors``), which :func:`expansion_constants`, the
expansions above, reproduces (tested). Assumed throughout: the fit
of I, started at SS, lands in the basin of the population minimiser θ_I.

**The estimated mean.** All of the above takes the mean as known (zero). With
``mean="estimated"`` each window is centred by its own means, as on data; v_X then gains
:attr:`FiniteSampleConstants.mean_term` = tr(Q(G_X) S_w) - <∇h_X, S_w^{(X)}> (:func:`mean_terms`;
derived in :mod:`msbook.theory.estimated_mean`): the forecast's offset, and for SS the
first-order term of the centring's mean shift -m_w m_w^T of the Gram.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple, overload

import numpy as np
import scipy.linalg

from msbook.models.grams import RegressionGrams, per_sample
from msbook.models.moments import (
    output_input_window_covariance,
    population_grams,
    stationary_state_covariance,
)
from msbook.models.predictors import ESTIMATORS
from msbook.models.rollout import rollout_derivatives, rollout_predictor_numpy, true_predictor
from msbook.models.systems import LinearSystem, check_horizon
from msbook.theory.asymptotics import noise_floor, reducible_errors
from msbook.theory.estimated_mean import check_mean, offset_term, window_mean_covariance
from msbook.theory.limits import (
    PopulationLimits,
    least_squares_limit,
    rolled_out_minimum,
    system_limits,
)

__all__ = [
    "FiniteSampleConstants",
    "LagCovariances",
    "LossExpansion",
    "cheap_expansions",
    "crossover_lengths",
    "expansion_constants",
    "expected_losses",
    "finite_sample_constants",
    "full_moments",
    "lag_covariances",
    "long_run_sum",
    "loss_expansions",
    "mean_terms",
    "multi_step_second_order_term",
    "predictor_from_moments",
    "stacked_index",
    "start_deficit",
    "tail_directions",
]


# --- second moments of the stacked vector at every lag -------------------------------------


class LagCovariances(NamedTuple):
    """Γ(τ) = E[w_t w_{t+τ}^T] of the stationary stacked vector w_t = [z_t; Y_t], every τ.

    Parameters
    ----------
    explicit : numpy.ndarray, shape (H + 1, d, d)
        Γ(0), ..., Γ(H).
    left : numpy.ndarray, shape (d, d_x)
        a = E[w_t x_{t+H}^T].
    right : numpy.ndarray, shape (d, d_x)
        Ψ, with w_s = Ψ x_s + (a part independent of x_s and of everything before s).
    transition : numpy.ndarray, shape (d_x, d_x)
        A; for k >= 1, Γ(H + k) = a (A^k)^T Ψ^T. Negative lags: Γ(-τ) = Γ(τ)^T.
    """

    explicit: np.ndarray
    left: np.ndarray
    right: np.ndarray
    transition: np.ndarray

    @property
    def horizon(self) -> int:
        """H."""
        return self.explicit.shape[0] - 1

    def at(self, lag: int) -> np.ndarray:
        """Γ(τ) for any integer τ."""
        if lag < 0:
            return self.at(-lag).T
        if lag <= self.horizon:
            return self.explicit[lag]
        power = np.linalg.matrix_power(self.transition, lag - self.horizon)
        return self.left @ power.T @ self.right.T


def stacked_index(system: LinearSystem, horizon: int, window: int, shift: int) -> np.ndarray:
    """Positions of w_{t+shift} in the window [y_t..y_{t+K}; u_t..u_{t+K-1}], K = ``window``.

    The window is the one of :func:`msbook.models.moments.output_input_window_covariance`.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H >= 1.
    window : int
        K >= H + ``shift``, the window's number of steps.
    shift : int
        The lag of w_{t+shift} within the window.

    Returns
    -------
    numpy.ndarray of int, shape (d_y + H d_u + H d_y,)
        The window's indices of [y; u; ...; u; y; ...; y] of w_{t+shift}.
    """
    d_y, d_u = system.output_dim, system.input_dim
    n_y = (window + 1) * d_y

    def output(k: int) -> np.ndarray:
        return np.arange((shift + k) * d_y, (shift + k + 1) * d_y)

    def input_(i: int) -> np.ndarray:
        return n_y + np.arange((shift + i) * d_u, (shift + i + 1) * d_u)

    pieces = [output(0)] + [input_(i) for i in range(horizon)]
    pieces += [output(k) for k in range(1, horizon + 1)]
    return np.concatenate(pieces).astype(int)


def _state_loading(system: LinearSystem, horizon: int) -> np.ndarray:
    """Ψ = [C; 0; CA; ...; CA^H]: the part of w_s = [y_s; u_s..; y_{s+1}..] driven by x_s."""
    A, C = system.A, system.C
    rows = [C, np.zeros((horizon * system.input_dim, system.state_dim))]
    rows += [C @ np.linalg.matrix_power(A, k) for k in range(1, horizon + 1)]
    return np.vstack(rows)


def _state_cross_covariance(system: LinearSystem, horizon: int) -> np.ndarray:
    """The cross moment a = E[w_t x_{t+H}^T].

    Its rows are C Σ_x (A^{H-k})^T for y_{t+k} (k = 0..H) and (A^{H-1-i} B)^T for u_{t+i}.
    """
    A, B, C = system.A, system.B, system.C
    sigma_x = stationary_state_covariance(system)

    def power(k: int) -> np.ndarray:
        return np.linalg.matrix_power(A, k)

    rows = [C @ sigma_x @ power(horizon).T]
    rows += [(power(horizon - 1 - i) @ B).T for i in range(horizon)]
    rows += [C @ sigma_x @ power(horizon - k).T for k in range(1, horizon + 1)]
    return np.vstack(rows)


def lag_covariances(system: LinearSystem, horizon: int) -> LagCovariances:
    """Γ(τ) of w_t = [y_t; u_{t:t+H-1}; y_{t+1:t+H}] at every lag (see :class:`LagCovariances`).

    ``horizon = 1`` gives the lags of the single-step regression vector [y_t; u_t; y_{t+1}].

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H >= 1.

    Returns
    -------
    LagCovariances
        Γ(0), ..., Γ(H) and the factors of the tail Γ(H + k) = a (A^k)^T Ψ^T.
    """
    check_horizon(horizon)
    window = output_input_window_covariance(system, 2 * horizon)
    first = stacked_index(system, horizon, 2 * horizon, 0)
    explicit = np.stack(
        [
            window[np.ix_(first, stacked_index(system, horizon, 2 * horizon, shift))]
            for shift in range(horizon + 1)
        ]
    )
    return LagCovariances(
        explicit,
        _state_cross_covariance(system, horizon),
        _state_loading(system, horizon),
        np.asarray(system.A),
    )


def tail_directions(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(λ_m, V_m) with sum_m λ_m V_m ⊗ V_m = sum_{k>=1} (A^k)^T ⊗ (A^k)^T (entrywise pairs).

    T = sum_{k>=1} vec(X_k) vec(X_k)^T, X_k = (A^k)^T, row-major vec, solves the Lyapunov
    equation T = F T F^T + F e e^T F^T with F = A^T ⊗ I and e = vec(I); it is PSD, so its
    eigenpairs give the factorisation.

    Parameters
    ----------
    A : numpy.ndarray, shape (d_x, d_x)
        The state transition matrix, rho(A) < 1.

    Returns
    -------
    weights : numpy.ndarray, shape (d_x^2,)
        λ_m.
    directions : numpy.ndarray, shape (d_x^2, d_x, d_x)
        V_m.
    """
    d_x = A.shape[0]
    step = np.kron(A.T, np.eye(d_x))
    first = step @ np.eye(d_x).ravel()
    total = scipy.linalg.solve_discrete_lyapunov(step, np.outer(first, first))
    weights, vectors = np.linalg.eigh((total + total.T) / 2)
    return weights, vectors.T.reshape(-1, d_x, d_x)


def long_run_sum(quadratic: Callable[[np.ndarray], float | np.ndarray], lags: LagCovariances):
    """sum_{τ in Z} q(Γ(τ)) for q homogeneous quadratic in Γ (scalar- or array-valued).

    Lags 0..H explicitly; the tail τ = H + k (k >= 1) in closed form through
    :func:`tail_directions`, exact since q(a X Ψ^T) is a quadratic form in X. Negative lags
    enter as q(Γ(τ)^T).

    Parameters
    ----------
    quadratic : callable
        q, mapping a (d, d) matrix Γ to a float or an array, homogeneous quadratic in Γ.
    lags : LagCovariances
        Γ(τ) at every lag (:func:`lag_covariances`).

    Returns
    -------
    float or numpy.ndarray
        sum_{τ in Z} q(Γ(τ)), of the type and shape of q's values.
    """
    total = quadratic(lags.explicit[0])
    for gamma in lags.explicit[1:]:
        total = total + quadratic(gamma) + quadratic(gamma.T)
    for weight, direction in zip(*tail_directions(lags.transition), strict=True):
        gamma = lags.left @ direction @ lags.right.T
        total = total + weight * (quadratic(gamma) + quadratic(gamma.T))
    return total


def start_deficit(
    system: LinearSystem, horizon: int, count: int | None = None, stationary_start: bool = False
) -> np.ndarray:
    """The start-up deficit n (Σ - E Σ̂_n) from x_0 = 0: Ψ (Z - A^n Z A^n^T) Ψ^T, n = ``count``.

    Z = sum_{t>=1} A^t Σ_x (A^t)^T. With ``count=None`` the limit n -> infinity, Ψ Z Ψ^T, so
    lim N E[Σ̂ - Σ] = -Ψ Z Ψ^T. Zero for a stationary start.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H >= 1.
    count : int, optional
        n, the number of samples of Σ̂_n; None for the limit n -> infinity.
    stationary_start : bool
        The rollout starts at stationarity (no deficit) rather than at x_0 = 0.

    Returns
    -------
    numpy.ndarray, shape (d, d)
        The deficit, d = d_y + H d_u + H d_y.
    """
    loading = _state_loading(system, horizon)
    if stationary_start:
        return np.zeros((loading.shape[0],) * 2)
    A = system.A
    sigma_x = stationary_state_covariance(system)
    accumulated = scipy.linalg.solve_discrete_lyapunov(A, A @ sigma_x @ A.T)
    if count is not None:
        power = np.linalg.matrix_power(A, count)
        accumulated = accumulated - power @ accumulated @ power.T
    return loading @ accumulated @ loading.T


# --- exact derivatives of the loss ----------------------------------------------------------


def full_moments(grams: RegressionGrams) -> np.ndarray:
    """The second moment of w = [z; Y] from its Gram blocks (per sample).

    Parameters
    ----------
    grams : RegressionGrams
        The Gram blocks, summed over ``grams.count`` samples.

    Returns
    -------
    numpy.ndarray, shape (d_z + d_Y, d_z + d_Y)
        [[S_zz, S_Yz^T], [S_Yz, S_YY]] per sample.
    """
    zz, Yz, YY, _ = per_sample(grams)
    return np.block([[zz, Yz.T], [Yz, YY]])


def _moment_grams(moments: np.ndarray, regressor_dim: int) -> RegressionGrams:
    """The Gram blocks (count 1) of a second moment of w = [z; Y] with d_z = ``regressor_dim``."""
    d_z = regressor_dim
    return RegressionGrams(
        moments[:d_z, :d_z], moments[d_z:, :d_z], moments[d_z:, d_z:], np.asarray(1.0)
    )


def _rollout_loss_derivatives(
    model: np.ndarray, grams: RegressionGrams, horizon: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(G, ∂G/∂θ, ∇ℓ, ∇²ℓ) of ℓ(θ) = L(G(θ)), L the per-sample loss the Grams define.

    ∂_i ℓ = 2 <G S_zz - S_Yz, ∂_i G> and
    ∂_ij ℓ = 2 <∂_i G S_zz, ∂_j G> + 2 <G S_zz - S_Yz, ∂_ij G>.
    """
    zz, Yz, _, _ = per_sample(grams)
    G, dG, ddG = rollout_derivatives(model, horizon)
    residual = G @ zz - Yz
    gradient = 2 * np.einsum("ab,iab->i", residual, dG)
    hessian = 2 * np.einsum("iab,bc,jac->ij", dG, zz, dG)
    hessian = hessian + 2 * np.einsum("ab,ijab->ij", residual, ddG)
    return G, dG, gradient, (hessian + hessian.T) / 2


# --- second-order expansions of the three losses --------------------------------------------


@dataclass(frozen=True)
class LossExpansion:
    """h_X(Σ + E) = B(X) + <gradient, E> + ½ sum_ij c_ij tr(q_i E) tr(q_j E) + O(‖E‖^3).

    For symmetric E; h_X = L ∘ (predictor of X as a function of its second moment Σ).

    Parameters
    ----------
    name : str
        "SS", "I" or "MS".
    horizon : int
        H of the Gram the estimator uses (1 for SS).
    moments : numpy.ndarray, shape (d, d)
        Σ, the stationary second moment of w = [z; Y] of that Gram.
    gradient : numpy.ndarray, shape (d, d)
        ∇h_X (symmetric): zero for I and MS to rounding.
    factors : numpy.ndarray, shape (r, d, d)
        The symmetric q_i.
    weights : numpy.ndarray, shape (r, r)
        The symmetric c_ij.
    """

    name: str
    horizon: int
    moments: np.ndarray
    gradient: np.ndarray
    factors: np.ndarray
    weights: np.ndarray

    def hessian(self, first: np.ndarray, second: np.ndarray) -> float:
        """D²h_X[E, F] for symmetric E, F."""
        left = np.einsum("iab,ab->i", self.factors, first)
        right = np.einsum("iab,ab->i", self.factors, second)
        return float(left @ self.weights @ right)

    def second_order_term(self, lags: LagCovariances) -> float:
        """½ <∇²h_X, Ω> = sum_{τ in Z} sum_ij c_ij tr(q_i Γ(τ) q_j Γ(τ)^T)."""
        combined = np.einsum("ij,jab->iab", self.weights, self.factors)

        def quadratic(gamma: np.ndarray) -> float:
            return float(np.sum(self.factors * (gamma @ combined @ gamma.T)))

        return float(long_run_sum(quadratic, lags))

    def first_order_term(self, deficit: np.ndarray) -> float:
        """<∇h_X, lim N E δ> = -<∇h_X, D>, D = ``deficit`` (:func:`start_deficit`)."""
        return -float(np.sum(self.gradient * deficit))


def _symmetric_basis(size: int) -> np.ndarray:
    """(e_a e_b^T + e_b e_a^T) / 2 for every (a, b): shape (size^2, size, size)."""
    units = np.eye(size * size).reshape(size * size, size, size)
    return (units + units.transpose(0, 2, 1)) / 2


def _loss_factors(G: np.ndarray, dG: np.ndarray) -> np.ndarray:
    """q_i = ∂Q/∂θ_i for Q = [-G, I]^T [-G, I]: [[dG_i^T G + G^T dG_i, -dG_i^T], [-dG_i, 0]]."""
    n_y = G.shape[0]
    top = np.einsum("iba,bc->iac", dG, G)
    top = top + top.transpose(0, 2, 1)
    upper = np.concatenate([top, -dG.transpose(0, 2, 1)], axis=2)
    lower = np.concatenate([-dG, np.zeros((dG.shape[0], n_y, n_y))], axis=2)
    return np.concatenate([upper, lower], axis=1)


_DEGENERATE_CURVATURE = 1e-12
"""The implicit-function step of :func:`_minimiser_expansion` needs a nondegenerate interior
minimiser: its Hessian J must be positive definite, here with eigenvalues above this fraction
of the largest (rounding makes a singular J look barely positive)."""


def _minimiser_expansion(
    name: str, horizon: int, moments: np.ndarray, G, dG, gradient, hessian
) -> LossExpansion:
    """The expansion of h = L ∘ G ∘ φ with φ(Σ) = argmin_θ tr(Σ Q(θ)) (MS and I).

    Dφ[E] = -J^{-1} g(E) (implicit function theorem), so ∇h = -sum_i (J^{-1} ∇ℓ)_i q_i and,
    with ∇ℓ = 0 at the minimiser, D²h[E, E] = g(E)^T J^{-1} g(E).
    """
    symmetric = (hessian + hessian.T) / 2
    curvature = np.linalg.eigvalsh(symmetric)
    if curvature[0] <= _DEGENERATE_CURVATURE * max(curvature[-1], 0.0):
        raise ValueError(
            f"the population minimiser of {name} is degenerate (Hessian eigenvalues "
            f"{curvature[0]:.3g} .. {curvature[-1]:.3g}): the 1/N expansion needs J > 0"
        )
    factors = _loss_factors(G, dG)
    inverse = np.linalg.inv(hessian)
    inverse = (inverse + inverse.T) / 2
    gradient_matrix = -np.einsum("i,iab->ab", inverse @ gradient, factors)
    return LossExpansion(name, horizon, moments, gradient_matrix, factors, inverse)


def _intermediate_expansion(
    limits: PopulationLimits, moments: np.ndarray, horizon: int
) -> LossExpansion:
    """I: θ_I from the population limits; J = ∇²ℓ(θ_I) with its residual curvature."""
    model = np.hstack([limits.intermediate.G_y, limits.intermediate.G_u])
    G, dG, gradient, hessian = _rollout_loss_derivatives(model, limits.multi_grams, horizon)
    return _minimiser_expansion("I", horizon, moments, G, dG, gradient, hessian)


def _multi_step_expansion(
    limits: PopulationLimits, moments: np.ndarray, horizon: int
) -> LossExpansion:
    """MS as a minimiser over vec G: J = 2 I ⊗ S_zz (row-major vec), ∇ℓ = 2 vec(G S_zz - S_Yz)."""
    zz, Yz, _, _ = per_sample(limits.multi_grams)
    G = limits.multi_step
    dG = np.eye(G.size).reshape(G.size, *G.shape)
    gradient = 2 * (G @ zz - Yz).ravel()
    hessian = 2 * np.kron(np.eye(G.shape[0]), zz)
    return _minimiser_expansion("MS", horizon, moments, G, dG, gradient, hessian)


def _single_step_expansion(
    limits: PopulationLimits, single_moments: np.ndarray, horizon: int
) -> LossExpansion:
    """SS on its single-step Gram: c = the full Hessian of h_SS on the Gram's d_1^2 entries.

    Dφ[E] = (E_{y+,z} - Θ E_zz) Σ_zz^{-1}, D²φ[E, F] = -(Dφ[E] F_zz + Dφ[F] E_zz) Σ_zz^{-1};
    D²h[E, F] = ∇²ℓ[Dφ E, Dφ F] + ∇ℓ · D²φ[E, F] (the cross term of a non-minimising limit).
    """
    model = np.hstack(limits.single_step)
    d_z = model.shape[1]
    _, _, gradient, hessian = _rollout_loss_derivatives(model, limits.multi_grams, horizon)
    basis = _symmetric_basis(single_moments.shape[0])
    basis_zz, basis_yz = basis[:, :d_z, :d_z], basis[:, d_z:, :d_z]
    inverse = np.linalg.inv(single_moments[:d_z, :d_z])
    d_model = (basis_yz - model @ basis_zz) @ inverse
    d_theta = d_model.reshape(basis.shape[0], -1)
    gradient_matrix = (d_theta @ gradient).reshape(single_moments.shape)
    cross = np.einsum(
        "ab,rac,scd,db->rs", gradient.reshape(model.shape), d_model, basis_zz, inverse
    )
    weights = d_theta @ hessian @ d_theta.T - cross - cross.T
    return LossExpansion("SS", 1, single_moments, gradient_matrix, basis, (weights + weights.T) / 2)


def loss_expansions(
    system: LinearSystem, horizon: int, limits: PopulationLimits | None = None
) -> dict[str, LossExpansion]:
    """The second-order expansions {"SS", "I", "MS"} of h_X = L ∘ φ_X at the population Σ.

    MS's has r = H d_y (d_y + H d_u) factors of size d (for tests and small problems;
    :func:`finite_sample_constants` uses the trace formula of :func:`multi_step_second_order_term`).

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H >= 1.
    limits : PopulationLimits, optional
        The population limits (:func:`msbook.theory.limits.system_limits`), if already computed.

    Returns
    -------
    dict of str to LossExpansion
        The expansion of each estimator, keyed "SS", "I" and "MS".
    """
    check_horizon(horizon)
    limits = system_limits(system, horizon) if limits is None else limits
    moments = full_moments(limits.multi_grams)
    single_moments = full_moments(population_grams(system, 1))
    return {
        "SS": _single_step_expansion(limits, single_moments, horizon),
        "I": _intermediate_expansion(limits, moments, horizon),
        "MS": _multi_step_expansion(limits, moments, horizon),
    }


def multi_step_second_order_term(limits: PopulationLimits, lags: LagCovariances) -> float:
    """½ <∇²h_MS, Ω> = sum_τ tr(Σ_zz^{-1} Γ_zz) tr(Γ_ee) + tr(Γ_ez Σ_zz^{-1} Γ_ze).

    e = Y - G_MS z; Γ_ez(τ) = E[e_t z_{t+τ}^T] and so on. Costs O(d^3) per lag, for any size.

    Parameters
    ----------
    limits : PopulationLimits
        The population limits at H (G_MS and the H-step Grams).
    lags : LagCovariances
        Γ(τ) of the H-step w_t (:func:`lag_covariances`).

    Returns
    -------
    float
        The second-order component of v_MS.
    """
    zz = np.asarray(limits.multi_grams.zz) / float(np.asarray(limits.multi_grams.count))
    inverse = np.linalg.inv(zz)
    d_z = zz.shape[0]
    residual_map = np.hstack([-limits.multi_step, np.eye(limits.multi_step.shape[0])])

    def quadratic(gamma: np.ndarray) -> float:
        zz_lag = gamma[:d_z, :d_z]
        ee_lag = residual_map @ gamma @ residual_map.T
        ez_lag = residual_map @ gamma[:, :d_z]
        ze_lag = gamma[:d_z] @ residual_map.T
        return float(
            np.trace(inverse @ zz_lag) * np.trace(ee_lag) + np.trace(ez_lag @ inverse @ ze_lag)
        )

    return float(long_run_sum(quadratic, lags))


# --- the constants and what they give ----------------------------------------------------


@dataclass(frozen=True)
class FiniteSampleConstants:
    """B(X) and the reducible error v_X of E L(Ĝ^X_N) = B(X) + v_X / N + o(1/N), at one H.

    v_X = lim N (E L(Ĝ^X_N) - B(X)) is :attr:`reducible_error`, the sum of its components
    ``first_order``, ``second_order`` and ``mean_term``.

    Parameters
    ----------
    horizon : int
        H.
    bias : dict of str to float
        B(SS), B(I), B(MS) (:attr:`msbook.theory.limits.PopulationLimits.losses`).
    first_order : dict of str to float
        The first-order component of v_X, <∇h_X, lim N E δΣ>: the start-up term (nonzero
        only for SS from x_0 = 0).
    second_order : dict of str to float
        The second-order component of v_X, ½ <∇²h_X, Ω>.
    stationary_start : bool
        Whether the rollouts start at stationarity (no start-up term).
    mean_term : dict of str to float
        The component of v_X that estimating the mean (centring each window by its own mean)
        adds: tr(Q(G_X) S_w) - <∇h_X, S_w^{(X)}> (:mod:`msbook.theory.estimated_mean`); zero
        for the known mean.
    mean : str
        "known" (zero, the paper's setting) or "estimated".
    converged : dict of str to bool
        Whether the population minimum of each estimator's limit, from which its B(X) and
        v_X come, converged (:attr:`msbook.theory.limits.PopulationLimits.converged`; always
        True for SS and MS, and for every estimator of a well-specified system, whose
        constants are closed forms).
    """

    horizon: int
    bias: dict[str, float]
    first_order: dict[str, float]
    second_order: dict[str, float]
    stationary_start: bool
    mean_term: dict[str, float] = field(default_factory=lambda: dict.fromkeys(ESTIMATORS, 0.0))
    mean: str = "known"
    converged: dict[str, bool] = field(default_factory=lambda: dict.fromkeys(ESTIMATORS, True))

    @property
    def reducible_error(self) -> dict[str, float]:
        """The reducible error v_X = lim N (E L(Ĝ^X_N) - B(X)), by estimator.

        first_order + second_order + mean_term.
        """
        return {
            name: self.first_order[name] + self.second_order[name] + self.mean_term[name]
            for name in ESTIMATORS
        }

    @property
    def variance(self) -> dict[str, float]:
        """Deprecated: :attr:`reducible_error`, the reducible error v_X."""
        warnings.warn(
            "FiniteSampleConstants.variance is deprecated: use "
            "FiniteSampleConstants.reducible_error (the reducible error v_X)",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.reducible_error

    @overload
    def expected_loss(self, length: float) -> dict[str, float]: ...

    @overload
    def expected_loss(self, length: np.ndarray) -> dict[str, float | np.ndarray]: ...

    def expected_loss(
        self, length: float | np.ndarray
    ) -> dict[str, float] | dict[str, float | np.ndarray]:
        """B(X) + v_X / N at N = ``length`` (a number or an array)."""
        length = np.asarray(length, dtype=float)
        reducible = self.reducible_error
        values = {name: self.bias[name] + reducible[name] / length for name in ESTIMATORS}
        return {name: value.item() if value.ndim == 0 else value for name, value in values.items()}

    def crossovers(self) -> dict[tuple[str, str], float]:
        """:func:`crossover_lengths` of these constants."""
        return crossover_lengths(self.bias, self.reducible_error)


def finite_sample_constants(
    system: LinearSystem,
    horizon: int,
    stationary_start: bool = False,
    limits: PopulationLimits | None = None,
    mean: str = "known",
) -> FiniteSampleConstants:
    """B(X) and the reducible error v_X for X in {SS, I, MS}: the one entry point for both.

    A well-specified system (``system.is_well_specified``) gets Section III's closed forms:
    B(X) = ‖Γ_w‖² (:func:`msbook.theory.asymptotics.noise_floor`), v_X =
    :func:`msbook.theory.asymptotics.reducible_errors` and no start-up term, which the expansions
    of :func:`expansion_constants` reduce to (tested) without the numerical minimum of I; every
    estimator is ``converged``. Any other system, or any call given ``limits``, gets
    :func:`expansion_constants`, whose ``converged`` are the limits'.

    Parameters
    ----------
    system : LinearSystem
        Any system (well specified or not, with or without inputs, any d_y).
    horizon : int
        H.
    stationary_start : bool
        Rollouts from the stationary distribution (no start-up term) instead of x_0 = 0, the
        default of :func:`msbook.experiments.montecarlo.loss_curves` and the paper.
    limits : PopulationLimits, optional
        The population limits (:func:`msbook.theory.limits.system_limits`), if already computed.
    mean : {"known", "estimated"}
        "known": the mean is zero and known (the paper's setting). "estimated": each window is
        centred by its own mean before the fits and the forecast adds the means back; v_X
        gains :attr:`FiniteSampleConstants.mean_term` (:mod:`msbook.theory.estimated_mean`),
        tr(Q(G*) S_w) for every X when well specified.

    Returns
    -------
    FiniteSampleConstants
        B(X), the components of v_X and whether each population minimum converged.

    Examples
    --------
    Well specified, B(X) = ||Gamma_w||_F^2 for every X and v_SS < v_I < v_MS:

    >>> import msbook as ms
    >>> constants = ms.finite_sample_constants(ms.scalar_system(0.5), 3)
    >>> constants.bias
    {'SS': 3.5625, 'I': 3.5625, 'MS': 3.5625}
    >>> {name: round(value, 6) for name, value in constants.reducible_error.items()}
    {'SS': 2.5625, 'I': 3.623476, 'MS': 4.8125}
    >>> {name: round(loss, 6) for name, loss in constants.expected_loss(100).items()}
    {'SS': 3.588125, 'I': 3.598735, 'MS': 3.610625}

    Misspecified, the biases differ and I and MS cross at N* = (v_MS - v_I) / (B(I) - B(MS)):

    >>> constants = ms.finite_sample_constants(ms.misspecified_system(0.5), 3)
    >>> {name: round(value, 4) for name, value in constants.bias.items()}
    {'SS': 16.8147, 'I': 16.7802, 'MS': 16.7736}
    >>> {pair: round(length, 1) for pair, length in constants.crossovers().items()}
    {('I', 'MS'): 232.6}
    """
    mean = check_mean(mean)
    if limits is None and system.is_well_specified:
        check_horizon(horizon)
        offset = 0.0
        if mean == "estimated":
            G_star = true_predictor(system.A, system.B, horizon)
            offset = offset_term(G_star, window_mean_covariance(system, horizon))
        return FiniteSampleConstants(
            horizon,
            dict.fromkeys(ESTIMATORS, noise_floor(system, horizon)),
            dict.fromkeys(ESTIMATORS, 0.0),
            reducible_errors(system, horizon),
            stationary_start,
            dict.fromkeys(ESTIMATORS, offset),
            mean,
            dict.fromkeys(ESTIMATORS, True),
        )
    return expansion_constants(system, horizon, stationary_start, limits, mean)


def expansion_constants(
    system: LinearSystem,
    horizon: int,
    stationary_start: bool = False,
    limits: PopulationLimits | None = None,
    mean: str = "known",
) -> FiniteSampleConstants:
    """B(X) and the reducible error v_X for X in {SS, I, MS} from the expansions.

    See the module docstring.

    Parameters
    ----------
    system : LinearSystem
        Any system (well specified or not, with or without inputs, any d_y).
    horizon : int
        H.
    stationary_start : bool
        Rollouts from the stationary distribution (no start-up term) instead of x_0 = 0, the
        default of :func:`msbook.experiments.montecarlo.loss_curves` and the paper.
    limits : PopulationLimits, optional
        The population limits (:func:`msbook.theory.limits.system_limits`), if already computed.
    mean : {"known", "estimated"}
        As :func:`finite_sample_constants` (the estimated mean adds :func:`mean_terms`).

    Returns
    -------
    FiniteSampleConstants
        B(X), the components of v_X and the limits' ``converged``.
    """
    mean = check_mean(mean)
    check_horizon(horizon)
    limits = system_limits(system, horizon) if limits is None else limits
    lags = lag_covariances(system, horizon)
    expansions = cheap_expansions(system, horizon, limits)
    single_lags = lag_covariances(system, 1)
    second = {
        "SS": expansions["SS"].second_order_term(single_lags),
        "I": expansions["I"].second_order_term(lags),
        "MS": multi_step_second_order_term(limits, lags),
    }
    first = {
        "SS": expansions["SS"].first_order_term(start_deficit(system, 1, None, stationary_start)),
        "I": expansions["I"].first_order_term(
            start_deficit(system, horizon, None, stationary_start)
        ),
        "MS": 0.0,  # ∇h_MS = 0 exactly: G_MS is the unconstrained minimiser of L
    }
    added = dict.fromkeys(ESTIMATORS, 0.0)
    if mean == "estimated":
        added = mean_terms(system, horizon, limits, expansions)
    return FiniteSampleConstants(
        horizon, limits.losses, first, second, stationary_start, added, mean, limits.converged
    )


def mean_terms(
    system: LinearSystem,
    horizon: int,
    limits: PopulationLimits,
    expansions: dict[str, LossExpansion] | None = None,
) -> dict[str, float]:
    """What estimating the mean adds to the reducible error v_X.

    tr(Q(G_X) S_w) - <∇h_X, S_w^{(X)}>.

    The first part is the forecast's offset m_Y - Ĝ m_z at the limit G_X; the second the
    first-order term of the expansion with the centring's -m_w m_w^T as its mean shift of
    the Gram, in the layout X uses (:mod:`msbook.theory.estimated_mean`): single-step for SS;
    for I and MS ∇h = 0, so their second part is left out.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H.
    limits : PopulationLimits
        The population limits at H.
    expansions : dict of str to LossExpansion, optional
        :func:`cheap_expansions` of the same system, if already computed.

    Returns
    -------
    dict of str to float
        By estimator "SS", "I", "MS".
    """
    expansions = cheap_expansions(system, horizon, limits) if expansions is None else expansions
    covariance = window_mean_covariance(system, horizon)
    terms = {name: offset_term(G, covariance) for name, G in limits.predictors.items()}
    single = expansions["SS"]
    terms["SS"] += single.first_order_term(window_mean_covariance(system, single.horizon))
    return terms


def cheap_expansions(
    system: LinearSystem, horizon: int, limits: PopulationLimits
) -> dict[str, LossExpansion]:
    """The SS and I expansions (small: d_1^2 and d_y (d_y + d_u) factors).

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H >= 1.
    limits : PopulationLimits
        The population limits at H.

    Returns
    -------
    dict of str to LossExpansion
        The expansions of SS and I (:func:`loss_expansions` without MS's).
    """
    return {
        "SS": _single_step_expansion(limits, full_moments(population_grams(system, 1)), horizon),
        "I": _intermediate_expansion(limits, full_moments(limits.multi_grams), horizon),
    }


def expected_losses(
    system: LinearSystem,
    horizon: int,
    length: float,
    stationary_start: bool = False,
    mean: str = "known",
) -> dict[str, float]:
    """{"SS", "I", "MS"}: B(X) + v_X / N, the expected loss to O(1/N) at N = ``length``.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H >= 1.
    length : float
        N.
    stationary_start : bool
        The data start at stationarity rather than at x_0 = 0.
    mean : {"known", "estimated"}
        As :func:`finite_sample_constants`.

    Returns
    -------
    dict of str to float
        E L(Ĝ^X_N) to O(1/N), keyed "SS", "I" and "MS".
    """
    constants = finite_sample_constants(system, horizon, stationary_start, mean=mean)
    return constants.expected_loss(length)


def crossover_lengths(
    bias: dict[str, float], reducible_error: dict[str, float], relative_tolerance: float = 1e-10
) -> dict[tuple[str, str], float]:
    """N*(X, Y) = (v_Y - v_X) / (B(X) - B(Y)) for each pair whose curves B + v / N cross.

    ``bias`` is B(X) and ``reducible_error`` the reducible error v_X, by estimator.

    Key (X, Y) means: X has the lower expected loss for N < N*, Y for N > N* (so
    B(X) > B(Y) and v_X < v_Y). Pairs where one estimator is at least as good at every N
    are left out, and so are bias gaps below ``relative_tolerance`` times the largest
    abs(B) (equal limits, e.g. at H = 1 or when well specified).

    Parameters
    ----------
    bias : dict of str to float
        B(X) by estimator.
    reducible_error : dict of str to float
        v_X by estimator (the keys of ``bias``).
    relative_tolerance : float
        Bias gaps below this fraction of the largest abs(B) count as equal limits.

    Returns
    -------
    dict of (str, str) to float
        N*(X, Y) for each pair (X, Y) that crosses.
    """
    scale = max(abs(value) for value in bias.values())
    crossings = {}
    for first in bias:
        for second in bias:
            gap = bias[first] - bias[second]
            extra = reducible_error[second] - reducible_error[first]
            if gap > relative_tolerance * scale and extra > 0:
                crossings[(first, second)] = extra / gap
    return crossings


def predictor_from_moments(
    name: str,
    moments: np.ndarray,
    horizon: int,
    regressor_dim: int,
    start: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Ĝ^X = G(φ_X(Σ)) from a second moment Σ of w = [z; Y] (the map the expansion is of).

    For "SS" ``moments`` is the single-step one (of [y_t; u_t; y_{t+1}]); for "MS" and "I"
    the H-step one. "I" is minimised from ``start`` = (G_y, G_u) by
    :func:`msbook.theory.limits.rolled_out_minimum` (Levenberg-Marquardt and a Newton polish).

    Parameters
    ----------
    name : {"SS", "I", "MS"}
        The estimator X.
    moments : numpy.ndarray, shape (d_z + d_Y, d_z + d_Y)
        Σ, the second moment of w = [z; Y] of X's regression.
    horizon : int
        H of the predictor.
    regressor_dim : int
        d_z of ``moments``.
    start : (numpy.ndarray, numpy.ndarray), optional
        (G_y, G_u) to start the minimisation of I from; needed for "I".

    Returns
    -------
    numpy.ndarray, shape (H d_y, d_y + H d_u)
        Ĝ^X.
    """
    grams = _moment_grams(moments, regressor_dim)
    coefficient = least_squares_limit(grams)
    if name == "MS":
        return coefficient
    if name == "SS":
        d_y = coefficient.shape[0]
        return rollout_predictor_numpy(coefficient[:, :d_y], coefficient[:, d_y:], horizon)
    if name != "I" or start is None:
        raise ValueError(f"name must be 'SS', 'MS' or 'I' (with a start), got {name!r}")
    fit = rolled_out_minimum(grams, horizon, start[0][None], start[1][None])
    return rollout_predictor_numpy(fit.G_y, fit.G_u, horizon)
