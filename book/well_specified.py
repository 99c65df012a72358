# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# (chapter-well-specified)=
# # The well-specified setting
#
# This chapter re-derives Section III of the paper: the system is **fully observed**
# ($C = I$, $D_v = 0$, so $y_t = x_t$), the model class contains the truth, and the only
# source of prediction error beyond the noise floor is estimation error. We derive the
# asymptotic excess loss of the three predictors (Props. III.1–III.3), check each closed form
# against a Monte Carlo run in this notebook, check the ordering of Prop. III.4, reproduce
# Fig. 1 at reduced scale, and contrast the scalar system with the paper's 2-D system.

# %%
import matplotlib.pyplot as plt
import numpy as np
from myst_nb import glue

import msbook as ms
from msbook.book import (
    efficiency_ratio_by_a,
    live_explorer,
    precompute_explorer,
    well_specified_explorer,
    well_specified_panels,
)

FIG1 = ms.FIGURE_SETTINGS["fig1"]  # a, H, N grid and datasets: msbook.experiments.figure_settings
HORIZON, A_VALUES = FIG1.horizon, FIG1.parameters

# %% [markdown]
# ## The system and the loss
#
# The system is eq. (1) of the paper with $y_t = x_t$:
#
# $$x_{t+1} = A x_t + B u_t + B_w w_t, \qquad u_t, w_t \overset{iid}{\sim} \mathcal N(0, I),
# \qquad x_0 = 0,$$
#
# and the numerical example of Section III-C is
# $A = \begin{bmatrix} a & 1 \\ 0 & 0.75 \end{bmatrix}$, $B = \begin{bmatrix} 0 \\ 1 \end{bmatrix}$,
# $B_w = I_2$. An $H$-step predictor is a matrix $G$ acting on the regressor
# $z_t = [x_t; u_t; \dots; u_{t+H-1}]$. Rolling the dynamics out $H$ steps gives
#
# $$x_{t+1:t+H} = G^\star z_t + \Gamma_w w_{t:t+H-1}, \qquad
# G^\star = \begin{bmatrix} A & B \\ A^2 & AB & B \\ \vdots & & & \ddots \\ A^H & A^{H-1}B & \cdots & & B \end{bmatrix},
# \qquad
# \Gamma_w = \begin{bmatrix} B_w \\ A B_w & B_w \\ \vdots & & \ddots \\ A^{H-1}B_w & \cdots & & B_w \end{bmatrix}.$$
#
# The future noise $w_{t:t+H-1}$ is independent of $z_t$ (the state depends only on past
# noise, and inputs are independent of everything), so the cross term vanishes and the
# population loss splits into a reducible and an irreducible part:
#
# $$L(G) = \bar{\mathbf E}\,\|x_{t+1:t+H} - G z_t\|^2
#   = \|(G - G^\star)\Sigma_z^{1/2}\|_F^2 + \|\Gamma_w\|_F^2,
# \qquad \Sigma_z = \operatorname{diag}(\Sigma_x, I_{H d_u}),$$
#
# where $\Sigma_x = A\Sigma_x A^\top + BB^\top + B_wB_w^\top$ is the stationary state
# covariance. `msbook` computes $G^\star$ (`true_predictor`), $\Gamma_w$ (`noise_response`),
# $\Sigma_x$ (`stationary_state_covariance`, a discrete Lyapunov solve) and $\Sigma_z$
# (`regressor_covariance`).
#
# **Check.** For an arbitrary predictor $G$ we compare this formula with the empirical mean
# squared $H$-step error on long independent evaluation rollouts started from the
# stationary distribution.

# %%
system = ms.well_specified_system(0.5)
G_star = ms.true_predictor(system.A, system.B, HORIZON)
sigma_z = ms.regressor_covariance(system, HORIZON)
gamma_w = ms.noise_response(system.A, system.Bw, HORIZON)
rng = ms.random_generator(0)
G_test = G_star + 0.05 * rng.standard_normal(G_star.shape)
closed_form_loss = float(ms.excess_loss(G_test, G_star, sigma_z)) + np.sum(gamma_w**2)
mean_loss, se_loss = ms.loss_by_rollouts(system, G_test, HORIZON, ms.random_key(7), 64, 20_000)
print(f"closed form L(G) = {closed_form_loss:.3f}; simulation {mean_loss:.3f} ± {se_loss:.3f}")
ms.assert_agrees(mean_loss, closed_form_loss, se_loss, "L(G) by rollouts", within=4)

# %% [markdown]
# ## How the Monte Carlo is computed
#
# All three estimators depend on a dataset only through Gram matrices. For the $H$-step
# regression with $n = N - H$ samples,
#
# $$\hat G^{MS}_N = S_{Yz} S_{zz}^{-1}, \qquad S_{zz} = \sum_{t=1}^{N-H} z_t z_t^\top, \quad
# S_{Yz} = \sum_{t=1}^{N-H} x_{t+1:t+H}\, z_t^\top,$$
#
# and the single-step fit is the same with $H = 1$. For one trajectory of length $N_{\max}$ the
# Gram matrices at every $N$ of a grid are prefix sums, so a whole curve $N \mapsto \hat G_N$
# costs about one pass over the data (`msbook.models.grams`). The excess loss of each estimate is
# then exact, $\|(\hat G_N - G^\star)\Sigma_z^{1/2}\|_F^2$, with no evaluation rollouts. The
# intermediate predictor is fitted by Levenberg–Marquardt-damped Newton steps from the SS
# estimate (`msbook.fit.estimators`); each fit reports whether it converged.
#
# We run the Monte Carlo once per value of $a$ and reuse it for every check below and for Fig. 1.

# %%
MC_DATASETS, MC_LENGTHS = FIG1.datasets["chapter"], FIG1.lengths("chapter")
MC_SEED = ms.shifted_seed(FIG1.chapter_seed)
monte_carlo = {
    a: ms.loss_curves(ms.well_specified_system(a), HORIZON, MC_LENGTHS, MC_DATASETS, seed=MC_SEED)
    for a in A_VALUES
}
for a, curves in monte_carlo.items():
    failed = ~curves.converged
    where = sorted(set(curves.lengths[np.nonzero(failed)[1]].tolist()))
    print(f"a = {a}: {failed.sum()} of {failed.size} fits of I did not converge (at N in {where})")

# %% [markdown]
# Fits of I that do not converge are reported, not hidden (the lines above count them, with the
# $N$ at which they occur), and are kept in the averages, as the paper's Adam runs would be.
#
# To compare a Monte Carlo average with a limit $\lim_N N\,\mathbf E[\cdot]$ we must mind the
# finite-$N$ bias: $N\,\mathbf E[L(\hat G_N) - L(G^\star)] = c + b/N + o(1/N)$. We therefore
# fit $c + b/N$ to each dataset's curve over $N \ge 200$ and average the intercepts over
# datasets; the standard error comes from the spread of the per-dataset intercepts, which
# are independent across datasets (`LossCurves.extrapolated`). A check passes when the
# closed form is within 3.5 standard errors.


# %%
def check_against_monte_carlo(name, closed_forms, min_length=200):
    """Assert that the extrapolated Monte Carlo matches each closed form; print the table."""
    for a, curves in monte_carlo.items():
        estimate, standard_error = curves.extrapolated(name, min_length)
        z = ms.assert_agrees(
            estimate, closed_forms[a], standard_error, f"{name} at a = {a}", within=3.5
        )
        print(
            f"a = {a}: closed form {closed_forms[a]:8.2f}   "
            f"Monte Carlo {estimate:8.2f} ± {standard_error:5.2f}   (z = {z:+.2f})"
        )


# %% [markdown]
# (prop-iii-1)=
# ## Prop. III.1: the multi-step predictor
#
# > **Proposition III.1.** $\lim_{N\to\infty} N\,\mathbf E\|(\hat G^{MS}_N - G^\star)\Sigma_z^{1/2}\|_F^2
# > = \operatorname{tr}\big(\Gamma_w ((M_{MS} + H d_u I_H)\otimes I)\Gamma_w^\top\big)$, with
# > $M_{MS}^{ij} = \operatorname{tr}(A^{|i-j|})$.
#
# **Derivation.** Write $W_t = w_{t:t+H-1}$. The normal equations give
# $\hat G^{MS}_N - G^\star = \big(\sum_t \Gamma_w W_t z_t^\top\big) S_{zz}^{-1}$, and
# $S_{zz}/N \to \Sigma_z$, so
#
# $$N\,\mathbf E\|(\hat G^{MS}_N - G^\star)\Sigma_z^{1/2}\|_F^2 \to
# \lim_N \frac1N \sum_{t,k} \mathbf E\,\operatorname{tr}\big(\Gamma_w W_t\, z_t^\top \Sigma_z^{-1} z_k\, W_k^\top \Gamma_w^\top\big).$$
#
# All variables are jointly Gaussian with mean zero, so by Isserlis' theorem {cite}`isserlis1918formula` the fourth
# moment is a sum over the three pairings. $\mathbf E[W_t z_t^\top] = 0$ (future noise),
# and $\mathbf E[W_t z_k^\top]\,\mathbf E[z_t W_k^\top]$ vanishes because the first factor
# needs $t < k$ and the second $t > k$. Only $\mathbf E[W_t W_k^\top]\,\mathbf E[z_t^\top\Sigma_z^{-1}z_k]$
# survives. For a lag $m = t - k$, $\mathbf E[W_t W_k^\top] = U_m \otimes I$ with $U_m$ the
# $m$-th shifted identity (zero for $|m| \ge H$), and
# $\mathbf E[z_t^\top \Sigma_z^{-1} z_k] = \operatorname{tr}(\Sigma_z^{-1} R_z(m))$, which
# is $\operatorname{tr}(A^{|m|})$ for $m \neq 0$ (the input blocks of $z_t$ and $z_k$ are
# uncorrelated on the diagonal) and $d_x + H d_u$ for $m = 0$. Each lag occurs about $N$
# times, and summing over $|m| < H$ assembles $M_{MS} + H d_u I_H$ (Lemma A.1 of the paper).
#
# **Code.** `asymptotics.multi_step_reducible_error` is the paper's formula;
# `asymptotics.multi_step_reducible_error_sandwich` is the direct route,
# $\sum_{|m|<H}\operatorname{tr}(\Sigma_z^{-1}R_z(m))\operatorname{tr}(\Gamma_w C_m\Gamma_w^\top)$,
# with the lagged covariances $R_z(m) = \mathbf E[z_t z_{t+m}^\top]$ built block by block
# (`moments.regressor_cross_covariance`). The two must agree to rounding error.

# %%
# NBVAL_CHECK_OUTPUT
multi_step = {}
for a in A_VALUES:
    sys_a = ms.well_specified_system(a)
    multi_step[a] = ms.multi_step_reducible_error(sys_a, HORIZON)
    sandwich = ms.multi_step_reducible_error_sandwich(sys_a, HORIZON)
    assert np.isclose(multi_step[a], sandwich, rtol=1e-10)
    print(f"MS, a = {a}, H = {HORIZON}: {multi_step[a]:.6g}")

# %%
check_against_monte_carlo("MS", multi_step)

# %% [markdown]
# (prop-iii-2)=
# ## Prop. III.2: the single-step predictor rolled out
#
# **Linearisation.** Let $\Delta = [\hat G_y - A,\ \hat G_u - B]$. The rolled-out forecast
# obeys $\hat x_{t+k} = \hat G_y \hat x_{t+k-1} + \hat G_u u_{t+k-1}$, so its first-order
# error $\delta_k$ satisfies $\delta_k = A\delta_{k-1} + \Delta\,[\bar x_{t+k-1}; u_{t+k-1}]$,
# where $\bar x_{t+j}$ is the noise-free forecast. Stacking,
#
# $$\hat G^{SS}_N - G^\star = \Gamma\,(I_H \otimes \Delta)\,F + O(\|\Delta\|^2),$$
#
# with the paper's matrices displayed (`rollout.noise_transfer` is $\Gamma$,
# `rollout.predicted_state_map` is $F$):
#
# $$\Gamma = \begin{bmatrix} I & & & \\ A & I & & \\ \vdots & & \ddots & \\ A^{H-1} & \cdots & A & I\end{bmatrix},
# \qquad
# F = \begin{bmatrix} F_1 \\ \vdots \\ F_H\end{bmatrix},\quad
# F_j z_t = \xi_{t,j} = \begin{bmatrix}\bar x_{t+j-1} \\ u_{t+j-1}\end{bmatrix},\quad
# F_j = \begin{bmatrix} A^{j-1} & A^{j-2}B & \cdots & B & 0 & \cdots & 0\\
# 0 & \cdots & 0 & I_{d_u} & 0 & \cdots & 0\end{bmatrix},$$
#
# where $\bar x_{t+j-1} = A^{j-1}x_t + \sum_{i=0}^{j-2}A^{j-2-i}Bu_{t+i}$ is the noise-free
# forecast and the $I_{d_u}$ of $F_j$ sits in the $j$-th input column block. With
# $\Sigma_\xi = F\Sigma_zF^\top$, the covariance of $\xi_t = Fz_t$ with $H\times H$ blocks
# $\Sigma_{\xi,ij} = \mathbf E[\xi_{t,i}\xi_{t,j}^\top]$,
#
# $$\|(\hat G - G^\star)\Sigma_z^{1/2}\|_F^2 \approx \operatorname{vec}(\Delta)^\top \Lambda \operatorname{vec}(\Delta),
# \qquad \Lambda = L^\top(\Sigma_\xi \otimes \Gamma^\top\Gamma)L = \sum_{i,j} \Sigma_{\xi,ij} \otimes (\Gamma^\top\Gamma)_{ij},$$
#
# where $L = \sum_{i=1}^H e_i\otimes I_{d_x+d_u}\otimes e_i\otimes I_{d_x}$ is the paper's
# selection matrix, $\operatorname{vec}(I_H\otimes\Delta) = L\operatorname{vec}(\Delta)$.
# For an estimator with $N\operatorname{Var}(\operatorname{vec}\Delta) \to V$ the reducible
# error is $\operatorname{tr}(V\Lambda)$. For single-step least squares the noise $B_w w_t$ is a
# martingale difference, so $V_{SS} = \Sigma_{x,u}^{-1}\otimes B_wB_w^\top$ (Lemma A.2).
#
# **From $\operatorname{tr}(V_{SS}\Lambda)$ to $M_{SS}$.** By
# $\operatorname{tr}\big((X\otimes Y)(Z\otimes W)\big) = \operatorname{tr}(XZ)\operatorname{tr}(YW)$,
#
# $$\operatorname{tr}(V_{SS}\Lambda) = \sum_{i,j}\operatorname{tr}\big(\Sigma_{x,u}^{-1}\Sigma_{\xi,ij}\big)\,
# \operatorname{tr}\big(B_wB_w^\top(\Gamma^\top\Gamma)_{ij}\big).$$
#
# The second factor is the $(i,j)$ term of
# $\operatorname{tr}(\Gamma_w(M\otimes I)\Gamma_w^\top) = \sum_{i,j}M_{ij}\operatorname{tr}\big(B_w^\top(\Gamma^\top\Gamma)_{ji}B_w\big)$,
# because $\Gamma_w = \Gamma(I_H\otimes B_w)$. So the limit is
# $\operatorname{tr}(\Gamma_w(M\otimes I)\Gamma_w^\top)$ with
# $M_{ij} = \operatorname{tr}(\Sigma_{x,u}^{-1}\Sigma_{\xi,ij})$. Since
# $\Sigma_{x,u} = \operatorname{diag}(\Sigma_x, I_{d_u})$ (the input $u_t$ is independent of
# $x_t$), $M_{ij} = \operatorname{tr}(\Sigma_x^{-1}\mathbf E[\bar x_{t+i-1}\bar x_{t+j-1}^\top]) + d_u\,\delta_{ij}$.
# For $i\le j$, $\bar x_{t+j-1} = A^{j-i}\bar x_{t+i-1}$ plus inputs after $t+i-2$, which are
# independent of $\bar x_{t+i-1}$, and with $k = i-1$,
# $\mathbf E[\bar x_{t+k}\bar x_{t+k}^\top] = A^k\Sigma_xA^{k\top} + \sum_{\ell<k}A^\ell BB^\top A^{\ell\top}
# = \Sigma_x - \sum_{\ell<k}A^\ell B_wB_w^\top A^{\ell\top}$ (unroll
# $\Sigma_x = A\Sigma_xA^\top + BB^\top + B_wB_w^\top$ $k$ times). This is the paper's result:
#
# > **Proposition III.2.** The limit is $\operatorname{tr}\big(\Gamma_w((M_{SS} + d_u I_H)\otimes I)\Gamma_w^\top\big)$
# > with $M_{SS}^{ij} = \operatorname{tr}\big((I - \Sigma_x^{-1}\sum_{\ell=0}^{\min(i,j)-2}A^\ell B_wB_w^\top A^{\ell\top})(A^{|j-i|})^\top\big)$:
#
# the noise-free forecast keeps the input-driven variance and loses the noise-driven part.
#
# **Code.** `single_step_reducible_error` is $\operatorname{tr}(V_{SS}\Lambda)$;
# `single_step_reducible_error_paper` is the $M_{SS}$ formula. We also check the two
# routes to $\Lambda$ (our block sum and the paper's $L^\top(\cdot)L$), and that $\Lambda$ is indeed
# the second-order excess loss of a perturbed model.

# %% tags=["checks: Prop. III.2"]
# NBVAL_CHECK_OUTPUT
single_step = {}
for a in A_VALUES:
    sys_a = ms.well_specified_system(a)
    single_step[a] = ms.single_step_reducible_error(sys_a, HORIZON)
    paper_route = ms.single_step_reducible_error_paper(sys_a, HORIZON)
    assert np.isclose(single_step[a], paper_route, rtol=1e-10)
    curvature_ours = ms.loss_curvature(sys_a, HORIZON)
    curvature_paper = ms.loss_curvature_paper(sys_a, HORIZON)
    assert np.allclose(curvature_ours, curvature_paper, rtol=1e-12, atol=1e-10)
    print(f"SS, a = {a}, H = {HORIZON}: {single_step[a]:.6g}")

# %%
curvature = ms.loss_curvature(system, HORIZON)
delta = 1e-5 * rng.standard_normal((2, 3))
G_perturbed = np.asarray(
    ms.rollout_predictor(system.A + delta[:, :2], system.B + delta[:, 2:], HORIZON)
)
exact = float(ms.excess_loss(G_perturbed, G_star, sigma_z))
quadratic = delta.ravel(order="F") @ curvature @ delta.ravel(order="F")
print(f"excess loss of a perturbed model: exact {exact:.6e}, quadratic form {quadratic:.6e}")
assert np.isclose(exact, quadratic, rtol=1e-4)
check_against_monte_carlo("SS", single_step)

# %% [markdown]
# (prop-iii-3)=
# ## Prop. III.3: the single-step model fitted with the multi-step loss
#
# The intermediate predictor $\hat G^I_N = G(\hat G^I_y, \hat G^I_u)$ minimises
# $\sum_t m_t(G_y, G_u)$ with the per-time loss
# $m_t = \sum_{k=1}^H \|x_{t+k} - G_y^k x_t - \sum_{i<k} G_y^{k-1-i}G_u u_{t+i}\|^2$. It is an
# M-estimator of $\theta = \operatorname{vec}[G_y, G_u]$, so
# $N\operatorname{Var}(\hat\theta - \theta^\star) \to \mathcal H^{-1}\Sigma \mathcal H^{-1}$ with
# $\mathcal H = \bar{\mathbf E}\nabla^2_\theta m_t$ (the paper's $J$; this book keeps $J$ for the closed-loop cost) and $\Sigma$ the long-run covariance of
# $\nabla_\theta m_t$ (Lemma A.3), and the limit is $\operatorname{tr}(\mathcal H^{-1}\Sigma \mathcal H^{-1}\Lambda)$.
# The paper says only that $\mathcal H$ and $\Sigma$ "admit closed form expressions ... in the
# accompanying codebase". Here is a derivation.
#
# **The Hessian.** At the truth the residual of $m_t$ is $e_t = \Gamma_w W_t$, and by the
# linearisation above the Jacobian of the forecast is $D_t = \Gamma\,\Xi_t$ with
# $\Xi_t = [\xi_{t,1}^\top\otimes I; \dots; \xi_{t,H}^\top\otimes I]$, $\xi_t = F z_t$. So
# $\nabla_\theta m_t = -2\,\Xi_t^\top\Gamma^\top\Gamma_w W_t$ and
# $\nabla^2_\theta m_t = 2\,\Xi_t^\top\Gamma^\top\Gamma\,\Xi_t - 2\sum(\text{second derivatives})\cdot e_t$.
# The last term has mean zero because $W_t$ is independent of $z_t$. Hence
#
# $$\mathcal H = 2\sum_{i,j} \Sigma_{\xi,ij}\otimes(\Gamma^\top\Gamma)_{ij} = 2\Lambda.$$
#
# **The gradient covariance.** $\Sigma = \sum_{\tau\in\mathbb Z}\bar{\mathbf E}[\nabla m_t\,\nabla m_{t+\tau}^\top]
# = 4\sum_\tau \mathbf E[\Xi_t^\top \Gamma^\top\Gamma_w W_t W_{t+\tau}^\top\Gamma_w^\top\Gamma\,\Xi_{t+\tau}]$.
# Again by Isserlis' theorem, of the three pairings of $(z_t, W_t, W_{t+\tau}, z_{t+\tau})$
# only $(z_t, z_{t+\tau})(W_t, W_{t+\tau})$ survives: $\mathbf E[z_t W_t^\top] = 0$, and
# $\mathbf E[z_t W_{t+\tau}^\top]\ne 0$ needs $\tau < 0$ while $\mathbf E[W_t z_{t+\tau}^\top]\ne0$
# needs $\tau > 0$. The surviving term is nonzero only when the noise windows overlap,
# $|\tau| < H$:
#
# $$\Sigma = 4\sum_{|\tau|<H}\ \sum_{i,j}\big[F R_z(\tau) F^\top\big]_{ij}\otimes
# \big[\Gamma^\top\Gamma_w C_\tau\Gamma_w^\top\Gamma\big]_{ij},
# \qquad C_\tau = \mathbf E[W_tW_{t+\tau}^\top],\ R_z(\tau) = \mathbf E[z_t z_{t+\tau}^\top].$$
#
# So the limit is $\operatorname{tr}(\mathcal H^{-1}\Sigma \mathcal H^{-1}\Lambda) = \tfrac12\operatorname{tr}(\mathcal H^{-1}\Sigma)$.
# Two sanity checks: for $H = 1$ the formula must reduce to Prop. III.2 (then I = SS), and it
# must match the Monte Carlo, which is the real test of the derivation.

# %%
# NBVAL_CHECK_OUTPUT
intermediate = {
    a: ms.intermediate_reducible_error(ms.well_specified_system(a), HORIZON) for a in A_VALUES
}
for a in A_VALUES:
    print(f"I,  a = {a}, H = {HORIZON}: {intermediate[a]:.6g}")
h1 = ms.reducible_errors(system, 1)
assert np.isclose(h1["I"], h1["SS"], rtol=1e-10) and np.isclose(h1["MS"], h1["SS"], rtol=1e-10)
print(f"H = 1: SS = I = MS = {h1['SS']:.6g}")

# %%
check_against_monte_carlo("I", intermediate)

# %% [markdown]
# ### Levenberg–Marquardt against the paper's Adam
#
# The paper fits I with Adam (step $10^{-2}$) initialised at SS. With a fixed step, Adam
# hovers around the minimiser instead of converging to it; the question is whether that
# optimisation error is small next to the statistical error that Fig. 1 measures. We refit
# a subset of the datasets with Adam (2,000 steps) and compare with Levenberg–Marquardt.

# %%
adam_lengths = np.array([100, 300, 1000, 3000])
adam = ms.adam_gap(ms.well_specified_system(0.5), HORIZON, adam_lengths, 100, ms.random_key(11))
for method in adam.converged:  # Levenberg–Marquardt, then Adam
    print(
        f"{method:>20}: converged {adam.converged[method]:6.1%}, "
        f"median gradient norm {adam.median_gradient_norm[method]:.1e}"
    )
gap, gap_se, level, level_se = adam[3:]
for length, g, g_se, value in zip(adam_lengths, gap, gap_se, level, strict=True):
    print(
        f"N = {length:5d}: mean |N·excess(Adam) − N·excess(LM)| = {g:.2f} ± {g_se:.2f}  "
        f"(N·excess ≈ {value:.0f})"
    )
# what the text below says, asserted: at every N the gap is below 10 % of N·excess, by more
# than 3 standard errors of the gap
adam_percent = float(np.max(100 * gap / level))
for length, g, g_se, value in zip(adam_lengths, gap, gap_se, level, strict=True):
    ms.assert_exceeds(0.1 * value - g, g_se, f"Adam's gap below 10 % of N·excess at N = {length}")

# %% tags=["remove-cell"]
glue("ss_constant", float(single_step[0.5]), display=False)
glue("ms_constant", float(multi_step[0.5]), display=False)
glue("adam_percent", adam_percent, display=False)
glue("adam_gap", float(gap.max()), display=False)
glue("adam_se", float(level_se.min()), display=False)

# %% [markdown]
# Adam with the paper's step size rarely meets a strict gradient tolerance. The excess loss it
# reaches differs from the exact minimiser's by at most {glue:text}`adam_percent:.1f` % of the
# plotted quantity over these $N$, and by less than 10 % at every $N$ with a margin of three
# standard errors (asserted above), so Fig. 1's curves are not distorted by its optimiser. The
# gap is not negligible next to the Monte Carlo noise, though: its mean is at most
# {glue:text}`adam_gap:.2f`, against standard errors of $N\cdot$excess of at least
# {glue:text}`adam_se:.1f` over these datasets. Nothing in a fixed-step Adam makes its
# optimisation error shrink as $N$ grows, while the statistical error does, so at $N$ far beyond
# the paper's it could matter. The Levenberg–Marquardt fit is exact to rounding and much
# cheaper, which is why the book uses it.
#
# (prop-iii-4)=
# ## Prop. III.4: the ordering SS ≤ I ≤ MS
#
# > **Proposition III.4.** For every fully observed system, the three limits obey SS ≤ I ≤ MS.
#
# **Why.** *First inequality* (assuming Gaussian noise and $B_wB_w^\top\succ 0$, so that the
# likelihood is non-degenerate; the random systems of the check below meet both): with Gaussian noise, single-step least squares is the maximum
# likelihood estimator of $(A, B)$, and $V_{SS} = \Sigma_{x,u}^{-1}\otimes B_wB_w^\top$ is the
# inverse Fisher information; I is another consistent M-estimator of the same parameter, so
# $\mathcal H^{-1}\Sigma \mathcal H^{-1}\succeq V_{SS}$ (Cramér–Rao), and since $\Lambda\succeq 0$,
# $\operatorname{tr}(V_{SS}\Lambda)\le\operatorname{tr}(\mathcal H^{-1}\Sigma \mathcal H^{-1}\Lambda)$.
# **Intuition for the first inequality.** I optimises the very loss it is scored by, yet it
# is less efficient than SS. Its loss sums the $H$ residual rows of $Y_t - Gz_t$ with equal
# weights, but at the truth those rows are $\Gamma_wW_t$: row $k$ carries the $k$ noises
# $w_t,\dots,w_{t+k-1}$, so the rows are strongly correlated and their variances grow with
# $k$. The unweighted multi-step fit counts each noise several times and leans on the
# noisiest, far-ahead rows; the single-step fit uses each innovation once, in the one row
# where it enters alone, which under Gaussian noise is the efficient use of the data.
#
# *Second inequality:* the multi-step loss equals $\|(\beta - \hat\beta^{MS})\|^2_{\hat Q}$
# plus a constant, with $\hat Q = S_{zz}\otimes I$, so $\hat\beta^I$ is the $\hat Q$-projection
# of $\hat\beta^{MS}$ onto the rolled-out manifold. Asymptotically this is a projection onto
# its tangent space at $\beta^\star$ in the same norm, $Q = \Sigma_z\otimes I$, in which the
# excess loss is measured, and a projection cannot increase a norm (Lemma A.4, via
# constrained least squares).
#
# **Check.** Random stable systems with several inputs and $B_w\neq I$ (the test suite runs the
# same check with `hypothesis`).

# %%
ordering = ms.ordering_on_random_systems(ms.random_generator(4), n_systems=150)
slack = 1 + 1e-9
for errors in ordering:
    assert errors["SS"] <= errors["I"] * slack and errors["I"] <= errors["MS"] * slack, errors
print(f"SS <= I <= MS held on all {len(ordering)} random systems")

# %% [markdown]
# (fig-1)=
# ## Fig. 1 at reduced scale
#
# The paper's Fig. 1 plots $N\,\mathbf E[L(\hat f_H)]$ for $a = 0.5, 0.75, 0.9$ and $H = 5$,
# converging to the three constants; what converges is the *excess* loss
# $N\,\mathbf E[L(\hat G_N) - L(G^\star)]$ ({ref}`the erratum <erratum-fig-1>`), plotted here.

# %%
scale_note = (
    f"Reduced scale: {MC_DATASETS} datasets, {MC_LENGTHS.size} values of N from {MC_LENGTHS.min()} "
    f"to {MC_LENGTHS.max()}, seed {MC_SEED}. "
    "The paper uses 2,500 datasets and every N up to 3,000."
)
panels = [
    (a, monte_carlo[a], {"SS": single_step[a], "I": intermediate[a], "MS": multi_step[a]})
    for a in A_VALUES
]
figure = ms.plot.reducible_error_convergence(panels, note=scale_note)
glue("fig1", figure, display=False)  # shown, numbered and captioned below
plt.close(figure)

# %% [markdown]
# ```{glue:figure} fig1
# :name: "figure-fig1"
#
# **The paper's Fig. 1 at reduced scale.** $N\,\mathbf E[L(\hat G_N) - L(G^\star)]$, the scaled *excess* loss (see {ref}`the erratum <erratum-fig-1>`), of SS, I and MS against $N$ for $a = 0.5, 0.75, 0.9$ and $H = 5$. Bands: ±1 standard error over datasets; dashed: the closed forms of Props. III.1–III.3.
# ```
#
# ```{note}
# The figure is at the reduced scale of its note, so that the chapter executes in under a
# minute; the same functions run the paper's scale unchanged, e.g.
# `loss_curves(well_specified_system(0.9), 5, length_grid(20, 3000, 200), 2500, seed=0, progress=True)`
# followed by `ms.plot.reducible_error_convergence`.
# ```
#
# As in the paper, for each $a$ the SS curve settles lowest, then I, then MS, and the gap
# between them does not close as $a$ grows. All three limits grow with $a$.
#
# ## The scalar system against the 2-D system
#
# For the scalar system $x_{t+1} = a x_t + w_t$ without inputs, the two matrices of
# Props. III.1–III.2 become $M_{SS}^{ij} = a^{i+j-2}$ and $M_{MS}^{ij} = a^{|i-j|}$. As
# $|a|\to1$ both tend to the all-ones matrix, so the gap between SS and MS — and, by
# Prop. III.4, I in between — vanishes. In the 2-D system the second eigenvalue stays at
# $0.75$ when $a\to1$, and the gap persists, which is what Fig. 1 shows.

# %%
# NBVAL_CHECK_OUTPUT
index = np.arange(HORIZON)
for a in (0.5, 0.9, 0.99):
    scalar = ms.scalar_system(a)
    m_ss, m_ms = ms.single_step_matrix(scalar, HORIZON), ms.multi_step_matrix(scalar, HORIZON)
    assert np.allclose(m_ss, a ** np.add.outer(index, index))
    assert np.allclose(m_ms, a ** np.abs(np.subtract.outer(index, index)))
    ratio = {
        label: ms.single_step_reducible_error(candidate, HORIZON)
        / ms.multi_step_reducible_error(candidate, HORIZON)
        for label, candidate in (("scalar", scalar), ("2-D", ms.well_specified_system(a)))
    }
    print(
        f"a = {a}: max|M_MS - M_SS| = {np.abs(m_ms - m_ss).max():.6g}; "
        f"SS/MS scalar {ratio['scalar']:.6g}, 2-D {ratio['2-D']:.6g}"
    )

# %% [markdown]
# **The gap, in general and as $H$ grows.** Subtracting Prop. III.2 from Prop. III.1, the MS
# constant is the SS constant plus
#
# $$\operatorname{tr}\big(\Gamma_w((M_{MS} - M_{SS} + (H-1)d_uI_H)\otimes I)\Gamma_w^\top\big),\qquad
# (M_{MS} - M_{SS})_{ij} = \operatorname{tr}\Big(\Sigma_x^{-1}\sum_{\ell=0}^{\min(i,j)-2}A^\ell B_wB_w^\top A^{\ell\top}(A^{|j-i|})^\top\Big),$$
#
# the noise variance that SS's noise-free forecast discards, plus $(H-1)d_u$ for the input
# columns that MS estimates in each row and SS does not (`asymptotics.efficiency_gap_matrix`,
# `asymptotics.multi_step_efficiency_gap`; the cell below checks them against the difference of
# the two closed forms). For the scalar system,
# $(M_{MS} - M_{SS})_{ij} = a^{|i-j|}(1 - a^{2(\min(i,j)-1)})$ and
# $(\Gamma_w^\top\Gamma_w)_{ij} = a^{|i-j|}(1 - a^{2(H-\max(i,j)+1)})/(1-a^2)$. For $a\ge0$ every
# term is nonnegative and grows with $H$, so the gap grows with every added step; away from the
# corners each step adds $\sum_m a^{2|m|}/(1-a^2)$, so the gap grows **linearly** in $H$ with
# slope $(1+a^2)/(1-a^2)^2$ (`asymptotics.scalar_gap_slope`), while the SS constant,
# $\sum_{k\le H}k^2a^{2(k-1)}$, stays below $(1+a^2)/(1-a^2)^3$. At a fixed $H$ the gap vanishes
# as $a\to1$; at a fixed $a$ it grows without bound in $H$: the order of the two limits matters.

# %%
# NBVAL_CHECK_OUTPUT
for a in (0.5, 0.9):
    scalar = ms.scalar_system(a)
    gaps = {}
    for horizon in (5, 20, 79, 80):
        gaps[horizon] = ms.multi_step_efficiency_gap(scalar, horizon)
        difference = ms.multi_step_reducible_error(scalar, horizon)
        difference -= ms.single_step_reducible_error(scalar, horizon)
        assert np.isclose(gaps[horizon], difference, rtol=1e-9)
    slope = gaps[80] - gaps[79]
    assert np.isclose(slope, ms.scalar_gap_slope(a), rtol=1e-4)
    assert gaps[5] < gaps[20] < gaps[80]
    print(
        f"a = {a}: gap at H = 5, 20, 80: {gaps[5]:.4f}, {gaps[20]:.4f}, {gaps[80]:.3f}; "
        f"slope {slope:.4f} (limit {ms.scalar_gap_slope(a):.4f})"
    )

# %%
fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
scalar = ms.scalar_system(0.9)
matrices = (ms.single_step_matrix(scalar, 8), ms.multi_step_matrix(scalar, 8))
for ax, matrix, title in zip(axes[:2], matrices, ("$M_{SS}$", "$M_{MS}$"), strict=True):
    image = ax.imshow(matrix, vmin=0, vmax=1, cmap="viridis")
    ax.set_title(f"{title}, scalar, $a = 0.9$")
    ax.set_xticks([]), ax.set_yticks([])
fig.colorbar(image, ax=axes[:2], shrink=0.8)
a_grid = np.linspace(0, 0.99, 60)
ratios = efficiency_ratio_by_a(a_grid, HORIZON)
axes[2].plot(a_grid, ratios["scalar"], label="scalar")
axes[2].plot(a_grid, ratios["2-D"], label="2-D (Fig. 1)")
axes[2].set_xlabel("$a$"), axes[2].set_ylabel("SS / MS"), axes[2].set_ylim(0, 1.05)
axes[2].set_title(f"efficiency ratio, $H = {HORIZON}$")
axes[2].legend()
glue("efficiency", fig, display=False)  # shown, numbered and captioned below
plt.close(fig)

# %% [markdown]
# ```{glue:figure} efficiency
# :name: "figure-efficiency"
#
# $M_{SS}$ and $M_{MS}$ for the scalar system ($a = 0.9$, $H = 8$), and the efficiency ratio $R_{SS}/R_{MS}$ of the reducible errors against $a$ at $H = 5$, for the scalar and the 2-D system.
# ```
#
# $M_{SS}$ decays away from the top-left corner while $M_{MS}$ decays away from the diagonal,
# which is the paper's heuristic for why SS wins most for very stable systems. The ratio SS/MS
# climbs towards 1 for the scalar system as $a\to1$ but stays far below 1 for the 2-D system.
#
# ## Explore: vary $a$ and $H$
#
# Left: the three limits for horizons $1,\dots,H$; right: the efficiency ratio SS/MS against
# $a$ at horizon $H$, scalar against 2-D. Directly below, the sliders step through a grid fixed
# when the book is built; the live `interact` further down recomputes the closed forms for any
# value in Jupyter ({ref}`two versions of the sliders <sliders>`).

# %%
precompute_explorer(
    lambda a, H: well_specified_panels(well_specified_explorer(a, H)),
    [0.1, 0.3, 0.5, 0.7, 0.8, 0.9, 0.95],
    [1, 2, 5, 10, 15, 20],
    initial=(0.5, 5),
    alt="closed-form reducible errors and the SS/MS efficiency ratio",
)

# %% tags=["remove-output"]
live_explorer(
    lambda a, H: well_specified_panels(well_specified_explorer(a, H)),
    first=("a", 0.5, -0.95, 0.98, 0.01),
    horizon=(5, 1, 20),
)

# %% [markdown]
# ## Notes on the paper's text
#
# (erratum-fig-1)=
# ```{admonition} Erratum (minor): what Fig. 1 plots
# :class: warning
# The caption and Section III-C speak of $N\,\mathbf E[L(\hat f_H)]$, but
# $L(\hat f_H)\to\|\Gamma_w\|_F^2>0$, so $N\,\mathbf E[L]$ diverges; the curves that converge
# to the constants of Props. III.1–III.3 are $N\,\mathbf E[L(\hat G_N) - L(G^\star)]$, the
# reducible part. The constants themselves are confirmed: for $a = 0.5$, $H = 5$ they are
# SS = {glue:text}`ss_constant:.2f` and MS = {glue:text}`ms_constant:.2f`, matching both the paper's formulas and the Monte Carlo above.
# ```
#
# (appendix-typos)=
# ```{admonition} Typos in the appendix (no effect on results)
# :class: note
# * Lemma A.1, case $t = k$: the result should read $\operatorname{tr}(\Gamma_w(d_x + Hd_u)\Gamma_w^\top)$ (a transpose is missing).
# * Lemma A.2, eq. (proof II.2 one step var): $N\operatorname{vec}(\cdot)^\top\operatorname{vec}(\cdot)$ is a scalar; the outer product $N\operatorname{vec}(\cdot)\operatorname{vec}(\cdot)^\top$ is meant.
# * Eq. (jacobian) sums over $\tau\ge -t$; the long-run covariance is a sum over all $\tau\in\mathbb Z$, and only $|\tau|<H$ contribute (derived above).
# * Lemma A.4 calls $R$ "full row rank", but $R$ has more rows than columns; full *column* rank is what the projection argument needs.
# ```
#
# The derivation of $\mathcal H$ and $\Sigma$ above is ours (the paper defers them to code that is not
# public); its agreement with the Monte Carlo at three values of $a$, and in the test suite on
# a system with two inputs and $B_w\neq I$, is the evidence that it is right.
