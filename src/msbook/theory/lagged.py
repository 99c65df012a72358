"""B(X) and the reducible error v_X of the three predictors at p lags.

The predictors of :mod:`msbook.models.lags` regress on z_t = [y_t; ...; y_{t-p+1}; u_t; ...;
u_{t+H-1}] and predict Y_t = [y_{t+1}; ...; y_{t+H}]; w_t = [z_t; Y_t] has d = p d_y + H d_u
+ H d_y entries and Σ = E[w_t w_t^T]. For a system of eq. (1) (:class:`LinearSystem`), in the
setting: mean known (zero), one rollout of length N per dataset started from the STATIONARY
distribution, n = N - H - p + 1 samples w_t, Σ̂ = (1/n) sum_t w_t w_t^T, and L(G) = L(G; Σ) =
tr([-G, I] Σ [-G, I]^T) the population multi-step loss (per sample, unit weight per step, no
1/H factor), this module gives

    E L(Ĝ^X_N) = B(X) + v_X / N + o(1/N),    X in {SS, I, MS},

with B(X) = L(lim Ĝ^X_N) and the reducible error v_X = lim N (E L(Ĝ^X_N) - B(X)) (as n / N
-> 1, only N matters).

**The estimators as functions of Σ̂.** Ĝ^X = G_X(Σ̂): G_MS(Σ) = Σ_Yz Σ_zz^{-1}; G_SS(Σ) =
G(θ_SS(Σ)), θ_SS = (A, B) the least squares of y_{t+1} on [y_t; ...; y_{t-p+1}; u_t] read off
the sub-block of Σ on those entries, G(θ) its companion rollout
(:func:`msbook.models.lags.companion_rollout`); G_I(Σ) = G(θ_I(Σ)), θ_I(Σ) = argmin_θ f(θ; Σ),
f(θ; Σ) = tr(Σ Q(θ)), Q(θ) = [-G(θ), I]^T [-G(θ), I] (f is linear in Σ). With h_X(Σ) =
L(G_X(Σ); Σ_pop) and δ = Σ̂ - Σ,

    N (E L(Ĝ^X_N) - B(X)) -> <∇h_X, lim N E δ> + ½ <∇²h_X, Ω>,

Ω = lim n Cov(vec Σ̂) the long-run covariance. From a stationary start E Σ̂ = Σ exactly, so the
first-order term vanishes (it vanishes for I and MS anyway: ∇h_I = ∇h_MS = 0, both limits
minimise L over their class). By Isserlis' theorem (every signal is Gaussian)

    Ω_{ab,cd} = sum_{τ in Z} Γ_ac(τ) Γ_bd(τ) + Γ_ad(τ) Γ_bc(τ),    Γ(τ) = E[w_t w_{t+τ}^T],

so, with H_{ab,cd} the Hessian of h̃_X(S) = h_X((S + S^T) / 2) over the d^2 entries of S,

    v_X = ½ sum_{τ in Z} sum_{abcd} H_{ab,cd} (Γ_ac(τ) Γ_bd(τ) + Γ_ad(τ) Γ_bc(τ)).

**The lags Γ(τ).** w_t is a linear function of the state x_{t-p+1} and of the noises and
inputs up to time t + H, so Γ(τ) for 0 <= τ <= K = H + p - 1 is read off the stationary
covariance of the outputs and inputs over 2K + 1 steps
(:func:`msbook.models.moments.output_input_window_covariance`), and for τ = K + k, k >= 1,
every noise in w_{t+τ} is newer than all of w_t, so

    Γ(K + k) = a (A^k)^T Ψ^T,    a = E[w_t x_{t+H}^T],    w_s = Ψ x_{s-p+1} + (the rest),

Ψ's rows being C A^{p-1-j} for y_{s-j}, 0 for the inputs and C A^{p-1+k} for y_{s+k}.
Negative lags are Γ(-τ) = Γ(τ)^T. The sum over τ is done in closed form
(:func:`msbook.theory.finite_sample.long_run_sum`, the tail through the eigenpairs of
sum_{k>=1} (A^k)^T ⊗ (A^k)^T): no truncation.

**The Hessians.**

* SS: h_SS = ℓ ∘ θ_SS, ℓ(θ) = L(G(θ); Σ_pop), depends on Σ only through its sub-block on
  z1 = [y_t; ...; y_{t-p+1}; u_t] and y_{t+1} (d_1 = p d_y + d_u + d_y entries), where θ_SS =
  Σ_{y+ z1} Σ_{z1 z1}^{-1}, Dθ_SS[E] = (E_{y+ z1} - θ_SS E_{z1 z1}) Σ_{z1 z1}^{-1} and
  D²θ_SS[E, F] = -(Dθ_SS[E] F_{z1 z1} + Dθ_SS[F] E_{z1 z1}) Σ_{z1 z1}^{-1}; so D²h_SS[E, F] =
  ∇²ℓ[Dθ_SS E, Dθ_SS F] + ∇ℓ · D²θ_SS[E, F], the second term the curvature that the
  non-minimising limit θ_SS brings (∇ℓ(θ_SS) != 0), H its matrix on the block's entries.
* I: ∇_θ f(θ_I(Σ); Σ) = 0 defines θ_I; by the implicit function theorem Dθ_I[E] = -J^{-1}
  g(E), J = ∇²_θ f(θ_I; Σ) (the full Hessian, residual curvature included), g(E) =
  ∂_Σ ∇_θ f[E] = ∇_θ f(θ_I; E), i.e. g_i(E) = tr(q_i E), q_i = ∂Q/∂θ_i. Since ∇ℓ(θ_I) = 0,
  D²h_I[E, E] = g(E)^T J^{-1} g(E), and v_I = ½ sum_τ sum_ij (J^{-1})_ij [tr(q_i Γ q_j Γ^T)
  + sum_ab (q_i)_ab (Γ q_j Γ^T)_ba], the two Isserlis pairings.
* MS: the same with θ = vec G, J = 2 I ⊗ Σ_zz: v_MS = sum_τ tr(Σ_zz^{-1} Γ_zz(τ)) tr(Γ_ee(τ))
  + tr(Γ_ez(τ) Σ_zz^{-1} Γ_ze(τ)), e = Y - G_MS z.

ℓ's gradient and Hessian come from the exact derivatives of the companion rollout
(:func:`msbook.models.lags.companion_rollout_derivatives`), and θ_I from
:func:`msbook.models.lags.intermediate_lagged_fit` on Σ_pop with those derivatives: NumPy
throughout, nothing to compile.

At p = 1 these are the constants of :func:`msbook.theory.finite_sample.finite_sample_constants`
with ``stationary_start=True, mean="known"`` (tested; that module fits SS on its own single-step
Gram of N - 1 samples, which changes nothing at O(1/N)). Assumed: the fit of I, started at SS,
lands in the basin of the population minimiser θ_I, and J > 0 there.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from msbook.models.lags import (
    companion_rollout_derivatives,
    intermediate_lagged_fit,
    lagged_predictors,
    multistep_loss,
)
from msbook.models.moments import output_input_window_covariance, stationary_state_covariance
from msbook.models.predictors import ESTIMATORS
from msbook.models.systems import LinearSystem, check_horizon
from msbook.theory.advice import Advice, best_predictor, pair_key, tie_slack, tied_predictors
from msbook.theory.finite_sample import LagCovariances, crossover_lengths, long_run_sum

__all__ = [
    "LAGGED_ASSUMPTIONS",
    "POPULATION_LAGGED_TOLERANCE",
    "LaggedConstants",
    "lagged_advice",
    "lagged_constants",
    "lagged_lag_covariances",
    "lagged_second_moment",
]

POPULATION_LAGGED_TOLERANCE = 1e-11
"""The population fit of I stops at this scale-free gradient norm (on Σ rescaled to unit mean
second moments): θ_I to about 1e-11 relative, far below what v_I and B(I) resolve."""
_POPULATION_MAX_STEPS = 200
_DEGENERATE_CURVATURE = 1e-12
"""J counts as positive definite when its eigenvalues exceed this fraction of the largest."""


def _check_lags(lags: object) -> int:
    """The lag order p as an ``int``; ``ValueError`` unless it is an integer >= 1 (not a bool)."""
    if not isinstance(lags, (int, np.integer)) or isinstance(lags, (bool, np.bool_)) or lags < 1:
        raise ValueError(f"p (lags) must be an integer >= 1, got {lags!r}")
    return int(lags)


def _stacked_index(system: LinearSystem, horizon: int, lags: int, window: int, shift: int):
    """Positions of w_{t+shift} in the window [y_s..y_{s+K'}; u_s..u_{s+K'-1}], s = t - p + 1.

    K' = ``window``; the window is that of
    :func:`msbook.models.moments.output_input_window_covariance`.
    """
    d_y, d_u = system.output_dim, system.input_dim
    n_y = (window + 1) * d_y
    base = shift + lags - 1  # the window offset of time t + shift

    def output(offset: int) -> np.ndarray:
        return np.arange((base + offset) * d_y, (base + offset + 1) * d_y)

    def input_(offset: int) -> np.ndarray:
        return n_y + np.arange((base + offset) * d_u, (base + offset + 1) * d_u)

    pieces = [output(-j) for j in range(lags)]
    pieces += [input_(i) for i in range(horizon)]
    pieces += [output(k) for k in range(1, horizon + 1)]
    return np.concatenate(pieces).astype(int)


def _state_loading(system: LinearSystem, horizon: int, lags: int) -> np.ndarray:
    """Ψ: w_s = Ψ x_{s-p+1} + (a part independent of x_{s-p+1} and of all before it)."""
    A, C = system.A, system.C

    def power(k: int) -> np.ndarray:
        return np.linalg.matrix_power(A, k)

    rows = [C @ power(lags - 1 - j) for j in range(lags)]
    rows += [np.zeros((horizon * system.input_dim, system.state_dim))]
    rows += [C @ power(lags - 1 + k) for k in range(1, horizon + 1)]
    return np.vstack(rows)


def _state_cross_moment(system: LinearSystem, horizon: int, lags: int) -> np.ndarray:
    """The cross moment a = E[w_t x_{t+H}^T].

    Its rows are C Σ_x (A^{H-k})^T for y_{t+k} (k = 1-p..H) and (A^{H-1-i} B)^T for u_{t+i}.
    """
    A, B, C = system.A, system.B, system.C
    sigma_x = stationary_state_covariance(system)

    def power(k: int) -> np.ndarray:
        return np.linalg.matrix_power(A, k)

    rows = [C @ sigma_x @ power(horizon + j).T for j in range(lags)]
    rows += [(power(horizon - 1 - i) @ B).T for i in range(horizon)]
    rows += [C @ sigma_x @ power(horizon - k).T for k in range(1, horizon + 1)]
    return np.vstack(rows)


def lagged_lag_covariances(system: LinearSystem, horizon: int, lags: int) -> LagCovariances:
    """Γ(τ) = E[w_t w_{t+τ}^T] of the stationary lagged w_t at every lag τ.

    w_t = [y_t; ...; y_{t-p+1}; u_t; ...; u_{t+H-1}; y_{t+1}; ...; y_{t+H}], the layout of
    :func:`msbook.models.lags.lagged_regression_vectors`.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H >= 1.
    lags : int
        p >= 1.

    Returns
    -------
    LagCovariances
        Γ(0), ..., Γ(K) explicitly, K = H + p - 1 (its ``horizon`` property reads K), and the
        factors of the tail Γ(K + k) = a (A^k)^T Ψ^T, k >= 1 (module docstring); at p = 1 those
        of :func:`msbook.theory.finite_sample.lag_covariances`.

    Examples
    --------
    >>> import msbook as ms
    >>> from msbook.theory.lagged import lagged_lag_covariances
    >>> lags = lagged_lag_covariances(ms.scalar_system(0.5), 2, 2)
    >>> lags.explicit.shape, np.round(lags.at(1)[0], 6).tolist()
    ((4, 4, 4), [0.666667, 1.333333, 0.333333, 0.166667])
    """
    horizon, lags = check_horizon(horizon), _check_lags(lags)
    last = horizon + lags - 1
    window = output_input_window_covariance(system, 2 * last)
    first = _stacked_index(system, horizon, lags, 2 * last, 0)
    explicit = np.stack(
        [
            window[np.ix_(first, _stacked_index(system, horizon, lags, 2 * last, shift))]
            for shift in range(last + 1)
        ]
    )
    return LagCovariances(
        explicit,
        _state_cross_moment(system, horizon, lags),
        _state_loading(system, horizon, lags),
        np.asarray(system.A),
    )


def lagged_second_moment(system: LinearSystem, horizon: int, lags: int) -> np.ndarray:
    """Σ = E[w_t w_t^T], the stationary second moment of the lagged w_t (Γ(0)).

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1).
    horizon : int
        H >= 1.
    lags : int
        p >= 1.

    Returns
    -------
    numpy.ndarray, shape (d, d)
        Σ, d = p d_y + H d_u + H d_y, in the layout of
        :func:`msbook.models.lags.lagged_regression_vectors`.

    Examples
    --------
    >>> import msbook as ms
    >>> from msbook.theory.lagged import lagged_second_moment
    >>> np.round(lagged_second_moment(ms.scalar_system(0.5), 1, 2), 6).tolist()
    [[1.333333, 0.666667, 0.666667], [0.666667, 1.333333, 0.333333], [0.666667, 0.333333, 1.333333]]
    """
    horizon, lags = check_horizon(horizon), _check_lags(lags)
    window = output_input_window_covariance(system, horizon + lags - 1)
    index = _stacked_index(system, horizon, lags, horizon + lags - 1, 0)
    return window[np.ix_(index, index)]


class LaggedConstants(NamedTuple):
    """B(X), v_X and the population predictors at p lags, X in {SS, I, MS}.

    Each parameter is a field of the same name.

    Parameters
    ----------
    bias : dict of str to float
        B(X) = L(lim Ĝ^X_N), per sample.
    reducible_error : dict of str to float
        v_X = lim N (E L(Ĝ^X_N) - B(X)).
    converged : dict of str to bool
        Whether each limit is a well-posed minimum: True for SS and MS; for I, whether its
        population fit converged with J > 0.
    predictors : dict of str to numpy.ndarray
        The population predictors G_X, shape (H d_y, p d_y + H d_u).
    """

    bias: dict[str, float]
    reducible_error: dict[str, float]
    converged: dict[str, bool]
    predictors: dict[str, np.ndarray]


def _isserlis_pairs(weights: np.ndarray, factors: np.ndarray, gamma: np.ndarray) -> float:
    """½ sum_ij c_ij [tr(q_i Γ q_j Γ^T) + sum_ab (q_i)_ab (Γ q_j Γ^T)_ba] for one Γ.

    ½ <D²h, Ω>'s summand at one lag for D²h[E, E] = sum_ij c_ij tr(q_i E) tr(q_j E): the first
    pairing is Isserlis' Γ_ac Γ_bd, the second its Γ_ad Γ_bc.
    """
    spread = np.einsum("ac,jcd,bd->jab", gamma, factors, gamma)  # Γ q_j Γ^T
    first = np.einsum("iab,jab->ij", factors, spread)
    second = np.einsum("iab,jba->ij", factors, spread)
    return 0.5 * float(np.sum(weights * (first + second)))


def _loss_derivatives(model: np.ndarray, second_moment: np.ndarray, horizon: int, lags: int):
    """(G, ∂G, ∇ℓ, ∇²ℓ) of ℓ(θ) = L(G(θ); Σ) at θ = row-major vec of ``model`` = [A, B].

    ∂_i ℓ = 2 <G Σ_zz - Σ_Yz, ∂_i G> and ∂_ij ℓ = 2 <∂_i G Σ_zz, ∂_j G> + 2 <G Σ_zz - Σ_Yz,
    ∂_ij G>.
    """
    d_y = model.shape[0]
    G, dG, ddG = companion_rollout_derivatives(
        model[:, : lags * d_y], model[:, lags * d_y :], horizon
    )
    d_z = G.shape[1]
    residual = G @ second_moment[:d_z, :d_z] - second_moment[d_z:, :d_z]
    gradient = 2 * np.einsum("ab,iab->i", residual, dG)
    hessian = 2 * np.einsum("iab,bc,jac->ij", dG, second_moment[:d_z, :d_z], dG)
    hessian = hessian + 2 * np.einsum("ab,ijab->ij", residual, ddG)
    return G, dG, gradient, (hessian + hessian.T) / 2


def _single_step_term(
    model: np.ndarray, second_moment: np.ndarray, lags_: LagCovariances, horizon: int, lags: int
) -> float:
    """v_SS from the Hessian of h_SS on the d_1^2 entries of its sub-block of Σ.

    With Θ = [A, B] = Σ_{y+ z1} Σ_{z1 z1}^{-1} (z1 = [y_t; ...; y_{t-p+1}; u_t], y+ = y_{t+1}):
    DΘ[E] = (E_{y+ z1} - Θ E_{z1 z1}) Σ_{z1 z1}^{-1}, D²Θ[E, F] = -(DΘ[E] F_{z1 z1} + DΘ[F]
    E_{z1 z1}) Σ_{z1 z1}^{-1}, and D²h[E, F] = ∇²ℓ[DΘ E, DΘ F] + ∇ℓ · D²Θ[E, F].
    """
    d_y, single = model.shape
    d_z = second_moment.shape[0] - horizon * d_y
    index = np.r_[np.arange(single), d_z + np.arange(d_y)]
    size = len(index)
    _, _, gradient, hessian = _loss_derivatives(model, second_moment, horizon, lags)
    units = np.eye(size * size).reshape(size * size, size, size)  # e_a e_b^T
    basis = (units + np.swapaxes(units, 1, 2)) / 2  # the entries of a symmetric E
    basis_zz, basis_yz = basis[:, :single, :single], basis[:, single:, :single]
    inverse = np.linalg.solve(second_moment[np.ix_(index[:single], index[:single])], np.eye(single))
    d_model = (basis_yz - model @ basis_zz) @ inverse
    d_theta = d_model.reshape(size * size, -1)
    cross = np.einsum(
        "ab,rac,scd,db->rs", gradient.reshape(model.shape), d_model, basis_zz, inverse
    )
    weights = d_theta @ hessian @ d_theta.T - cross - cross.T

    def quadratic(gamma: np.ndarray) -> float:
        return _isserlis_pairs(weights, units, gamma[np.ix_(index, index)])

    return float(long_run_sum(quadratic, lags_))


def _loss_factors(G: np.ndarray, dG: np.ndarray) -> np.ndarray:
    """q_i = ∂Q/∂θ_i for Q = [-G, I]^T [-G, I]: [[dG_i^T G + G^T dG_i, -dG_i^T], [-dG_i, 0]]."""
    n_y = G.shape[0]
    top = np.einsum("iba,bc->iac", dG, G)
    top = top + np.swapaxes(top, 1, 2)
    upper = np.concatenate([top, -np.swapaxes(dG, 1, 2)], axis=2)
    lower = np.concatenate([-dG, np.zeros((dG.shape[0], n_y, n_y))], axis=2)
    return np.concatenate([upper, lower], axis=1)


def _intermediate_term(
    model: np.ndarray, second_moment: np.ndarray, lags_: LagCovariances, horizon: int, lags: int
) -> tuple[float, bool]:
    """v_I by the implicit function theorem, and whether J = ∇²_θ f(θ_I; Σ) is > 0."""
    G, dG, _, curvature = _loss_derivatives(model, second_moment, horizon, lags)
    eigenvalues = np.linalg.eigvalsh(curvature)
    positive = bool(eigenvalues[0] > _DEGENERATE_CURVATURE * max(eigenvalues[-1], 0.0))
    factors = _loss_factors(G, dG)
    weights = np.linalg.solve(curvature, np.eye(len(curvature)))
    weights = (weights + weights.T) / 2

    def quadratic(gamma: np.ndarray) -> float:
        return _isserlis_pairs(weights, factors, gamma)

    return float(long_run_sum(quadratic, lags_)), positive


def _multi_step_term(G: np.ndarray, second_moment: np.ndarray, lags_: LagCovariances) -> float:
    """v_MS = sum_τ tr(Σ_zz^{-1} Γ_zz) tr(Γ_ee) + tr(Γ_ez Σ_zz^{-1} Γ_ze), e = Y - G_MS z."""
    d_z = G.shape[1]
    inverse = np.linalg.solve(second_moment[:d_z, :d_z], np.eye(d_z))
    residual_map = np.hstack([-G, np.eye(G.shape[0])])

    def quadratic(gamma: np.ndarray) -> float:
        ee = residual_map @ gamma @ residual_map.T
        ez = residual_map @ gamma[:, :d_z]
        ze = gamma[:d_z] @ residual_map.T
        return float(
            np.trace(inverse @ gamma[:d_z, :d_z]) * np.trace(ee) + np.trace(ez @ inverse @ ze)
        )

    return float(long_run_sum(quadratic, lags_))


def lagged_constants(system: LinearSystem, horizon: int, lags: int) -> LaggedConstants:
    """B(X) and v_X at p lags for X in {SS, I, MS}: stationary start, mean known.

    See the module docstring for the setting and the derivation.

    Parameters
    ----------
    system : LinearSystem
        Any system of eq. (1) (well specified or not, with or without inputs, any d_y).
    horizon : int
        H >= 1.
    lags : int
        p >= 1.

    Returns
    -------
    LaggedConstants
        B(X), v_X, whether each limit converged, and the population predictors.

    Examples
    --------
    The misspecified system of Section IV-B at H = 3 with p = 2 lags: the biases fall from
    SS to MS and the reducible errors rise:

    >>> import msbook as ms
    >>> from msbook.theory.lagged import lagged_constants
    >>> constants = lagged_constants(ms.misspecified_system(0.5), 3, 2)
    >>> {name: round(value, 4) for name, value in constants.bias.items()}
    {'SS': 16.7301, 'I': 16.7284, 'MS': 16.7256}
    >>> {name: round(value, 3) for name, value in constants.reducible_error.items()}
    {'SS': 31.508, 'I': 36.961, 'MS': 44.282}
    >>> constants.converged
    {'SS': True, 'I': True, 'MS': True}
    """
    horizon, lags = check_horizon(horizon), _check_lags(lags)
    d_y, d_u = system.output_dim, system.input_dim
    lags_ = lagged_lag_covariances(system, horizon, lags)
    sigma = lags_.explicit[0]
    least_squares = lagged_predictors(sigma, d_y, d_u, horizon, lags)
    fit = intermediate_lagged_fit(
        sigma,
        d_y,
        d_u,
        horizon,
        lags,
        _POPULATION_MAX_STEPS,
        POPULATION_LAGGED_TOLERANCE,
        derivatives="exact",
    )
    predictors = {
        "SS": least_squares.predictors["SS"],
        "I": fit.G,
        "MS": least_squares.predictors["MS"],
    }
    bias = {name: float(multistep_loss(G, sigma)) for name, G in predictors.items()}
    intermediate, positive = _intermediate_term(
        np.concatenate([fit.A, fit.B], axis=1), sigma, lags_, horizon, lags
    )
    single_step = np.concatenate([least_squares.A, least_squares.B], axis=1)
    reducible = {
        "SS": _single_step_term(single_step, sigma, lags_, horizon, lags),
        "I": intermediate,
        "MS": _multi_step_term(predictors["MS"], sigma, lags_),
    }
    converged = {"SS": True, "I": bool(fit.converged) and positive, "MS": True}
    return LaggedConstants(bias, reducible, converged, predictors)


LAGGED_ASSUMPTIONS = (
    "the p-lag theory (msbook.theory.lagged): stationary start, the mean known; it leaves out "
    "the term of the windows' own means, which the advice at p = 1 includes"
)
"""What the advice at p > 1 lags assumes (``assumptions`` of :func:`lagged_advice`)."""


def lagged_advice(system: LinearSystem, horizon: int, length: int, lags: int) -> dict:
    """The advice at N for the predictors at p lags: B(X) + v_X / N of :func:`lagged_constants`.

    :meth:`msbook.theory.advice.Advice.to_json` of an :class:`~msbook.theory.advice.Advice`
    made from the p-lag constants, with "lags": ``expected_loss`` B(X) + v_X / N, ``best`` and
    ``tied_with`` by the rules of :func:`msbook.theory.advice.advise`, ``crossovers``
    N*(X->Y) (:func:`msbook.theory.finite_sample.crossover_lengths`), no start-up term
    (stationary start) and no ``reliable_length`` (calibrated at p = 1 only). The window
    mean's term is left out (``assumptions``); an unconverged limit of I is left out of
    ``best``.

    Parameters
    ----------
    system : LinearSystem
        The system.
    horizon : int
        H.
    length : int
        N.
    lags : int
        p.

    Returns
    -------
    dict
        The advice's JSON, with "lags".

    Examples
    --------
    >>> import msbook as ms
    >>> from msbook.theory.lagged import lagged_advice
    >>> report = lagged_advice(ms.misspecified_system(0.5), 3, 500, 2)
    >>> report["lags"], report["best"] in ("SS", "I", "MS")
    (2, True)
    """
    constants = lagged_constants(system, horizon, lags)
    converged = constants.converged
    ok = [x for x in ESTIMATORS if converged[x]]
    expected = {x: constants.bias[x] + constants.reducible_error[x] / length for x in ESTIMATORS}
    best = best_predictor({x: expected[x] for x in ok})[0]
    compared = {x: expected[x] for x in ok}
    slack = tie_slack(compared, {x: constants.reducible_error[x] for x in ok}, length)
    crossings = crossover_lengths(
        {x: constants.bias[x] for x in ok}, {x: constants.reducible_error[x] for x in ok}
    )

    def per_estimator(values: dict[str, float]) -> dict[str, float | None]:
        return {x: float(values[x]) if converged[x] else None for x in ESTIMATORS}

    notes = (
        []
        if len(ok) == len(ESTIMATORS)
        else ["the population fit of I did not converge: I is left out of best"]
    )
    advice = Advice(
        setting="well-specified" if system.is_well_specified else "misspecified",
        horizon=int(horizon),
        length=int(length),
        start="stationary",
        well_specified=bool(system.is_well_specified),
        bias=per_estimator(constants.bias),
        reducible_error=per_estimator(constants.reducible_error),
        expected_loss=per_estimator(expected),
        regret=per_estimator({x: expected[x] - expected[best] for x in ESTIMATORS}),
        best=best,
        tied_with=tuple(tied_predictors(compared, best, slack)),
        crossovers={pair_key(*pair): float(value) for pair, value in crossings.items()},
        best_by_length=(),
        reliable_length=None,
        converged=dict(converged),
        start_up_term=per_estimator(dict.fromkeys(ESTIMATORS, 0.0)),
        warnings=(),
        notes=tuple(notes),
        assumptions=LAGGED_ASSUMPTIONS,
    )
    return {**advice.to_json(), "lags": int(lags)}
