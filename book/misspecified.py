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
# (chapter-misspecified)=
# # The misspecified setting
#
# This chapter re-derives Section IV of the paper. The state is now only **partially
# observed**, $y_t = C x_t + D_v v_t$ with $D_vD_v^\top \succ 0$, but every predictor still
# treats $y_t$ as if it were Markov: it forecasts $y_{t+1:t+H}$ from $y_t$ alone. The model
# class no longer contains the best predictor, so each estimator converges to a *biased*
# limit, and the three limits differ. We derive the innovations form and the loss
# decomposition, Props. IV.1–IV.4 and the spectral-radius lemma, check each against the
# direct computation from stationary moments and against simulation, reproduce Figs. 2 and 3
# at reduced scale, and record what in the paper's text needs correcting.

# %%
import matplotlib.pyplot as plt
import numpy as np
from myst_nb import glue

import msbook as ms
from msbook.book import (
    live_explorer,
    misspecified_explorer,
    misspecified_panels,
    precompute_explorer,
)

FIG2 = ms.FIGURE_SETTINGS["fig2"]  # a, H, N grid and datasets: msbook.experiments.figure_settings
HORIZON, A_VALUES = FIG2.horizon, FIG2.parameters

# %% [markdown]
# ## The innovations form and the loss
#
# The system of Section IV-B is $A = \begin{bmatrix} a & 1 \\ 0 & 0.75\end{bmatrix}$,
# $B = 0$, $B_w = I_2$, $C = [1\ \ 0]$, $D_v = 1$: we see only the first coordinate, with
# noise. Let $\Sigma_{\tilde x}$, the covariance of the prediction error $\tilde x_t = x_t - \hat x_t$, be the stabilising solution of the filter Riccati equation
# $\Sigma_{\tilde x} = A\Sigma_{\tilde x}A^\top - A\Sigma_{\tilde x}C^\top(C\Sigma_{\tilde x}C^\top + D_vD_v^\top)^{-1}C\Sigma_{\tilde x}A^\top + B_wB_w^\top$, and
# $K_f = A\Sigma_{\tilde x}C^\top(C\Sigma_{\tilde x}C^\top + D_vD_v^\top)^{-1}$ the steady-state Kalman gain. The one-step
# predictor $\hat x_t = \mathbf E[x_t \mid y_{<t}]$ then satisfies the **innovations form** {cite}`anderson1979optimal`
#
# $$\hat x_{t+1} = A\hat x_t + K_f D_e e_t, \qquad y_t = C\hat x_t + D_e e_t,
# \qquad D_e = (C\Sigma_{\tilde x}C^\top + D_vD_v^\top)^{1/2},$$
#
# where the innovations $e_t$ are i.i.d. $\mathcal N(0, I)$ and $e_t$ is independent of
# $\hat x_t$ and of the past. Substituting $D_e e_t = y_t - C\hat x_t$ into the recursion and
# rolling out,
#
# $$y_{t+k} = CA^{k-1}(A - K_fC)\hat x_t + CA^{k-1}K_f\,y_t + (\text{innovations } e_{t+1},\dots,e_{t+k}),$$
#
# i.e. $y_{t+1:t+H} = \Phi\hat x_t + G^\star y_t + \Gamma_e e_{t+1:t+H}$ with
# $\Phi = [C(A-K_fC); \dots; CA^{H-1}(A-K_fC)]$, $G^\star = [CK_f;\dots;CA^{H-1}K_f]$ and $\Gamma_e$
# block lower triangular ($D_e$ on the diagonal, $CA^{i-j-1}K_fD_e$ below). The future
# innovations are independent of $(\hat x_t, y_t)$, and $\mathbf E[\hat x_t y_t^\top] = \Sigma_{\hat x}C^\top$,
# so for any $G$
#
# $$L(G) = \|(\Phi + (G^\star - G)C)\Sigma_{\hat x}^{1/2}\|_F^2 + \|(G^\star - G)D_e\|_F^2 + \|\Gamma_e\|_F^2.$$
#
# `msbook.models.kalman` computes $K_f, \Sigma_{\tilde x}, D_e, \Sigma_{\hat x}$ (scipy's discrete Riccati solver) and
# $\Phi, G^\star, \Gamma_e$. `msbook.models.loss.innovations_loss` is the decomposition above;
# `msbook.models.loss.population_loss` computes the same loss by a **direct route** that needs no
# filter at all: $L(G) = \operatorname{tr}S_{YY} - 2\operatorname{tr}(GS_{zY}) + \operatorname{tr}(G\Sigma_zG^\top)$
# from the stationary second moments of $(y, u)$, which also covers systems with inputs.
#
# **Checks.** $\Sigma_x = \Sigma_{\hat x} + \Sigma_{\tilde x}$ (the state splits into its prediction and an
# independent error); the two routes agree for random predictors; and both match the mean
# squared $H$-step error on long independent rollouts.

# %%
system = ms.misspecified_system(0.5)
form = ms.innovations_form(system)
assert np.allclose(
    ms.stationary_state_covariance(system),
    form.predictor_covariance + form.error_covariance,
)
rng = ms.random_generator(0)
for _ in range(5):
    G_random = rng.standard_normal((HORIZON, 1))
    direct, via_innovations = (
        ms.population_loss(G_random, system, HORIZON),
        ms.innovations_loss(G_random, system, HORIZON),
    )
    assert np.isclose(direct, via_innovations, rtol=1e-10)

G_test = rng.standard_normal((HORIZON, 1))
evaluation = ms.simulate(
    system, ms.random_key(3), n_datasets=64, length=20_000, stationary_start=True
)
eval_grams = ms.regression_grams(evaluation.outputs, evaluation.inputs, HORIZON, np.array([20_000]))
per_rollout = np.asarray(ms.empirical_loss(G_test, eval_grams))[:, 0]
simulated, standard_error = ms.mean_and_standard_error(per_rollout)
closed = float(ms.population_loss(G_test, system, HORIZON))
innovations = float(ms.innovations_loss(G_test, system, HORIZON))
print(
    f"L(G): direct {closed:.4f}, innovations {innovations:.4f}, "
    f"simulation {simulated:.4f} ± {standard_error:.4f}"
)
ms.assert_agrees(simulated, closed, standard_error, "L(G) by rollouts", within=4)

# %% [markdown]
# ## The three biases (the paper's irreducible errors)
#
# Write $B(\hat G_N) = \lim_N\mathbf E L(\hat G_N)$. Each estimator converges (by ergodicity
# and Slutsky) to the minimiser of its own population criterion, so its bias is the
# population loss of that limit.
#
# (prop-iv-1)=
# ### Prop. IV.1: the multi-step predictor
#
# $\hat G^{MS}_N \to G_{MS} = \mathbf E[y_{t+1:t+H}y_t^\top]\Sigma_y^{-1} = G^\star + \Phi\Sigma_{\hat x}C^\top\Sigma_y^{-1}$,
# the unconstrained minimiser of $L$. (With $y_t = C\hat x_t + D_ee_t$ and $e_t$ independent of
# $\hat x_t$: $\mathbf E[\hat x_ty_t^\top] = \Sigma_{\hat x}C^\top$ and
# $\Sigma_y = C\Sigma_{\hat x}C^\top + D_eD_e^\top$; then
# $\mathbf E[y_{t+1:t+H}y_t^\top] = \Phi\Sigma_{\hat x}C^\top + G^\star\Sigma_y$.) Substituting
# $G^\star - G_{MS} = -\Phi\Sigma_{\hat x}C^\top\Sigma_y^{-1}$ into the decomposition, the first
# term is $\operatorname{tr}(\Phi(I - \Sigma_{\hat x}C^\top\Sigma_y^{-1}C)\Sigma_{\hat x}(I - C^\top\Sigma_y^{-1}C\Sigma_{\hat x})\Phi^\top)$
# and the second $\operatorname{tr}(\Phi\Sigma_{\hat x}C^\top\Sigma_y^{-1}D_eD_e^\top\Sigma_y^{-1}C\Sigma_{\hat x}\Phi^\top)$.
# Their sum is $\operatorname{tr}(\Phi M\Phi^\top)$ with
# $M = \Sigma_{\hat x} - 2\Sigma_{\hat x}C^\top\Sigma_y^{-1}C\Sigma_{\hat x} + \Sigma_{\hat x}C^\top\Sigma_y^{-1}(C\Sigma_{\hat x}C^\top + D_eD_e^\top)\Sigma_y^{-1}C\Sigma_{\hat x}$,
# and the bracket is $\Sigma_y$, so $M = \Sigma_{\hat x} - \Sigma_{\hat x}C^\top\Sigma_y^{-1}C\Sigma_{\hat x}$:
#
# > **Proposition IV.1.** $B(\hat G^{MS}_N) = \operatorname{tr}\big(\Phi(\Sigma_{\hat x} - \Sigma_{\hat x}C^\top\Sigma_y^{-1}C\Sigma_{\hat x})\Phi^\top\big) + \|\Gamma_e\|_F^2.$
#
# The bracket is the covariance of $\hat x_t$ given $y_t$: what the last observation cannot
# tell about the filter state.
#
# (prop-iv-2)=
# ### Prop. IV.2: the single-step predictor rolled out
#
# $\hat G_y \to G_y = \mathbf E[y_{t+1}y_t^\top]\Sigma_y^{-1}$, and the rolled-out limit is
# $\tilde G = [G_y; G_y^2; \dots; G_y^H]$, so $B(\hat G^{SS}_N) = L(\tilde G)$. The paper writes
# $G_y = CA\Sigma_{\hat x}C^\top\Sigma_y^{-1}$. Computing the cross-covariance directly,
# $\mathbf E[y_{t+1}y_t^\top] = CA\,\mathbf E[x_tx_t^\top]C^\top = CA\Sigma_xC^\top$ with the
# covariance of the **true state** $\Sigma_x = \Sigma_{\hat x} + \Sigma_{\tilde x}$; equivalently, the paper's
# own proof gives $CK_f + C(A-K_fC)\Sigma_{\hat x}C^\top\Sigma_y^{-1}$, and
# $CK_f\Sigma_y - CK_fC\Sigma_{\hat x}C^\top = CK_fD_eD_e^\top = CA\Sigma_{\tilde x}C^\top$. So
#
# $$G_y = CA\Sigma_xC^\top\Sigma_y^{-1} = CA\Sigma_{\hat x}C^\top\Sigma_y^{-1} + CA\Sigma_{\tilde x}C^\top\Sigma_y^{-1},$$
#
# and the printed formula drops the second term. A decisive test is $H = 1$, where SS and MS
# fit the same class and must have the same bias.
#
# (prop-iv-3)=
# ### Prop. IV.3: the intermediate predictor
#
# $B(\hat G^I_N) = \min_{G\in\mathcal S}L(G)$ over the rolled-out class $\mathcal S$. Because
# $L(G) = \|(G - G_{MS})\Sigma_y^{1/2}\|_F^2 + B(MS)$, this is a small nonlinear least-squares
# problem in $G_y$; it is non-convex (a polynomial of degree $2H$ in $G_y$), so
# `limits.system_limits` polishes many starts (the SS limit, MS's first block, zero, and a
# grid for scalar outputs) by Levenberg–Marquardt, keeps the best and polishes it by Newton's
# method with the exact Hessian, reporting whether the gradient met its tolerance.
#
# **Why $\hat G^I_N$ converges to this minimiser.** Write $\theta = (G_y, G_u)$ and let
# $L_N(\theta) = \operatorname{tr}\hat S_{YY} - 2\operatorname{tr}(G(\theta)\hat S_{zY}) + \operatorname{tr}(G(\theta)\hat S_{zz}G(\theta)^\top)$
# be the per-sample multi-step loss, $\hat S_{\cdot} = S_{\cdot}/n$ the sample second moments. On a compact set $\Theta$ of models,
# $|L_N(\theta) - L(\theta)| \le c(\Theta)\,\|\hat S - \bar S\|$, ($\bar S$ their stationary values), with $c(\Theta)$ depending only on
# $\sup_\Theta\|G(\theta)\|$ and the dimensions,
# because $L_N$ is linear in the sample second moments with coefficients that are polynomials
# in $\theta$; the sample moments of the stationary, ergodic Gaussian process converge almost
# surely, so $L_N\to L$ **uniformly** on $\Theta$. If $L$ has a unique minimiser $\theta^I$ on
# $\Theta$ (in the interior), uniform convergence of the criterion gives convergence of its
# argmin (e.g. Newey & McFadden, Thm 2.1), so $\hat\theta^I_N\to\theta^I$ and, $L$ being
# continuous, $L(G(\hat\theta^I_N))\to\min_{\mathcal S} L = B(\hat G^I_N)$. Where $L$ has several global
# minimisers over $\mathcal S$ the loss still converges to the minimum, which is all that $B$ needs.

# %%
# NBVAL_CHECK_OUTPUT
biases, paper_ss = {}, {}
for a in A_VALUES:
    sys_a = ms.misspecified_system(a)
    biases[a] = ms.system_limits(sys_a, HORIZON).losses
    assert np.isclose(ms.multi_step_bias_paper(sys_a, HORIZON), biases[a]["MS"], rtol=1e-10)
    paper_ss[a] = ms.single_step_bias_paper(sys_a, HORIZON)
    b = biases[a]
    overstatement = 100 * (paper_ss[a] / b["SS"] - 1)
    print(
        f"a = {a}: B(MS) = {b['MS']:.6g}, B(I) = {b['I']:.6g}, B(SS) = {b['SS']:.6g}; "
        f"\n    Prop IV.2 as printed: {paper_ss[a]:.6g} ({overstatement:+.3g} %)"
    )

# %% tags=["checks: Prop. IV.2"]
# NBVAL_CHECK_OUTPUT
for a in A_VALUES:
    sys_a = ms.misspecified_system(a)
    h1 = ms.system_limits(sys_a, 1).losses
    h1_ss, h1_ms = h1["SS"], h1["MS"]
    # an independent route: the one-step regression's residual on 32 stationary rollouts of
    # length 20,000 (simulated autocovariances); tolerance 4 SE plus its O(1/n) downward bias
    simulated, se = ms.residual_loss_from_simulation(
        sys_a, 1, n_datasets=32, length=20_000, seed=ms.shifted_seed(4)
    )
    tolerance = 4 * se + simulated / 20_000
    assert abs(h1_ss - simulated) < tolerance and abs(h1_ms - simulated) < tolerance
    printed = ms.single_step_bias_paper(sys_a, 1)
    assert printed - simulated > 2 * tolerance
    print(
        f"a = {a}, H = 1: B(SS) = {h1_ss:.6g}, B(MS) = {h1_ms:.6g}, simulated {simulated:.3f} "
        f"± {se:.3f};\n    Prop IV.2 as printed gives {printed:.6g}"
    )

# %% [markdown]
# At $H = 1$ the printed Prop. IV.2 gives a bias *larger* than $B(MS)$, which is impossible
# for the same class; the corrected $G_y$ gives $B(MS)$. The cell does not take the equality
# of two closed forms on trust (both come from the same stationary moments): it checks each
# against the residual of the one-step regression on simulated data, and the printed formula
# lies far outside that band. The direct route is also what the fits below converge to.
#
# (erratum-prop-iv-2)=
# ```{admonition} Erratum: the single-step limit in Prop. IV.2 (and Lemma B.1)
# :class: warning
# The limit of the single-step estimate is $G_y = CA\Sigma_xC^\top\Sigma_y^{-1}$, with
# $\Sigma_x$ the stationary covariance of the **state** $x_t$, not
# $CA\Sigma_{\hat x}C^\top\Sigma_y^{-1}$ with the covariance of the Kalman prediction
# $\hat x_t$. (The proposition's last line, "and $\Sigma_x$ is the stationary covariance of
# $x_t$", suggests $\Sigma_x$ was intended.) Evidence: (i) the algebra above, from the
# paper's own proof; (ii) at $H = 1$ the printed formula makes $B(SS) > B(MS)$ for the same
# class (table above); (iii) the simulation below converges to the corrected value. With the
# corrected formula the Example's number is right (next sections), so the paper's numerics
# appear to use the correct quantity and only the printed formula is wrong. Effect: Prop.
# IV.2 as printed overstates $B(SS)$ at $H = 5$ for the systems of Fig. 2, by the percentages
# printed in the first table above.
# ```

# %% [markdown]
# ## Checking the biases against simulation
#
# The Monte Carlo reuses the well-specified engine: one prefix sum of Gram matrices per
# trajectory, SS, I and MS fitted at every $N$ of a grid, and each estimate scored with its
# *exact* population loss (direct route), so no evaluation rollouts are needed. First a few
# very long datasets. The mean loss at one $N$ cannot fall below $B$ for MS and I (each $B$ is
# a minimum), so comparing it with $B$ from below proves nothing; instead each dataset's
# losses at $N = 15{,}000$ and $60{,}000$ (the same data) are fitted by $B + v/N$, and the
# intercept, which can land on either side of $B$, must lie within 4 standard errors of it:

# %%
long_run = ms.loss_curves(
    ms.misspecified_system(0.5),
    HORIZON,
    [15_000, 60_000],
    n_datasets=40,
    seed=ms.shifted_seed(21),
    chunk_size=20,
)
for name in ms.ESTIMATORS:
    limit, se = long_run.extrapolated_limit(name)
    line = (
        f"{name:>2}: E L(Ĝ_N) at N = 60,000: {long_run.mean(name)[-1]:.4f}; "
        f"extrapolated to N → ∞: {limit:.4f} ± {se:.4f};\n    B = {biases[0.5][name]:.4f}"
    )
    if name == "SS":
        line += f"; Prop IV.2 as printed: {paper_ss[0.5]:.4f}"
    print(line)
    ms.assert_agrees(limit, biases[0.5][name], se, f"B({name}) by extrapolation", within=4)
limit, se = long_run.extrapolated_limit("SS")
ms.assert_exceeds(abs(limit - paper_ss[0.5]), se, "B(SS) as printed rejected", at_least=10)


# %% [markdown]
# (prop-iv-4)=
# ## Prop. IV.4: the ordering MS ≤ I ≤ SS
#
# > **Proposition IV.4.** $B(\hat G^{MS}_N) \le B(\hat G^I_N) \le B(\hat G^{SS}_N)$.
#
# The three biases are the same loss minimised over nested sets: all of
# $\mathbb R^{Hd_y\times d_y}$ (MS), the rolled-out class $\mathcal S$ (I), and the single point
# $\tilde G\in S$ (SS). **Check** on random partially observed systems, some with inputs
# and with two outputs (the test suite runs more with `hypothesis`):


# %% tags=["checks: Lemma B.1"]
def random_partially_observed(rng):
    """A random stable system with a 1- or 2-dimensional noisy observation."""
    d_x, d_y, d_u = 3, int(rng.integers(1, 3)), int(rng.integers(0, 2))
    A = rng.standard_normal((d_x, d_x))
    A *= rng.uniform(0.2, 0.95) / np.max(np.abs(np.linalg.eigvals(A)))
    return ms.LinearSystem(
        A=A,
        B=rng.standard_normal((d_x, d_u)),
        Bw=rng.standard_normal((d_x, d_x)),
        C=rng.standard_normal((d_y, d_x)),
        Dv=rng.uniform(0.3, 1.5) * np.eye(d_y),
    )


ordering_rng = ms.random_generator(5)
largest_radius = 0.0
for _ in range(40):
    candidate = random_partially_observed(ordering_rng)
    errors = ms.system_limits(candidate, int(ordering_rng.integers(1, 7))).losses
    slack = 1e-9 * errors["SS"]
    assert errors["MS"] <= errors["I"] + slack and errors["I"] <= errors["SS"] + slack
    largest_radius = max(largest_radius, ms.single_step_spectral_radius(candidate))
print(f"MS <= I <= SS held on 40 random systems; largest rho(G_y) = {largest_radius:.4f}")
assert largest_radius <= 1

# %% [markdown]
# (lemma-b-1)=
# ## The spectral-radius lemma and the Example
#
# > **Lemma B.1.** If $\rho(A) < 1$, the population single-step coefficient satisfies $\rho(G_y)\le 1$.
#
# **Proof.** $G_y = \Sigma_{y+}\Sigma_y^{-1}$ with $\Sigma_{y+} = \mathbf E[y_{t+1}y_t^\top]$. The joint
# covariance of $(y_t, y_{t+1})$ is $\begin{bmatrix}\Sigma_y & \Sigma_{y+}^\top\\ \Sigma_{y+} & \Sigma_y\end{bmatrix}\succeq 0$,
# so the Schur complement gives $\Sigma_y - \Sigma_{y+}^\top\Sigma_y^{-1}\Sigma_{y+}\succeq 0$, i.e.
# $M^\top M\preceq I$ for $M = \Sigma_y^{-1/2}\Sigma_{y+}\Sigma_y^{-1/2}$. $G_y$ is similar to
# $M$, so $\rho(G_y) = \rho(M)\le\|M\|_2\le 1$. (The paper writes $\Sigma_{y+}$ in both
# off-diagonal blocks and squares $M$, which assumes $\Sigma_{y+}$ symmetric — true for scalar
# outputs; the version above covers $d_y > 1$.) The random systems above confirm it.
#
# The bound is all one gets: $\rho(G_y)$ can be much closer to 1 than $\rho(A)$, so that
# rolling the single-step model out compounds errors over long horizons even though the
# system forgets quickly. The paper's Example: $A = \begin{bmatrix}0.9 & 1\\ 0 & 0.9\end{bmatrix}$,
# $B_w = I$, $C = [1\ \ 0]$, $D_v = 1$, where it reports $\rho(G_y) = 0.99$ while $\rho(A) = 0.9$.

# %% tags=["checks: Example"]
# NBVAL_CHECK_OUTPUT
example = ms.example_system()
rho_direct = ms.single_step_spectral_radius(example)
rho_printed = ms.spectral_radius(ms.paper_single_step_coefficient(example))
print(f"rho(A) = {example.spectral_radius:.6g}")
print(f"rho(C A Sigma_x C^T Sigma_y^-1)  = {rho_direct:.6g}   (the single-step limit)")
print(f"rho(C A Sigma_x̂ C^T Sigma_y^-1) = {rho_printed:.6g}   (the formula as printed)")
assert round(rho_direct, 2) == 0.99  # the paper's value, with the corrected G_y
assert round(rho_printed, 2) == 0.97  # what the printed formula would give


# %% [markdown]
# The Example's value $0.99$ is **confirmed** for the true single-step limit
# ($0.98895$); the matrix as printed in the Example and Lemma B.1 would give $0.969$. This is
# further evidence that the erratum above is a typo in the formula, not in the numerics.

# %% [markdown]
# (fig-2)=
# ## Fig. 2 at reduced scale
#
# $\mathbf E[L(\hat f_H)]$ against $N$ for $a = 0.5, 0.75, 0.9$ and $H = 5$. The three biases
# differ by less than 1 % here, so we plot $\mathbf E L(\hat G_N) - B(MS)$ to make the gaps
# visible; dashed lines are $B(\cdot) - B(MS)$ from the closed forms, bands ±1 standard error.

# %%
MC_DATASETS, MC_LENGTHS = FIG2.datasets["chapter"], FIG2.lengths("chapter")
MC_SEED = ms.shifted_seed(FIG2.chapter_seed)
monte_carlo = {
    a: ms.loss_curves(ms.misspecified_system(a), HORIZON, MC_LENGTHS, MC_DATASETS, seed=MC_SEED)
    for a in A_VALUES
}
for a, curves in monte_carlo.items():
    failed = np.sum(~curves.converged)
    print(f"a = {a}: {failed} of {curves.converged.size} fits of I did not converge")
note = (
    f"Reduced scale: {MC_DATASETS} datasets, {MC_LENGTHS.size} values of N from {MC_LENGTHS.min()} "
    f"to {MC_LENGTHS.max()}, seed {MC_SEED}. The paper uses 2,500 datasets and every N up to 3,000."
)
figure = ms.plot.bias_convergence([(a, monte_carlo[a], biases[a]) for a in A_VALUES], note=note)
glue("fig2", figure, display=False)  # shown, numbered and captioned below
plt.close(figure)


# %% [markdown]
# ```{glue:figure} fig2
# :name: "figure-fig2"
#
# **The paper's Fig. 2 at reduced scale.** $\mathbf E L(\hat G_N) - B(\mathrm{MS})$ (not $\mathbf E L$: the three biases differ by less than 1 %) of SS, I and MS against $N$ for $a = 0.5, 0.75, 0.9$ and $H = 5$. Bands: ±1 standard error; dashed: $B(\cdot) - B(\mathrm{MS})$ from the closed forms.
# ```
#


# %% tags=["checks: Prop. IV.4"]
def paired_difference(curves, worse, better, index):
    """E L(worse) - E L(better) at the N of index ``index``, paired, and its standard error."""
    difference = curves.values[worse][:, index] - curves.values[better][:, index]
    return ms.mean_and_standard_error(difference)


smallest, largest = 0, -1
middle = int(np.argmin(np.abs(MC_LENGTHS - 280)))  # a middle N of the grid
for a, curves in monte_carlo.items():
    for name in ("I", "MS"):  # at the smallest N, SS has the lowest loss
        ms.assert_exceeds(
            *paired_difference(curves, name, "SS", smallest), f"SS < {name}, a = {a}, N min"
        )
    for worse, better in (("SS", "I"), ("I", "MS")):  # at the largest N, the limits' order
        ms.assert_exceeds(
            *paired_difference(curves, worse, better, largest),
            f"{better} < {worse}, a = {a}, N max",
        )
    print(
        f"a = {a}: lowest loss at N = {curves.lengths[0]}: "
        f"{min(ms.ESTIMATORS, key=lambda n: curves.mean(n)[0])};\n    at N = {curves.lengths[-1]}: "
        "E L - B = "
        + ", ".join(
            f"{name} {curves.mean(name)[-1] - biases[a][name]:.4f}" for name in ms.ESTIMATORS
        )
    )
# the order is reached later for smaller a: at the middle N, MS already beats I at a = 0.9
# while I still beats MS at a = 0.5
middle_n = int(MC_LENGTHS[middle])
ms.assert_exceeds(
    *paired_difference(monte_carlo[0.9], "I", "MS", middle), f"MS < I, a = 0.9, N = {middle_n}"
)
ms.assert_exceeds(
    *paired_difference(monte_carlo[0.5], "MS", "I", middle), f"I < MS, a = 0.5, N = {middle_n}"
)


# %% tags=["remove-cell"]
glue("middle_n", middle_n, display=False)
# descriptive, for the closing table of the which-predictor chapter: the first N of the grid
# from which the mean losses are in the order MS < I < SS at every larger N (it scatters
# around the onset, and no claim rests on it)
for a, curves in monte_carlo.items():
    means = np.array([curves.mean(name) for name in ("MS", "I", "SS")])
    ordered = (means[0] < means[1]) & (means[1] < means[2])
    if ordered.all():
        first = curves.lengths[0]
    elif ordered[-1]:
        first = curves.lengths[ordered.size - np.argmin(ordered[::-1])]
    else:  # not reached on the grid
        first = -1
    glue(f"crossover_{a}".replace(".", "p"), int(first), display=False)


# %% [markdown]
# Each curve approaches its own dashed line, and the limits are ordered MS < I < SS as
# Prop. IV.4 says. The paper's statement that "the multi-step predictor has the lowest
# asymptotic prediction error, followed by the single-step predictor with a multi-step loss,
# then the single-step predictor" is about the limits, and it holds. At small $N$ the order
# of the *losses* is the reverse: SS, with the fewest parameters and the smallest variance,
# has the lowest loss at the smallest $N$ of the grid, for every $a$; at $N = 3000$ the
# losses are in the limits' order, MS < I < SS, for every $a$. The order is reached later for
# smaller $a$, where the bias gaps are smaller: at $N =$ {glue:text}`middle_n`, MS already
# beats I at $a = 0.9$ while I still beats MS at $a = 0.5$. (The cell above asserts each of
# these comparisons, paired on the same datasets, with more than 3 standard errors of
# margin.) Even at $N = 3000$ every curve is still visibly above its limit: the
# reducible error, of order $1/N$, is comparable to the bias gaps themselves.

# %% [markdown]
# (fig-3)=
# ## Fig. 3: the Example across horizons
#
# For the Example the bias gap between SS and MS grows with the horizon, because
# $\rho(G_y) = 0.99$ makes the rolled-out single-step model decay far more slowly than the
# system. The dotted line is Prop. IV.2 as printed: it is wrong in both directions, too large
# at small $H$ (at $H = 1$ it should be zero) and far too small at large $H$, because it
# uses a single-step coefficient with spectral radius 0.969 instead of 0.989.

# %%
example_table = ms.biases_by_horizon(example, 30, include_paper=True)
figure = ms.plot.bias_gaps_by_horizon(example_table, title="Example of Section IV")
glue("fig3", figure, display=False)  # shown, numbered and captioned below
plt.close(figure)


# %% [markdown]
# ```{glue:figure} fig3
# :name: "figure-fig3"
#
# **The paper's Fig. 3.** The Example's bias gaps $B(\mathrm{SS}) - B(\mathrm{MS})$ and $B(\mathrm I) - B(\mathrm{MS})$ for $H = 1, \dots, 30$ (left) and relative to $B(\mathrm{MS})$ (right); dotted: Prop. IV.2 as printed.
# ```
#


# %% tags=["checks: Fig. 3"]
# NBVAL_CHECK_OUTPUT
def gap_over_ms(name, horizon):
    """B(name) - B(MS) at H, with rounding-level values shown as 0."""
    gap = example_table[name][horizon - 1] - example_table["MS"][horizon - 1]
    return 0.0 if abs(gap) < 1e-8 * example_table["MS"][horizon - 1] else gap


for horizon in (1, 5, 10, 20, 30):
    print(
        f"H = {horizon:2d}: B(SS) - B(MS) = {gap_over_ms('SS', horizon):.6g}, "
        f"B(I) - B(MS) = {gap_over_ms('I', horizon):.6g}"
    )
gaps = example_table["SS"] - example_table["MS"]
# the gap grows with H over this range: each step by more than 1e-9 of the largest loss (the
# closed forms of B(SS) and B(MS) are least squares, exact to about 1e-14 relative)
assert np.all(np.diff(gaps) > 1e-9 * example_table["SS"].max())

# %% [markdown]
# The intermediate predictor recovers most of the gap: fitting the single-step model with
# the multi-step loss chooses a $G_y$ that trades one-step accuracy for a better rollout.

# %% [markdown]
# ## Explore: vary $a$ and $H$
#
# Left: the gaps
# $B(SS) - B(MS)$ and $B(I) - B(MS)$ for horizons $1,\dots,H$ of the partially observed
# system; right: $\rho(G_y)$ of the population single-step model against $a$, beside
# $\rho(A) = \max(a, 0.75)$.
#
#
# **The sliders.** Directly below, the sliders step through a grid fixed when the book is
# built; the live `interact` further down recomputes for any value in Jupyter
# ({ref}`two versions of the sliders <sliders>`).

# %%
precompute_explorer(
    lambda a, H: misspecified_panels(misspecified_explorer(a, H)),
    [0.0, 0.3, 0.5, 0.6, 0.75, 0.9, 0.95],
    [1, 2, 5, 10, 15, 20],
    initial=(0.9, 10),
    alt="bias gaps of SS and I over MS and the single-step spectral radius",
)


# %% tags=["remove-output"]
live_explorer(
    lambda a, H: misspecified_panels(misspecified_explorer(a, H)),
    first=("a", 0.9, 0.0, 0.98, 0.01),
    horizon=(10, 1, 20),
)

# %% [markdown]
# ## What this chapter confirms and corrects
#
# | paper | verdict | evidence |
# | --- | --- | --- |
# | Innovations form and loss decomposition | confirmed | direct route and innovations route agree to rounding; simulation agrees |
# | Prop. IV.1, $B(MS)$ | confirmed | formula = direct minimum of $L$ to $10^{-10}$; long simulation |
# | Prop. IV.2, $B(SS)$ | **corrected** | $G_y = CA\Sigma_xC^\top\Sigma_y^{-1}$, not $CA\Sigma_{\hat x}C^\top\Sigma_y^{-1}$; $H = 1$ contradiction; long simulation |
# | Prop. IV.3, $B(I)$ as a minimum over $S$ | confirmed | multi-start minimum; long simulation |
# | Prop. IV.4, MS ≤ I ≤ SS | confirmed (for the limits) | random systems, with inputs and $d_y = 2$; at finite $N$ the order of the losses can differ |
# | Lemma B.1, $\rho(G_y)\le1$ | confirmed; proof fixed for $d_y>1$ | random systems |
# | Example, $\rho(G_y) = 0.99$ | confirmed (with the corrected $G_y$) | 0.98895; the printed matrix gives 0.969 |
# | Figs. 2 and 3 | reproduced at reduced scale | above |
