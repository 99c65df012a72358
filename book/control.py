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
# (chapter-control)=
# # Control with learned predictors
#
# This chapter re-derives Section V of the paper: each learned $H$-step predictor is turned
# into a certainty-equivalent model predictive controller, and the controller is judged by
# the closed loop it produces on the true system. We derive the MPC gain $K_H(\hat G)$, the
# exact closed-loop cost, and Prop. V.1; reproduce Fig. 4 (well-specified cost against $N$)
# and Fig. 5 (misspecified closed-loop spectral radius against $N$) at reduced scale; add
# the fraction of datasets whose controller stabilises; and check the paper's claims about
# Fig. 5 at small $N$, large $N$ and in the population limit.

# %%

import matplotlib.pyplot as plt
import numpy as np
from myst_nb import glue

import msbook as ms
from msbook.book import control_explorer, control_panels, live_explorer, precompute_explorer

FIG4, FIG5 = ms.FIGURE_SETTINGS["fig4"], ms.FIGURE_SETTINGS["fig5"]
HORIZON = FIG4.horizon

# %% [markdown]
# ## The MPC gain
#
# Write the predictor as $\hat G = [\Theta_y\ |\ \Theta_U]$ with $\Theta_y$ acting on $y_t$ and $\Theta_U$ on
# $U = u_{t:t+H-1}$. The planned cost is
# $\sum_{i=1}^H\|\hat y_{t+i}\|^2 + \|u_{t+i-1}\|^2 = \|Py_t + QU\|^2 + \|U\|^2$, a strictly
# convex quadratic in $U$; setting its gradient $2\Theta_U^\top(\Theta_y y_t + \Theta_U U) + 2U$ to zero gives
#
# $$U = K_H(\hat G)\,y_t, \qquad K_H(\hat G) = -(\Theta_U^\top \Theta_U + I)^{-1}\Theta_U^\top \Theta_y,$$
#
# and the controller applies only the first input, $u_t = K(\hat G)\,y_t$ with $K(\hat G)$ the
# first $d_u$ rows of $K_H(\hat G)$ (`control.mpc_gain`, `control.feedback_gain`).
#
# ## The closed loop and its cost
#
# With $u_t = Ky_t$ and $y_t = Cx_t + D_vv_t$ the loop is
# $x_{t+1} = (A + BKC)x_t + BKD_vv_t + B_ww_t$. If $\rho(A + BKC) < 1$ its stationary
# covariance solves $\Sigma_K = (A+BKC)\Sigma_K(A+BKC)^\top + B_wB_w^\top + BKD_vD_v^\top K^\top B^\top$
# and, since $u_t^\top u_t = y_t^\top K^\top K y_t$,
#
# $$J(K) = \lim_{t\to\infty}\mathbf E[y_t^\top y_t + u_t^\top u_t] = \operatorname{tr}\big((I + K^\top K)(C\Sigma C^\top + D_vD_v^\top)\big).$$
#
# ```{note}
# **Normalisation.** The paper writes $J = \limsup_T\mathbf E\sum_{t\le T}(y_t^\top y_t + u_t^\top u_t)$,
# which is infinite for every controller, because the noise never stops. This book uses the
# *average* cost above (the sum divided by $T$), the standard infinite-horizon LQG criterion.
# Unstable loops get $J = \infty$. The **clipped cost**, used wherever a mean over datasets is
# taken, is the soft minimum
#
# $$\tilde J = -\log\big(e^{-J} + e^{-M}\big) = \min(J, M) - \log\big(1 + e^{-|J - M|}\big),$$
#
# so $\min(J, M) - \log 2 \le \tilde J \le \min(J, M)$: it is at most $M$ for every gain, equals
# $M$ on an unstable loop and $\min(J, M)$ to rounding unless $J$ is near $M$
# (`control.clipped`, with $M =$ {glue:text}`clip_level:,.0f`, `control.CLIP_LEVEL`). $M$ is
# far above the stable costs of the well-specified loops: in Fig. 4's Monte Carlo, the share
# of stable loops that cost more than $M/10$ is at most
# {glue:text}`near_clip_bound_pct:.2f` % (its 3-SE Wilson bound, which the Fig. 4 cell asserts
# is below 1 %; a heavy tail of near-unstable loops makes "every stable loop" a claim no seed
# can promise). It is not above every stable loop of the misspecified system: a marginally
# stable MS controller there costs more than $M$, and the clip scores it like an unstable one.
# So Fig. 5 is judged by $\rho$ and the stabilising fraction, and the population table prints
# the unclipped $J$ beside $\tilde J$.
# ```
#
# The reference is the LQR optimum: $P = \mathrm{DARE}(A, B, I, I)$,
# $K_{LQR} = -(I + B^\top PB)^{-1}B^\top PA$ and $J^\star = \operatorname{tr}(PB_wB_w^\top)$.
# The MPC of the true predictor $G^\star$ is the finite-horizon LQR with horizon $H$, so
# $K(G^\star)\to K_{LQR}$ geometrically as $H$ grows. **Check:** the Lyapunov cost of
# $K_{LQR}$ equals $\operatorname{tr}(PB_wB_w^\top)$, and the gap of $K(G^\star)$ shrinks with $H$.

# %%
# NBVAL_CHECK_OUTPUT
well = ms.well_specified_system(0.9)
K_lqr, lqr_cost = ms.lqr(well)
assert np.isclose(ms.closed_loop(well, K_lqr).cost, lqr_cost, rtol=1e-10)
print(f"LQR cost J* = {lqr_cost:.6g}")
for horizon in (1, 2, 3, 5, 10, 20):
    K_star = np.asarray(ms.feedback_gain(ms.true_predictor(well.A, well.B, horizon), 2, 1))
    gap = float(ms.closed_loop(well, K_star).cost) - lqr_cost
    # below 1e-10 the gap is rounding (it differs from machine to machine): say so, not digits
    shown = f"{gap:.3e}" if gap > 1e-10 else "< 1e-10 (rounding level)"
    print(f"H = {horizon:2d}: J(K(G*)) - J* = {shown}")

# %% [markdown]
# At $H = 20$ the MPC of the true predictor is the LQR controller to rounding error; this is
# also what `msbook control --setting well-specified --a 0.9 --H 20` reports.
#
# (prop-v-1)=
# ## Prop. V.1: SS against I in closed loop, corrected
# The paper states:
# > **Proposition V.1 (as printed).** If $\rho(A + BK(G^\star)) < 1$, there are $c$ and $\rho\in(0,1)$ with
# > $\lim_N N\,\mathbf E|\tilde J(K(\hat G^{SS}_N)) - \tilde J(K(G^\star))|
# > \le \lim_N N\,\mathbf E|\tilde J(K(\hat G^{I}_N)) - \tilde J(K(G^\star))| + c\rho^H$.
#
# At finite $H$ both sides are infinite. Write $\delta = \operatorname{vec}(\hat G_N - G^\star)$
# (column-major), $\nabla K = \nabla_G K(G^\star)$, $g_H = \nabla_K J(K(G^\star))$ and
# $\mathcal W = \nabla_K^2 J(K(G^\star))$, with $J$ the unclipped average cost and
# $J^\circ = J(K(G^\star))$. Taylor's theorem gives, for $\hat G_N$ near $G^\star$,
# $$J(K(\hat G_N)) - J^\circ = g_H^\top\big(\nabla K\,\delta + \tfrac12\nabla^2K[\delta,\delta]\big)
# \;+\;\tfrac12\,\delta^\top\nabla K^\top \mathcal W\,\nabla K\,\delta + O(\|\delta\|^3).$$
# Since $\delta = O_p(N^{-1/2})$, the first term makes $N\,\mathbf E|\cdot|$ grow like
# $\|\Sigma_X^{1/2}\nabla K^\top g_H\|\sqrt N$ whenever $\Sigma_X^{1/2}\nabla K^\top g_H \neq 0$
# (not merely $g_H \ne 0$: $\Sigma_{SS}$ and $\Sigma_I$ have rank at most that of the
# single-step parameters, 6 here), and $g_H = 0$ only at $K_{LQR}$. Dropping the absolute
# value, $\mathbf E\delta = O(1/N)$ and $\mathbf E\delta\delta^\top = \Sigma_X/N + o(1/N)$ with
# $\Sigma_X = \lim_N N\operatorname{Cov}(\delta)$: the linear term contributes $O_H(\|g_H\|)$ to
# $N\,\mathbf E[\cdot]$ and the quadratic one
# $$c_X = \tfrac12\operatorname{tr}\big(\nabla K^\top \mathcal W\,\nabla K\,\Sigma_X\big).$$
# The constant in $O_H(\|g_H\|)$ depends on $H$ (through $\nabla K$ and the bias of $\hat G_N$).
# What remains is to say of which *finite* quantity $c_X$ is the limit: not of the cost on the
# event that the loop is stable.
#
# **The cost on the stable event has no finite mean.** In the paper's setting ($C = I$,
# $D_v = 0$) let $A_{cl} = A + BK$ with $\hat\rho = \rho(A_{cl}) < 1$, and $v$ a unit left
# eigenvector of $A_{cl}$ for an eigenvalue $\lambda$ with $|\lambda| = \hat\rho$, so that
# $v^*A_{cl}^j = \lambda^jv^*$. From $\Sigma_K = \sum_{j\ge0}A_{cl}^jB_wB_w^\top A_{cl}^{j\top}$,
# $$J(K) \ge \operatorname{tr}\Sigma_K \ge v^*\Sigma_Kv = \sum_{j\ge0}\hat\rho^{2j}\,v^*B_wB_w^\top v \ge \frac{\lambda_{\min}(B_wB_w^\top)}{1 - \hat\rho^2}.$$
# With Gaussian data the estimates have unbounded support, and an unstable loop has, as a rule,
# positive probability at every $N$. Then $\hat\rho$, a continuous function of $\hat G_N$, falls
# on both sides of 1, and where its distribution has a density $f_N \ge f > 0$ on some
# $[1 - \varepsilon, 1)$ (the generic case),
# $$\mathbf E\big[\big(J(K(\hat G_N)) - J^\circ\big)\,\mathbf 1\{\hat\rho < 1\}\big] \ge \lambda_{\min}(B_wB_w^\top)\, f\int_{1-\varepsilon}^{1}\frac{dr}{1 - r^2} - J^\circ = +\infty.$$
# The divergence is logarithmic: each halving of $1 - \hat\rho$ adds about as much as the last,
# so the mean truncated at $J \le x$ grows like $\log x$ (by monotone convergence it tends to
# the infinite mean), and a Monte Carlo of the truncated mean creeps up with the cut instead
# of settling. `tests/test_control.py` checks the ingredients on a scalar plant at small $N$:
# the bound on every stable loop, a density of $\hat\rho$ that does not vanish below 1, and
# decades of the cut that each add to the truncated mean, while the clipped mean is finite.
# An indicator $\mathbf 1\{\text{stable}\}$ therefore does not make the limit finite.
#
# **Two finite quantities.** Let $\mathcal N$ be a compact neighbourhood of $G^\star$ whose gains
# stabilise with a margin: $\rho(A + BK(G)) \le 1 - \eta$ on $\mathcal N$ for some $\eta > 0$
# ($K(G)$ is continuous, so $\mathcal N$ exists when $\rho(A + BK(G^\star)) < 1$). On $\mathcal N$,
# $J(K(G))$ is bounded and smooth, and the remainder above is $O(\|\delta\|^3)$ uniformly.
# Assume $\mathbf P(\hat G^X_N \notin \mathcal N) = o(1/N)$ (the paper shows this for SS only)
# and $N^2\,\mathbf E\|\delta\|^4$ bounded. Then:
#
# * *On the event $\{\hat G^X_N \in \mathcal N\}$*, bounded away from instability, the Taylor terms
#   off the event contribute $o(1/N)$ (Cauchy–Schwarz: $N\,\mathbf E[\|\delta\|^2\mathbf 1\{\hat G^X_N\notin\mathcal N\}] \le N(\mathbf E\|\delta\|^4)^{1/2}\,\mathbf P(\hat G^X_N\notin\mathcal N)^{1/2} \to 0$), so
#   $N\,\mathbf E[(J(K(\hat G^X_N)) - J^\circ)\,\mathbf 1\{\hat G^X_N \in \mathcal N\}] \to c_X + O_H(\|g_H\|)$.
# * *The clipped cost* $\tilde J = \varphi(J)$, $\varphi(j) = -\log(e^{-j} + e^{-M})$, lies in
#   $[-\log 2, M]$ for every gain, unstable ones included. Off $\mathcal N$,
#   $N\,\mathbf E|\tilde J(K(\hat G^X_N)) - \tilde J(K(G^\star))|\,\mathbf 1\{\hat G^X_N\notin\mathcal N\} \le (M + \log 2)\,N\,\mathbf P(\hat G^X_N\notin\mathcal N) \to 0$;
#   on it, $\varphi(J) - \varphi(J^\circ) = \varphi'(J^\circ)(J - J^\circ) + O((J - J^\circ)^2)$ with
#   $|\varphi''| \le \tfrac14$ and $(J - J^\circ)^2 = O(\|g_H\|^2\|\delta\|^2 + \|\delta\|^3)$, so
#   $N\,\mathbf E[\tilde J(K(\hat G^X_N)) - \tilde J(K(G^\star))] \to \varphi'(J^\circ)\,c_X + O_H(\|g_H\|)$, where
#   $\varphi'(J^\circ) = (1 + e^{J^\circ - M})^{-1}$ is 1 to rounding for $M$ far above $J^\circ$.
#
# The Monte Carlo check below uses $N\ge1000$, where every loop of its datasets is stable and
# costs far below $M$, so that $J = \tilde J$ to rounding there: it estimates both limits, and
# it cannot see the rare near-unstable datasets that make the mean on the stable event
# infinite. Section III gives all three covariances in $G$-space: with $D$ the
# Jacobian of the rollout $G(A, B)$, $\Sigma_{SS} = DV_{SS}D^\top$ (Lemma A.2),
# $\Sigma_I = DV_ID^\top$ (Lemma A.3) and
# $\Sigma_{MS} = (\Sigma_z^{-1}\otimes I)\,\Omega\,(\Sigma_z^{-1}\otimes I)$ (the sandwich of
# Prop. III.1). Compared with this, the paper's Lemma C.1 has four errors: (1) its "linearizing" step
# drops the linear term $g_H^\top\nabla K\,\delta$; (2) it then exchanges $\mathbf E|\cdot|$ for
# $|\mathbf E\,\cdot|$, which holds only once that term is gone; (3) its statement lacks the
# $\tfrac12$ (its proof has it); (4) it evaluates $\mathcal W$ at $K^\star = K_{LQR}$ instead of
# $K(G^\star)$ (equivalent up to $O(\rho^H)$).
# `msbook.theory.control_asymptotics` computes $c_X$ (derivatives of $K(G)$ and $J(K)$ by
# automatic differentiation), and `msbook control --setting well-specified` prints them.
#
# > **Proposition V.1 (corrected).** Let $\rho(A + BK(G^\star)) < 1$, and let $\mathcal N$ be a compact
# > neighbourhood of $G^\star$ with $\rho(A + BK(G)) \le 1 - \eta$ on it for some $\eta > 0$. If
# > $\mathcal W \succeq 0$ (true for $H$ large), the noise is Gaussian with $B_wB_w^\top \succ 0$, and each
# > estimator leaves $\mathcal N$ with probability $o(1/N)$, with $N^2\,\mathbf E\|\hat G^X_N - G^\star\|^4$
# > bounded, then for $X \in \{SS, I, MS\}$ the **clipped cost** has
# > $\lim_N N\,\mathbf E[\tilde J(K(\hat G^X_N)) - \tilde J(K(G^\star))] = c_X/(1 + e^{J(K(G^\star)) - M}) + O_H(\|g_H\|)$,
# > and the **cost on the event $\{\hat G^X_N \in \mathcal N\}$** has
# > $\lim_N N\,\mathbf E[(J(K(\hat G^X_N)) - J(K(G^\star)))\,\mathbf 1\{\hat G^X_N \in \mathcal N\}] = c_X + O_H(\|g_H\|)$,
# > with $c_{SS} \le c_I$, and $\|g_H\|$ decays geometrically in $H$. (With the indicator of
# > $\{\rho(A + BK(\hat G^X_N)) < 1\}$ instead, the mean is infinite at every $N$ at which an
# > unstable loop has positive probability and $\hat\rho$ a density positive at 1.)
#
# **Proof of $c_{SS}\le c_I$.** $V_{SS}\preceq V_I$: under Gaussian noise SS is the
# maximum-likelihood estimate of $(A, B)$, and I is a regular M-estimator of the same
# parameters, so the Hájek–Le Cam convolution theorem (not Cramér–Rao, which is for unbiased
# estimators) bounds its asymptotic covariance below by the efficient one (Prop. III.4). So
# $\Sigma_{SS} = DV_{SS}D^\top \preceq DV_ID^\top = \Sigma_I$, and
# $c_I - c_{SS} = \tfrac12\operatorname{tr}(\nabla K^\top \mathcal W\nabla K(\Sigma_I - \Sigma_{SS})) \ge 0$ as the
# trace of a product of two positive semi-definite matrices. $\square$
#
# MS is not ordered against I or SS by this argument: $\Sigma_{MS}$ lives in the whole
# $G$-space, not in the image of $D$, and Prop. III.4's ordering $SS \le I \le MS$ is in the
# *prediction* metric $\Sigma_z\otimes I$, not in the *control* metric $\nabla K^\top \mathcal W\nabla K$.
# The cells below compute $c_X$, the decay of $\|g_H\|$, and then check $c_X$ against the
# Monte Carlo of Fig. 4.

# %% tags=["checks: Prop. V.1"]
# NBVAL_CHECK_OUTPUT
glued = {}  # numbers the text shows, glued in the next cell (glue output is not checked)
constants = {a: ms.second_order_constants(ms.well_specified_system(a), HORIZON) for a in (0.5, 0.9)}
for a, c in constants.items():
    print(f"a = {a}, H = {HORIZON}: " + ", ".join(f"c_{n} = {c[n]:.3f}" for n in ms.ESTIMATORS))
for name in ms.ESTIMATORS:
    glued[f"c_{name}"] = constants[0.9][name]
assert all(c["SS"] <= c["I"] and c["MS"] < c["I"] for c in constants.values())
prediction = ms.reducible_errors(ms.well_specified_system(0.9), HORIZON)
assert prediction["I"] < prediction["MS"]  # the prediction metric orders them the other way
glued["prediction_ratio"] = prediction["I"] / prediction["MS"]
glued["control_ratio"] = constants[0.9]["I"] / constants[0.9]["MS"]

# %% tags=["checks: Lemma C.1"]
# the first-order term: ||g_H|| against H, and the Riccati rate rho(A + B K_LQR)^2 per step
# (not a checked output: the smallest norms are near rounding level)
gradient_horizons = np.array([2, 4, 6, 8, 10])
for a in (0.5, 0.9):
    system = ms.well_specified_system(a)
    norms = np.array([ms.cost_gradient_norm(system, int(h)) for h in gradient_horizons])
    K_opt, _ = ms.lqr(system)
    riccati = np.max(np.abs(np.linalg.eigvals(system.A + system.B @ K_opt))) ** 2
    fitted = np.exp(np.polyfit(gradient_horizons, np.log(norms), 1)[0])
    assert abs(fitted / riccati - 1) < 0.2
    glued[f"rate_{a}"] = fitted
    glued[f"riccati_{a}"] = riccati
    print(
        f"a = {a}: ||g_H|| at H = {gradient_horizons}: {np.array2string(norms, precision=1)};\n"
        f"    fitted rate {fitted:.3f} per step, rho(A + B K_LQR)^2 = {riccati:.3f}"
    )


# %% tags=["remove-cell"]
for name, value in glued.items():
    glue(name.replace(".", "p"), float(value), display=False)  # "rho_I_0.75" -> "rho_I_0p75"
glue("clip_level", ms.CLIP_LEVEL, display=False)  # M of the clipped cost

# %% [markdown]
# The first-order term falls by a factor of about {glue:text}`rate_0p9:.2f` per step of $H$ at
# $a = 0.9$ (the Riccati rate $\rho(A + BK_{LQR})^2$ is {glue:text}`riccati_0p9:.2f`), so by
# $H = 20$ it is at rounding level and $N\,\mathbf E[J - J(K(G^\star))]$ is $c_X$. At $a = 0.9$:
# $c_{SS} =$ {glue:text}`c_SS:.2f`, $c_I =$ {glue:text}`c_I:.2f`, $c_{MS} =$ {glue:text}`c_MS:.2f`.
#

# %% [markdown]
# (fig-4)=
# ## Fig. 4 at reduced scale: the well-specified closed loop
#
# $a = 0.9$, $H = 20$: the clipped cost $\tilde J(K(\hat G_N))$ of SS, I and MS above the LQR
# optimum $J^\star$, against $N$ on log-log axes (averaged over datasets, ±1 standard error).

# %%
FIG4_DATASETS, FIG4_LENGTHS = FIG4.datasets["chapter"], FIG4.lengths("chapter")
FIG4_SEED = ms.shifted_seed(FIG4.chapter_seed)
well_curves = ms.control_curves(well, HORIZON, FIG4_LENGTHS, FIG4_DATASETS, seed=FIG4_SEED)
note = (
    f"Reduced scale: {FIG4_DATASETS} datasets, {FIG4_LENGTHS.size} values of N from "
    f"{FIG4_LENGTHS.min()} to {FIG4_LENGTHS.max()}, seed {FIG4_SEED}. "
    "The paper uses 2,500 datasets and every N up to 3,000."
)
figure = ms.plot.closed_loop_cost_convergence(well_curves, lqr_cost, note=note)
glue("fig4", figure, display=False)  # shown, numbered and captioned below
plt.close(figure)


# %% [markdown]
# ```{glue:figure} fig4
# :name: "figure-fig4"
#
# **The paper's Fig. 4 at reduced scale.** $\mathbf E\,\tilde J(K(\hat G_N)) - J^\star$ of the SS, I and MS controllers against $N$ ($a = 0.9$, $H = 20$), log–log, ±1 standard error; dotted: slope $-1$.
# ```
#

# %% tags=["checks: Prop. V.1", "checks: Lemma C.1", "checks: Fig. 4"]
# NBVAL_CHECK_OUTPUT
glued = {}  # numbers the text shows, glued in the next cell (glue output is not checked)
finite_costs = np.concatenate([c[np.isfinite(c)] for c in well_curves.cost.values()])
# M is far above the stable costs: those within a factor 10 of M are rare, a share whose
# 3-SE (99.73 %) Wilson bound is below 1 % of the stable loops
near_clip = int(np.sum(finite_costs > ms.CLIP_LEVEL / 10))
_, upper = ms.wilson_interval(np.array([near_clip]), finite_costs.size, confidence=0.9973)
near_clip_bound = upper[0]
assert near_clip_bound < 0.01, "M is not far above the stable costs"
glued["near_clip_bound_pct"] = 100 * near_clip_bound
# the Monte Carlo of N E[J(K(Ĝ_N)) - J(K(G*))]: Fig. 4's datasets at a = 0.9, and as many at
# a = 0.5 (same N grid, so no new compilation); N >= 1000, where every loop is stabilising
check_curves = {
    0.9: well_curves,
    0.5: ms.control_curves(
        ms.well_specified_system(0.5), HORIZON, FIG4_LENGTHS, FIG4_DATASETS, seed=FIG4_SEED
    ),
}
for a, curves in check_curves.items():
    measured = ms.monte_carlo_constants(curves, ms.well_specified_system(a), 1000)
    for name in ms.ESTIMATORS:
        estimate, se = measured[name]
        c = constants[a][name]
        # the corrected constant within 4 SE (the printed one, without the 1/2, is rejected
        # on the paper-scale run below, which has the power to reject it)
        z_corrected = ms.assert_agrees(estimate, c, se, f"c_X at a = {a}, {name}", within=4)
        z_printed = (estimate - 2 * c) / se
        print(
            f"a = {a}, {name:>2}: Monte Carlo {estimate:5.2f} ± {se:4.2f};  c = {c:5.2f} "
            f"(z = {z_corrected:+.1f});\n    without the 1/2: {2 * c:5.2f} (z = {z_printed:+.1f})"
        )
    glued[f"mc_ratio_I_MS_{a}"] = measured["I"][0] / measured["MS"][0]
large = well_curves.lengths >= 1000
scaled_cost = {
    name: (well_curves.lengths * (well_curves.clipped_cost[name] - lqr_cost))[:, large].mean(axis=1)
    for name in ("SS", "I")
}  # one number per dataset: SS and I are fitted on the same datasets, so compare them paired
paired = scaled_cost["I"] - scaled_cost["SS"]
z = ms.assert_exceeds(*ms.mean_and_standard_error(paired), "I is worse than SS in closed loop")
print(f"SS < I in closed loop: paired z of I - SS = {z:.0f} (> 3)")

# %% tags=["remove-cell"]
for name, value in glued.items():
    glue(name.replace(".", "p"), float(value), display=False)  # "rho_I_0.75" -> "rho_I_0p75"
# the paper-scale run of the same check (its own test: tests/test_control_asymptotics.py)
CONSTANTS_RUN = ms.load_summary("control_constants")
run_z, run_se = zip(*ms.constants_against_theory(CONSTANTS_RUN).values(), strict=True)
assert max(run_z) < 4 and max(run_se) <= 0.1
# the printed constant (without the 1/2) is rejected there, by more than 4 SE at each a and X
for a, entries in CONSTANTS_RUN["constants"].items():
    run_theory = ms.second_order_constants(
        ms.well_specified_system(float(a)), CONSTANTS_RUN["config"]["H"]
    )
    for name, entry in entries.items():
        ms.assert_exceeds(
            2 * run_theory[name] - entry["monte_carlo"],
            entry["standard_error"],
            f"2 c_X rejected at paper scale, a = {a}, {name}",
            at_least=4,
        )
glue("constants_run_datasets", CONSTANTS_RUN["config"]["n_datasets"], display=False)
glue("fig4_datasets", FIG4_DATASETS, display=False)
glue("constants_run_H", CONSTANTS_RUN["config"]["H"], display=False)
glue("constants_run_N_min", min(CONSTANTS_RUN["config"]["lengths"]), display=False)
glue("constants_run_N_max", max(CONSTANTS_RUN["config"]["lengths"]), display=False)
glue("constants_run_max_z", max(run_z), display=False)
glue("constants_run_se_pct", 100 * max(run_se), display=False)

# %% [markdown]
# Every constant agrees with the Monte Carlo within 4 standard errors at both values of $a$.
# The same check at paper
# scale, `msbook reproduce control_constants --scale paper`
# ({glue:text}`constants_run_datasets:,` datasets, $H =$ {glue:text}`constants_run_H`,
# $N$ = {glue:text}`constants_run_N_min:,` to {glue:text}`constants_run_N_max:,`, on
# {doc}`paper_scale`), resolves every $c_X$ to a standard error of at
# most {glue:text}`constants_run_se_pct:.1f` % of itself, so that a constant off by a factor 2
# could not pass, and every $c_X$ lies within {glue:text}`constants_run_max_z:.1f` standard
# errors of it, while the printed version (without the $\tfrac12$) is rejected by more than 4
# standard errors at both values of $a$, for SS, I and MS. (The {glue:text}`fig4_datasets`
# datasets of this chapter's Monte Carlo cannot reject it at every $a$ and $X$ on every seed;
# the cell above prints their $z$ for it.) The Prop. V.1 verdict is therefore **corrected**: the statement holds for the signed limit of a
# finite quantity (the clipped cost, or the cost on an event bounded away from instability) with
# the constants $c_X$, not for the absolute one. SS has a smaller excess cost than I, as the corrected proposition
# says (it orders SS against I only), and the paired comparison confirms SS < I on these
# datasets.
#
# **Why MS beats I in closed loop.** The paper observes that MS, though its *prediction*
# error decays more slowly than I's (Prop. III.4), has the smaller control cost. The constants
# say why this is no paradox: the same covariances $\Sigma_X$ are weighed by two different
# metrics. In the prediction metric $\Sigma_z\otimes I$ (Section III) I's reducible error at
# $a = 0.9$, $H = 20$ is {glue:text}`prediction_ratio:.2f` times MS's; in the control metric
# $\nabla K^\top \mathcal W\nabla K$, which weighs only the directions of $G$ that move the MPC gain,
# $c_I$ is {glue:text}`control_ratio:.1f` times $c_{MS}$ (the Monte Carlo agrees:
# {glue:text}`mc_ratio_I_MS_0p9:.1f`). The efficiency ordering $V_{SS}\preceq V_I$ survives any
# positive semi-definite metric, which is why SS stays ahead of I; nothing orders MS against
# the other two in every metric. A better multi-step prediction loss does not mean a better
# controller.

# %% [markdown]
# ## The misspecified closed loop
#
# The paper's misspecified system has $B = 0$ and cannot be controlled, and the paper does
# not say which input it used for Fig. 5. We give it the well-specified input, $B = [0\ \ 1]^\top$, keeping
# $C = [1\ \ 0]$ and $D_v = 1$ (`misspecified_controlled_system`).
#
# **What $CB = 0$ implies.** The input reaches the measured coordinate only after two steps:
# $y_{t+1} = CAx_t + CBu_t + \dots$ with $CB = 0$. The single-step regression of $y_{t+1}$ on
# $(y_t, u_t)$ therefore has $\hat G_u\to\mathbf E[y_{t+1}u_t^\top] = CB = 0$: the single-step model
# learns that the input does nothing, its rollout has $\Theta_U\to0$, and its MPC gain
# $K = -(\Theta_U^\top \Theta_U + I)^{-1}\Theta_U^\top \Theta_y\to 0$. In the population limit the SS controller applies no
# control at all, so its closed loop is the open loop, with $\rho = \rho(A) < 1$: it is
# trivially stabilising, at the open-loop cost. At finite $N$, $\hat G_u$ is pure estimation
# noise of order $N^{-1/2}$, and so is the gain.

# %%
# NBVAL_CHECK_OUTPUT
glued = {}  # numbers the text shows, glued in the next cell (glue output is not checked)
population = {}
for a in (0.6, 0.75):
    system = ms.misspecified_controlled_system(a)
    population[a] = {}
    for name, K in ms.population_gains(system, HORIZON).items():
        loop = ms.closed_loop(system, K)
        population[a][name] = loop
        gain = K[0, 0] if abs(K[0, 0]) > 1e-12 else 0.0  # no signed zeros in checked output
        cost, clipped_cost = float(loop.cost), float(loop.clipped_cost)
        # the clip is the note's: J̃ = min(J, M) - log(1 + e^{-|J - M|}), J̃ = M when unstable;
        # no loop here costs near M, so J̃ is min(J, M) to rounding
        level = ms.CLIP_LEVEL
        softening = float(np.log1p(np.exp(-abs(cost - level)))) if np.isfinite(cost) else 0.0
        assert abs(clipped_cost - (min(cost, level) - softening)) <= 1e-12 * level
        assert softening < 1e-12 * level
        print(
            f"a = {a}, {name:>2}: K = {gain:+.6f}, rho = {float(loop.spectral_radius):.6f}, "
            f"J = {cost:.6g}, J̃ = {clipped_cost:.6g}"
        )
        glued[f"rho_{name}_{a}"] = float(loop.spectral_radius)
        glued[f"cost_{name}_{a}"] = cost

# %% tags=["remove-cell"]
for name, value in glued.items():
    glue(name.replace(".", "p"), float(value), display=False)  # "rho_I_0.75" -> "rho_I_0p75"

# %% [markdown]
# (fig-5)=
# ## Fig. 5 at reduced scale, with the fraction that stabilises
#
# $H = 20$, $a = 0.6$ and $a = 0.75$: the mean closed-loop spectral radius against $N$
# (left), and what the paper does not show, the fraction of datasets whose controller
# stabilises the true system, with binomial (Wilson) 95 % intervals (right). Dashed lines
# are the population limits above.

# %%
FIG5_DATASETS, FIG5_LENGTHS = FIG5.datasets["chapter"], FIG5.lengths("chapter")
FIG5_SEED = ms.shifted_seed(FIG5.chapter_seed)
miss_curves = {
    a: ms.control_curves(
        ms.misspecified_controlled_system(a), HORIZON, FIG5_LENGTHS, FIG5_DATASETS, seed=FIG5_SEED
    )
    for a in (0.6, 0.75)
}
note = (
    f"Reduced scale: {FIG5_DATASETS} datasets, {FIG5_LENGTHS.size} values of N from "
    f"{FIG5_LENGTHS.min()} to {FIG5_LENGTHS.max()}, seed {FIG5_SEED}."
)
figure = ms.plot.closed_loop_stability(miss_curves, population, note=note)
glue("fig5", figure, display=False)  # shown, numbered and captioned below
plt.close(figure)


# %% [markdown]
# ```{glue:figure} fig5
# :name: "figure-fig5"
#
# **The paper's Fig. 5 at reduced scale, with the fraction that stabilises.** Mean closed-loop $\rho(A + BKC)$ against $N$ (left; ±1 standard error; dashed: the population limits) and the fraction of datasets whose controller has $\rho < 1$, with 95 % Wilson intervals (right), for $a = 0.6$ and $0.75$, $H = 20$, $B = [0\ \ 1]^\top$.
# ```
#

# %% tags=["checks: Fig. 5", "hide-input"]
for a, curves in miss_curves.items():
    for name in ms.ESTIMATORS:
        fraction = curves.stabilizing[name].mean(axis=0)
        first, last = curves.lengths[0], curves.lengths[-1]
        mean_rho = curves.spectral_radius[name][:, -1].mean()
        print(
            f"a = {a}, {name:>2}: stabilising fraction at N = {first}: {fraction[0]:.2f}, "
            f"at N = {last}: {fraction[-1]:.2f};\n    mean rho at N = {last}: {mean_rho:.4f}"
        )


# the reading of Fig. 5 in the box below, asserted on these numbers: each comparison of two
# predictors is paired (the same datasets), with 3 standard errors of margin
def stabilises_more_often(a, better, worse, n_index):
    """Assert that ``better`` stabilises more datasets than ``worse`` at N index ``n_index``."""
    curves = miss_curves[a]
    paired = curves.stabilizing[better][:, n_index] * 1.0 - curves.stabilizing[worse][:, n_index]
    ms.assert_exceeds(
        *ms.mean_and_standard_error(paired),
        f"{better} stabilises more often than {worse}, a = {a}, N = {curves.lengths[n_index]}",
    )


small, large_n = 0, -1
for better, worse in (("I", "SS"), ("MS", "SS")):
    stabilises_more_often(0.6, better, worse, small)
    stabilises_more_often(0.6, better, worse, large_n)
for worse in ("I", "SS"):
    stabilises_more_often(0.75, "MS", worse, small)
stabilises_more_often(0.75, "MS", "I", large_n)
# at N = 3000 and a = 0.6, I and MS stabilise (nearly) every dataset: 3-SE Wilson bound
for name in ("I", "MS"):
    stable = miss_curves[0.6].stabilizing[name][:, large_n]
    low = ms.wilson_interval([stable.sum()], stable.size, 0.9973)[0][0]
    assert low > 0.85, (name, low)
# and at a = 0.75 MS fails on a fraction of them (its share of failures is above zero by the
# same bound)
failed = ~miss_curves[0.75].stabilizing["MS"][:, large_n]
low = ms.wilson_interval([failed.sum()], failed.size, 0.9973)[0][0]
assert low > 0, low
assert population[0.75]["I"].spectral_radius > 1 > population[0.75]["MS"].spectral_radius

# %% [markdown]
# (fig-5-reading)=
# ```{admonition} What holds of the paper's reading of Fig. 5
# :class: warning
# The paper says that at $a = 0.6$ "the single step predictor does not" stabilise for small
# $N$ while the others do, and that at $a = 0.75$ "stabilization is achieved only by the
# multi-step predictor". With the input $B = [0\ \ 1]^\top$ (the paper does not say which
# input it used) the tables above show (the cell under the fractions asserts each of these):
#
# * **Small $N$** (here $N = 60$): confirmed. At $a = 0.6$ SS stabilises far less often than
#   I and MS; at $a = 0.75$ MS stabilises far more often than I or SS.
# * **Large $N$** ($N = 3000$): at $a = 0.6$, I and MS stabilise on (nearly) every dataset and
#   SS still fails for a sizeable fraction of datasets (its gain is pure estimation noise, see
#   above); at $a = 0.75$ MS stabilises more often than I, but it too fails on a fraction of
#   datasets, because its limit is only marginally stable.
# * **Population limit**: SS *is* stabilising, but only because $CB = 0$ drives its gain to
#   zero, so it does not control at all; I is **not** stabilising at $a = 0.75$
#   ($\rho =$ {glue:text}`rho_I_0p75:.4f`); MS is, barely ($\rho =$ {glue:text}`rho_MS_0p75:.5f`),
#   with a cost of {glue:text}`cost_MS_0p75:.3g`, far above the open loop's
#   {glue:text}`cost_SS_0p75:.3g` and above the clip level $M = 1000$.
#
# So "only the multi-step predictor stabilises" at $a = 0.75$ holds for the controllers that
# actually use their input (I and MS) and for finite $N$, but not for the zero-gain
# single-step controller in the limit; and a stabilising MS controller can be much worse
# than doing nothing.
# ```

# %% [markdown]
# ## Explore: vary $a$ and $H$
#
# For the partially
# observed system with input, the population-limit controllers of SS, I and MS: closed-loop
# spectral radius against $H$ (left) and against $a$ at the chosen $H$ (right).
#
#
# **The sliders.** Directly below, the sliders step through a grid fixed when the book is
# built; the live `interact` further down recomputes for any value in Jupyter
# ({ref}`two versions of the sliders <sliders>`).

# %%
precompute_explorer(
    lambda a, H: control_panels(control_explorer(a, H)),
    [0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.85],
    [2, 4, 6, 10, 15, 20],
    initial=(0.6, 10),
    alt="closed-loop spectral radius of the population-limit controllers",
)


# %% tags=["remove-output"]
live_explorer(
    lambda a, H: control_panels(control_explorer(a, H)),
    first=("a", 0.6, 0.3, 0.85, 0.01),
    horizon=(10, 2, 20),
)
