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
# (chapter-finite-n)=
# # The finite-$N$ theory: $B(X) + v_X/N$
#
# The paper, and the chapters before this one, answer the question "which predictor wins as
# $N\to\infty$?": in the well-specified case all three converge to the truth and the
# single-step predictor has the smallest estimation error (Prop. III.4); in the misspecified
# case the multi-step predictor has the smallest bias (Prop. IV.4). Someone who has a system
# and a dataset asks a different question: *I have $N$ samples and need $H$-step forecasts;
# which of SS, I and MS should I fit now?* This chapter answers it to order $1/N$:
#
# $$\mathbf E\,L(\hat G^X_N) = B(X) + \frac{v_X}{N} + o(1/N), \qquad X\in\{\mathrm{SS}, \mathrm I, \mathrm{MS}\},$$
#
# with the biases $B(X)$ of {ref}`chapter-misspecified` and **reducible errors** $v_X$
# derived here for the misspecified setting, where the paper gives none. The curves
# cross at the lengths $N^\star(X, Y) = (v_Y - v_X)/(B(X) - B(Y))$: below $N^\star$ the
# estimator with the smaller variance wins, above it the one with the smaller bias. We derive
# $v_X$, check it and the crossovers against a Monte Carlo on four systems, show where the
# $1/N$ expansion breaks (small $N$) and recover Section III in the well-specified case;
# {ref}`chapter-which-predictor` puts it to use (`msbook advise`).

# %%
import matplotlib.pyplot as plt
import numpy as np
from myst_nb import glue

import msbook as ms

HORIZON = 5  # the paper's horizon for its misspecified system (Fig. 2)
A_VALUES = (0.5, 0.75, 0.9)
PAIRS = (("SS", "I"), ("SS", "MS"), ("I", "MS"))  # the crossing pairs (X, Y), X better below


def quote(**values):
    """Glue each value under its name, for the text, without showing it here."""
    for name, value in values.items():
        glue(name, value, display=False)


# %% [markdown]
# (which-theory)=
# ## The theory: $v_X$ when the model is misspecified
#
# `msbook.theory.finite_sample` implements what follows; its module docstring has the details.
#
# **The estimators as functions of a second moment.** Stack
# $w_t = [z_t;\ Y_t] = [y_t;\ u_{t:t+H-1};\ y_{t+1:t+H}]$ and let
# $\hat\Sigma = \frac1n\sum_{t=1}^n w_tw_t^\top$, $n = N - H$, with stationary value $\Sigma$.
# Least squares does not see the scale of its Gram matrices, so
# $\hat G^{MS} = \varphi_{MS}(\hat\Sigma) = \hat\Sigma_{Yz}\hat\Sigma_{zz}^{-1}$ and
# $\hat G^{I} = \mathcal G(\varphi_I(\hat\Sigma))$ with
# $\varphi_I(\Sigma) = \arg\min_\theta f(\theta;\Sigma)$, $f(\theta;\Sigma) = \operatorname{tr}(\Sigma\,Q(\theta))$,
# $Q(\theta) = [-\mathcal G(\theta),\ I]^\top[-\mathcal G(\theta),\ I]$ (the per-sample multi-step loss, linear in $\Sigma$) and
# $\theta = (G_y, G_u)$. SS is the least-squares map on its *own* Gram $\hat\Sigma_1$ of
# $[y_t;\ u_t;\ y_{t+1}]$, rolled out. Write $h_X = L\circ\mathcal G\circ\varphi_X$: then
# $L(\hat G^X_N) = h_X(\hat\Sigma)$ and $B(X) = h_X(\Sigma)$.
#
# **The expansion.** With $\delta = \hat\Sigma - \Sigma$ (mean $O(1/N)$, covariance $O(1/N)$),
# Taylor's theorem to second order gives
#
# $$v_X = \lim_{N\to\infty} N\bigl(\mathbf E L(\hat G^X_N) - B(X)\bigr) = \langle\nabla h_X,\ \lim_N N\,\mathbf E\delta\rangle + \tfrac12\langle\nabla^2 h_X,\ \Omega\rangle,$$
#
# where $\Omega = \lim_N N\operatorname{Cov}(\operatorname{vec}\hat\Sigma)$ is the **long-run
# covariance** of the sample second moment (we assume, as the paper does for Section III,
# that the remainder is uniformly integrable).
#
# **The long-run covariance, in closed form.** Every signal is Gaussian, so Isserlis'
# theorem reduces the fourth moments to second moments:
#
# $$\Omega_{ab,cd} = \sum_{\tau\in\mathbb Z}\Gamma_{ac}(\tau)\Gamma_{bd}(\tau) + \Gamma_{ad}(\tau)\Gamma_{bc}(\tau), \qquad \Gamma(\tau) = \mathbf E[w_tw_{t+\tau}^\top].$$
#
# In the well-specified case the residual of the true predictor is future noise, so only the
# lags $|\tau| < H$ contribute (Section III). Here the residuals are serially correlated at
# *every* lag and the sum is infinite. It converges geometrically, and it can be summed
# exactly: for $\tau = H + k$, $k\ge 1$, all the noise in $w_t$ is older than that in
# $w_{t+\tau}$, so $\Gamma(H+k) = a\,(A^k)^\top\Psi^\top$ with $a = \mathbf E[w_tx_{t+H}^\top]$
# and $w_s = \Psi x_s + (\text{noise independent of the past})$. A quadratic function $q$ of
# $\Gamma$ is then a quadratic form in $X_k = (A^k)^\top$, and its tail sum is
# $\sum_m\lambda_m\,[q(aV_m\Psi^\top) + q(\Psi V_m^\top a^\top)]$ with $(\lambda_m, V_m)$ the
# eigenpairs of $T = \sum_{k\ge1}\operatorname{vec}X_k\operatorname{vec}X_k^\top$, the solution
# of a Lyapunov equation (`finite_sample.long_run_sum`). No truncation, no error bound needed.
#
# **The second-order term.** MS and I are minimisers of the loss (over all $G$, and over
# the rolled-out class), so $\nabla h_X = 0$ at their limits. The implicit function theorem
# on $\nabla_\theta f(\theta;\Sigma) = 0$ needs a nondegenerate interior minimiser, a Hessian
# $J\succ0$ at $\theta_X$ (`finite_sample` refuses a system whose $J$ is singular), and gives $D\varphi_X[E] = -J^{-1}g(E)$ with
# $g_i(E) = \operatorname{tr}(q_iE)$, $q_i = \partial Q/\partial\theta_i$ and
# $J = \nabla^2_\theta L(\mathcal G(\theta_X))$, the *full* Hessian: when the model is
# misspecified the residual does not vanish and its curvature term stays. Then
# $D^2h_X[E,E] = g(E)^\top J^{-1}g(E)$ and
#
# $$v_X = \tfrac12\operatorname{tr}(J^{-1}S), \qquad S = \lim_N N\operatorname{Cov}\,g(\hat\Sigma)\quad(X = \mathrm I, \mathrm{MS}),$$
#
# the misspecified sandwich with the long-run score covariance $S$. For MS, with
# $e_t = Y_t - G_{MS}z_t$, it reads
# $v_{MS} = \sum_\tau\operatorname{tr}(\Sigma_{zz}^{-1}\Gamma_{zz}(\tau))\operatorname{tr}\Gamma_{ee}(\tau) + \operatorname{tr}(\Gamma_{ez}(\tau)\Sigma_{zz}^{-1}\Gamma_{ze}(\tau))$;
# the second term pairs the residual with later regressors and vanishes when well specified.
#
# **SS, whose limit does not minimise the loss.** The single-step limit minimises the
# one-step loss, not $L$, so $\nabla\ell(\theta_{SS})\neq0$ ($\ell = L\circ\mathcal G$) and
# two terms appear that Section III does not have. The Hessian of the composite
# $h_{SS} = \ell\circ\varphi_{SS}$ carries a cross term with the loss gradient,
#
# $$D^2h_{SS}[E,E] = \nabla^2\ell\,[D\varphi E, D\varphi E] + \nabla\ell\cdot D^2\varphi_{SS}[E,E], \qquad D^2\varphi_{SS}[E,E] = -2\,D\varphi_{SS}[E]\,E_{zz}\Sigma_{1,zz}^{-1},$$
#
# and the first-order term no longer vanishes: the rollouts start at $x_0 = 0$, so
# $\mathbf E\hat\Sigma = \Sigma - \frac1n\Psi(Z - A^nZA^{n\top})\Psi^\top$ with
# $Z = \sum_{t\ge1}A^t\Sigma_xA^{t\top}$, and $\langle\nabla h_{SS}, \lim N\mathbf E\delta\rangle = -\langle\nabla h_{SS}, \Psi Z\Psi^\top\rangle$,
# the *start-up term* (zero from a stationary start, and zero for MS and I). It is a small share
# of $v_{SS}$ on the paper's system at $a = 0.5$ and $0.75$ ({glue:text}`startup_share_0p5:.1f` %
# and {glue:text}`startup_share_0p75:.1f` %), below the standard error that the $v_X$ checks
# below allow ({glue:text}`se_bound_pct:.0f` % of $v_X$), so they cannot see it there; it is a
# large one at $a = 0.9$ ({glue:text}`startup_share_0p9:.0f` %). `tests/test_finite_sample.py`
# checks the term on its own, against raw simulated Grams.
#
# **Crossovers.** Two lines $B(X) + v_X s$ and $B(Y) + v_Y s$ in $s = 1/N$ with
# $B(X) > B(Y)$ and $v_X < v_Y$ cross once, at the $N^\star(X, Y) = (v_Y - v_X)/(B(X) - B(Y))$ of
# the introduction; the best predictor at each $N$ is the lower envelope of the three lines
# (`advice.best_by_length`).

# %%
# NBVAL_CHECK_OUTPUT
theory = {a: ms.finite_sample_constants(ms.misspecified_system(a), HORIZON) for a in A_VALUES}
for a, constants in theory.items():
    v_x, startup = constants.reducible_error, constants.first_order["SS"]
    glue(f"startup_share_{a}".replace(".", "p"), 100 * abs(startup) / v_x["SS"], display=False)
    crossings = ", ".join(f"N*({x}, {y}) = {n:.0f}" for (x, y), n in constants.crossovers().items())
    print(
        f"a = {a}: v = "
        + ", ".join(f"{n} {v_x[n]:.2f}" for n in ms.ESTIMATORS)
        + f" (SS start-up term {startup:.2f});\n    {crossings}"
    )

# %% [markdown]
# (which-monte-carlo)=
# ## Checking $v_X$ and $N^\star$ against a Monte Carlo
#
# The book's Monte Carlo (`montecarlo.loss_curves`: one rollout from $x_0 = 0$ per dataset,
# SS, I and MS fitted at every $N$ of a grid, each scored with its exact population loss)
# on four systems: the paper's at $a = 0.5, 0.75, 0.9$, and a **noisy-sensor** variant
# ($a = 0.75$, $D_v = 2.5$) met in {ref}`which-noise`. It needs thousands of datasets per
# system, so it runs as `msbook reproduce finite_n --scale paper` and this chapter reads its
# committed summary (the cell below asserts that the summary is of this code's configuration
# and that its theory is this code's theory; {doc}`paper_scale` shows its time, and
# `tests/test_figures.py` checks a small fresh run against it). Like
# `finite_n_checks.monte_carlo_excess_curves`, the run subtracts from each dataset's loss the
# first-order control variate $\langle\nabla h_X, \hat\Sigma - \mathbf E\hat\Sigma\rangle$
# (exactly mean zero, with $\mathbf E\hat\Sigma$ at each $N$ in closed form), which removes
# the $O(N^{-1/2})$ fluctuation of SS's loss.
#
# * **$v_X$**: each dataset's $N(L - B - \text{control})$ over the lengths from the reliable
#   length on is fitted by $v + w/N$ (`MonteCarloCurves.extrapolated_constant`), so the
#   $O(1/N^2)$ remainder is fitted rather than read as a discrepancy; the intercept must lie
#   within 3 standard errors of $v_X$.
# * **$N^\star$**: the paired differences $L(\hat G^X_N) - L(\hat G^Y_N)$ on the same
#   datasets are fitted by $b + c/N + d/N^2$ (the expansion with its $O(1/N^2)$ remainder)
#   over the lengths near the sign change of their mean; the root of the mean polynomial
#   gets its standard error by the delta method (`finite_n_checks.monte_carlo_crossover`).
#   The standard error is the root's precision; its accuracy, the bias of the fitted form,
#   is measured on curves with known roots (below).

# %% tags=["checks: Finite-N constants v_X"]
# the committed run, checked against this code's configuration (systems, N, datasets, seed)
FINITE_N = ms.load_summary("finite_n", seed=ms.FIGURE_SETTINGS["finite_n"].chapter_seed)
config, mc_summary = FINITE_N["config"], FINITE_N["systems"]
MC_DATASETS, MC_LENGTHS = config["n_datasets"], np.asarray(config["lengths"])
SE_BOUND = 0.04  # the v_X checks must resolve v_X to this relative standard error
mc_systems = ms.finite_n_systems(config)
mc_constants = {label: ms.finite_sample_constants(s, HORIZON) for label, s in mc_systems.items()}
mc_reliable = {label: ms.reliable_length(s, HORIZON) for label, s in mc_systems.items()}
for label, summary in mc_summary.items():  # the summary's theory is this code's theory
    v_x = mc_constants[label].reducible_error
    assert all(np.isclose(summary["variance"][n], v_x[n], rtol=1e-9) for n in ms.ESTIMATORS)
    assert summary["reliable_length"] == mc_reliable[label]
    print(
        f"{label}: {FINITE_N['unconverged_I_fits'][label]} of "
        f"{MC_DATASETS * MC_LENGTHS.size} fits of I did not meet the gradient tolerance"
    )
extrapolated = {
    label: {n: (e["estimate"], e["standard_error"]) for n, e in s["extrapolated_constant"].items()}
    for label, s in mc_summary.items()
}
for label, constants in extrapolated.items():
    v_x = mc_constants[label].reducible_error
    line = ", ".join(f"{n} {v_x[n]:.1f} vs {m:.1f} ± {e:.1f}" for n, (m, e) in constants.items())
    print(f"{label}: v_X (theory vs Monte Carlo):\n    {line}")
    for name, (estimate, error) in constants.items():
        assert abs(estimate - v_x[name]) < 3 * error, (label, name)
        assert error < SE_BOUND * v_x[name]  # a check with teeth

# %% tags=["checks: Crossover lengths N*", "hide-input"]
roots = ms.crossover_roots(FINITE_N)
stars = {(label, p): n for label, c in mc_constants.items() for p, n in c.crossovers().items()}
assert set(roots) == set(stars)  # the summary's N* are this code's
for key, root in roots.items():
    assert np.isclose(root.theory, stars[key], rtol=1e-9)
    print(root)
    for part, value in zip(("star", "mc", "mcse"), root[2:], strict=True):
        glue(f"{part}_{root.slug}", value, display=False)  # for the text and the closing table
print("reliable from N = " + ", ".join(f"{n} ({label})" for label, n in mc_reliable.items()))
# no crossover to MS comes significantly earlier than the theory's (by more than 2 SE) ...
assert all(root.z > -2 for root in roots.values() if root.pair[1] == "MS")
# ... and I -> MS comes later than the theory's, every time
late = {label: roots[label, ("I", "MS")] for label in mc_summary}
for label, root in late.items():
    ms.assert_exceeds(root.delay, root.standard_error, f"N*(I, MS) later than N* at {label}")
# N*(I, MS) lies above the reliable length at a = 0.5 only
assert [label for label, root in late.items() if root.theory > mc_reliable[label]] == ["a = 0.5"]
# the noisy-sensor system: SS has the LARGER reducible error v_X and loses to I from N = 30
# on; only at the shortest datasets, far below the reliable length, does it win
noisy_v, NOISY_FROM = mc_constants["noisy sensor"].reducible_error, 30
mean, error = ms.summary_arrays(mc_summary["noisy sensor"]["paired_difference"]["SS->I"])
assert noisy_v["SS"] > noisy_v["I"] and mean[0] < -3 * error[0]
assert np.all((mean > 3 * error)[MC_LENGTHS >= NOISY_FROM])
figure = ms.plot.crossover_checks(
    ms.finite_n_panels(mc_summary, MC_LENGTHS, mc_constants),
    note=f"{MC_DATASETS} datasets per system, {MC_LENGTHS.size} lengths from "
    f"{MC_LENGTHS[0]} to {MC_LENGTHS[-1]}, seed {FINITE_N['config']['seed']}, H = {HORIZON}",
)
glue("fig_crossovers", figure, display=False)
plt.close(figure)

# %% tags=["checks: Crossover lengths N*", "hide-input"]
PAPER = ms.load_summary("crossovers")
paper_roots = ms.crossover_roots(PAPER)
PRECISION = 0.02  # every root's standard error at most this fraction of it
ACCURACY = 0.5  # every root's bias, on curves like the run's, below this many of its SEs
# accuracy: the root's fit on simulated runs of this run's size, on quartics in 1/N fitted to
# its nine mean curves (the known roots), with its noise; and a straight line b + c/N
known = ms.known_root_curves(PAPER, FINITE_N)
simulated = ms.simulated_crossover_check(known)
straight = ms.simulated_crossover_check(known, degree=1)
for (a, key), check in simulated.items():
    dof = known[a, key].lengths.size - 5
    assert known[a, key].chi2 < dof + 4 * np.sqrt(2 * dof)  # the quartic describes the run
    assert abs(check.bias) < ACCURACY * check.standard_error, (a, key)
    assert 0.8 < check.standard_error / check.spread < 1.2, (a, key)  # the SE is the spread
    print(
        f"a = {a}: N*({key}) known {check.root:.1f}: bias {check.bias:+.2f} = "
        f"{check.bias / check.standard_error:+.2f} SE (straight line "
        f"{straight[a, key].bias / straight[a, key].standard_error:+.1f} SE)"
    )
significantly_late, agreeing = {}, []
for key, root in paper_roots.items():
    claim = f"N*({root.name}) at {root.system}"
    print(root)
    assert root.relative_error <= PRECISION and root.z > -3  # none comes earlier than N*
    if root.z > 3:
        significantly_late[claim] = ms.assert_exceeds(root.delay, root.standard_error, claim)
    else:
        agreeing.append(claim)
    ours = roots[key]  # the finite_n run (another seed, other lengths) agrees with this one
    error = np.hypot(ours.standard_error, root.standard_error)
    ms.assert_agrees(ours.monte_carlo, root.monte_carlo, error, f"{claim}: both runs", within=4)
    for part, value in zip(("star", "mc", "mcse"), root[2:], strict=True):
        glue(f"paper_{part}_{root.slug}", value, display=False)
    glue(f"paper_late_pct_{root.slug}", root.late_percent, display=False)
# where N*(I, MS) lies below the reliable length (a = 0.75, 0.9) it is the latest, relative to
# the theory; at a = 0.5, far above it, it is later than the theory's by less than both
# crossovers out of SS (each by its combined standard errors)
for label in ("a = 0.5", "a = 0.75", "a = 0.9"):
    i_ms = paper_roots[label, ("I", "MS")]
    below = i_ms.theory < mc_reliable[label]
    for other in (paper_roots[label, pair] for pair in PAIRS[:2]):
        ms.assert_exceeds(
            (i_ms.ratio - other.ratio) * (1 if below else -1),
            np.hypot(i_ms.standard_error / i_ms.theory, other.standard_error / other.theory),
            f"N*(I, MS) {'later' if below else 'less late'} than N*({other.name}) at {label}",
        )
least_late = min(significantly_late, key=significantly_late.get)
print(
    f"{len(significantly_late)} of 9 later than the theory's by more than 3 SE\n    (the least, "
    f"{least_late}, by {significantly_late[least_late]:.1f});\n    within 3 SE: "
    f"{', '.join(agreeing)}"
)

# %% tags=["remove-cell"]
ss_late = [root.late_percent for root in paper_roots.values() if root.pair[0] == "SS"]
chapter_se_pct = [100 * roots[key].relative_error for key in paper_roots]
quote(
    se_bound_pct=100 * SE_BOUND,
    noisy_from=NOISY_FROM,
    mc_datasets=MC_DATASETS,
    mc_shortest=int(MC_LENGTHS[0]),
    late_ratio_noisy_sensor=late["noisy sensor"].ratio,
    paper_ss_late_min=min(ss_late),
    paper_ss_late_max=max(ss_late),
    paper_datasets=PAPER["config"]["n_datasets"],
    paper_largest_se_pct=100 * max(root.relative_error for root in paper_roots.values()),
    paper_precision_pct=100 * PRECISION,
    paper_late_count=len(significantly_late),
    paper_agreeing=" and ".join(agreeing) if agreeing else "none",
    paper_least_late=least_late,
    paper_least_late_z=significantly_late[least_late],
    accuracy_bound=ACCURACY,
    accuracy_repeats=next(iter(simulated.values())).repeats,
    accuracy_bias_max=max(abs(c.bias) / c.standard_error for c in simulated.values()),
    accuracy_se_off_pct=max(100 * abs(c.standard_error / c.spread - 1) for c in simulated.values()),
    noisy_v_SS=noisy_v["SS"],
    noisy_v_I=noisy_v["I"],
    noisy_mc_v_SS=extrapolated["noisy sensor"]["SS"][0],
    noisy_mc_v_I=extrapolated["noisy sensor"]["I"][0],
    chapter_se_pct_min=min(chapter_se_pct),
    chapter_se_pct_max=max(chapter_se_pct),
)
for a in ("0.75", "0.9"):
    check, tag = straight[a, "I->MS"], "a" + a.replace(".", "p")
    glue(f"straight_bias_{tag}", check.bias, display=False)
    glue(f"straight_bias_se_{tag}", check.bias / check.standard_error, display=False)
# for the closing table of the which-predictor chapter: v_X, and the onset of the order
# MS < I < SS (the latest crossover) in the theory and in both runs
for a in A_VALUES:
    label, tag = f"a = {a}", f"a{a}".replace(".", "p")
    latest = max((paper_roots[label, p] for p in PAIRS), key=lambda root: root.monte_carlo)
    onset = max(theory[a].crossovers().values())
    assert latest.pair == (("I", "MS") if a == 0.5 else ("SS", "I"))  # as the table's text says
    assert abs(latest.theory - onset) < 1e-9 * onset  # the same closed form
    if a == 0.75:  # on time
        ms.assert_agrees(latest.monte_carlo, onset, latest.standard_error, f"onset, {a}", within=3)
    else:  # the theory's onset is early
        ms.assert_exceeds(latest.delay, latest.standard_error, f"onset early at a = {a}")
    order_mc = max(root.monte_carlo for root in roots.values() if root.system == label)
    quote(**{f"v_{name}_{tag}": theory[a].reducible_error[name] for name in ms.ESTIMATORS})
    quote(**{f"onset_early_pct_{tag}": 100 * (1 - onset / latest.monte_carlo)})
    quote(**{f"onset_z_{tag}": latest.z, f"order_theory_{tag}": onset, f"order_mc_{tag}": order_mc})

# %% [markdown]
# ```{glue:figure} fig_crossovers
# :name: "figure-which-crossovers"
#
# **The crossovers against the Monte Carlo.** For each crossing pair $(X, Y)$ the paired difference $\mathbf E[L(\hat G^X_N) - L(\hat G^Y_N)]$ divided by the bias gap $B(X) - B(Y)$, so that the theory is the dashed curve $1 - N^\star/N$ for every pair; bands ±2 standard errors. Markers: the Monte Carlo roots ±2 standard errors; the short ticks at the bottom are the theory's $N^\star$.
# ```
#
# **What the Monte Carlo confirms.** On all four systems the extrapolated $v_X$ lies
# within 3 standard errors of the closed form for every estimator (the cell above asserts
# it, with standard errors below {glue:text}`se_bound_pct:.0f` % of $v_X$).
#
# **The crossovers come later than the theory's.** The {glue:text}`mc_datasets:,` datasets per
# system above resolve a root to {glue:text}`chapter_se_pct_min:.1f` % to
# {glue:text}`chapter_se_pct_max:.1f` % of itself, too coarse to tell a crossover a few per cent
# late from one on time. So `msbook reproduce crossovers --scale paper` computes the same paired
# differences on {glue:text}`paper_datasets:,` datasets per system, on a grid around each theory
# $N^\star$ (its summary, committed, is on {doc}`paper_scale`; the cell above reads it).
#
# A root carries two errors. Its **precision** is its standard error, which more datasets
# shrink: the cell asserts that every root's is at most {glue:text}`paper_precision_pct:.0f` %
# of the root, here at worst {glue:text}`paper_largest_se_pct:.1f` %. Its **accuracy** is the
# bias of the fitted form, which more datasets do not shrink: a polynomial in $1/N$ near the
# sign change only approximates the curve. The cell measures it on curves with known roots:
# quartics in $1/N$ fitted to the run's nine mean curves (each describes its curve to within
# the noise), each simulated {glue:text}`accuracy_repeats:,` times with the run's noise (the
# standard deviation of one dataset's paired difference at each $N$, its correlation across
# $N$, the run's number of datasets). The fit $b + c/N + d/N^2$ is biased by at most
# {glue:text}`accuracy_bias_max:.2f` of a standard error (the cell asserts less than
# {glue:text}`accuracy_bound`), and its stated standard error is the spread of the estimates
# to within {glue:text}`accuracy_se_off_pct:.0f` %. A straight line $b + c/N$ over the same
# lengths is precise but not accurate: it puts $N^\star(\mathrm I, \mathrm{MS})$ late by
# {glue:text}`straight_bias_a0p75:.1f` at $a = 0.75$ and {glue:text}`straight_bias_a0p9:.1f` at
# $a = 0.9$, {glue:text}`straight_bias_se_a0p75:.1f` and {glue:text}`straight_bias_se_a0p9:.1f`
# of its standard errors, from the curvature that the $O(1/N^2)$ remainder gives the curves.
#
# No crossover comes earlier than the theory's, and {glue:text}`paper_late_count` of the nine
# come significantly later (by more than 3 standard errors; the least of them,
# {glue:text}`paper_least_late`, by {glue:text}`paper_least_late_z:.1f`); within 3 standard
# errors of the theory: {glue:text}`paper_agreeing`. The crossovers out of SS differ from the
# theory's by {glue:text}`paper_ss_late_min:+.1f` % to {glue:text}`paper_ss_late_max:+.0f` %; for
# example $N^\star(\mathrm{SS}, \mathrm{MS})$ at $a = 0.5$ is
# {glue:text}`paper_mc_a0p5_SS_MS:.0f` ± {glue:text}`paper_mcse_a0p5_SS_MS:.0f` against the
# theory's {glue:text}`paper_star_a0p5_SS_MS:.0f`. $N^\star(\mathrm I, \mathrm{MS})$ lies below
# the reliable length at $a = 0.75$ and $0.9$, and there it is the latest:
# {glue:text}`paper_mc_a0p75_I_MS:.0f` against {glue:text}`paper_star_a0p75_I_MS:.0f`
# ({glue:text}`paper_late_pct_a0p75_I_MS:+.0f` %) and {glue:text}`paper_mc_a0p9_I_MS:.0f` against
# {glue:text}`paper_star_a0p9_I_MS:.0f` ({glue:text}`paper_late_pct_a0p9_I_MS:+.0f` %; in the
# `finite_n` run a factor {glue:text}`late_ratio_noisy_sensor:.2f` for the noisy sensor). At
# $a = 0.5$ it lies far above the reliable length, and it is late by less than the crossovers out
# of SS, which lie below it: {glue:text}`paper_mc_a0p5_I_MS:.0f` ±
# {glue:text}`paper_mcse_a0p5_I_MS:.0f` against {glue:text}`paper_star_a0p5_I_MS:.0f`
# ({glue:text}`paper_late_pct_a0p5_I_MS:+.1f` %).
#
# **Why.** The $1/N$ theory drops an $O(1/N^2)$ remainder, and the remainder is systematic, not
# noise: more datasets make it plainer, not smaller. At a crossover the two $1/N$ terms are equal
# by construction, so what decides the root is the difference of the two remainders, divided by
# the slope of the difference at the root. The root moves far where the remainder is large, below
# the reliable length, and where the slope is small: I and MS have nearly the same $v$, so their
# difference is the small difference of two large $1/N$ terms. Below the reliable length, where
# $N^\star(\mathrm I, \mathrm{MS})$ lies at $a = 0.75$ and $0.9$, both hold. The theory's
# $N^\star$ is therefore an early estimate, a **lower bound** on these systems: MS needs more
# data to overtake I, and SS keeps its lead longer, than the $1/N$ expansion says, because at
# small $N$ the expansion underestimates the losses of the larger models by more
# ({ref}`which-small-n`). The theory stays the fast first answer; where a crossover matters, a
# Monte Carlo of the user's own system gives the finite-$N$ one:
# `msbook advise ... --monte-carlo DATASETS` (`finite_n_checks.monte_carlo_advice`) adds
# $\mathbf E L$ at $N$ and the crossovers near each theory $N^\star$, with standard errors.
#
# **The noisy sensor.** With $D_v = 2.5$ the single-step predictor has the *larger* variance
# constant, $v_{SS} =$ {glue:text}`noisy_v_SS:.0f` against $v_I =$ {glue:text}`noisy_v_I:.0f`
# (Monte Carlo {glue:text}`noisy_mc_v_SS:.0f` and {glue:text}`noisy_mc_v_I:.0f`), on top of its
# larger bias, so the theory says SS loses to I at every $N$. The Monte Carlo agrees from $N =$
# {glue:text}`noisy_from` on (significantly, at every length of the grid from there, asserted
# above); only on the shortest datasets ($N =$ {glue:text}`mc_shortest`, far below the reliable
# length) does SS win. "SS has the fewest parameters, so it wins at small $N$" is not a theorem
# when the model is misspecified.
#
# (which-small-n)=
# ## Where the expansion breaks: small $N$
#
# The expansion drops an $O(1/N^2)$ remainder; how large it is depends on how much a sample
# of the system is worth. A yardstick that needs no simulation is the relative error of the
# sample Gram of the regressor $z_t$,
#
# $$q = \lim_N N\,\mathbf E\bigl\|\Sigma_{zz}^{-1/2}(\hat\Sigma_{zz} - \Sigma_{zz})\Sigma_{zz}^{-1/2}\bigr\|_F^2 = \sum_{\tau\in\mathbb Z}\operatorname{tr}(\Sigma_{zz}^{-1}\Gamma_{zz}(\tau)\Sigma_{zz}^{-1}\Gamma_{zz}(\tau)) + \operatorname{tr}(\Sigma_{zz}^{-1}\Gamma_{zz}(\tau))^2$$
#
# (Isserlis again, the same closed-form lag sum; `advice.gram_error_constant` returns $q/d_z$,
# which is $d_z + 1$ for white regressors and grows with the correlation time). We call $N$
# **reliable** when $N\ge c\,q/d_z$ with $c =$ {glue:text}`reliable_factor:.0f`
# (`advice.RELIABLE_FACTOR`, `advice.reliable_length`): when the root-mean-square relative error
# of the sample Gram per regressor dimension, $\sqrt{q/(d_zN)}$, is at most $1/\sqrt c$. The
# factor is calibrated, not derived. The paper-scale crossover run measures
# $N(\mathbf EL - B)/v_X$ on the paper's three systems at every length of its grid, and the
# tolerance holds from $c\,q/d_z$ on for any $c$ above {glue:text}`paper_factor_needed:.1f` (the
# cell below asserts that the package's $c$ is above it). The cell also checks it on this
# chapter's four systems: from the reliable length on, $N(\mathbf EL - B)$ is within
# {glue:text}`ratio_tolerance_pct:.0f` % of $v_X$ for every estimator (with 3 standard errors of
# slack). That slack is wide; the paper-scale crossover run measures the ratio to a standard
# error of at most {glue:text}`paper_ratio_largest_se_pct:.1f` %, and there the worst ratio from
# the reliable length on is {glue:text}`paper_worst_ratio_pct:+.1f` % ±
# {glue:text}`paper_worst_ratio_se_pct:.1f` % ({glue:text}`paper_worst_ratio_name` at $a =$
# {glue:text}`paper_worst_ratio_a`, $N =$ {glue:text}`paper_worst_ratio_length`): within
# {glue:text}`ratio_tolerance_pct:.0f` % at its point estimate, close to the edge of it.

# %% tags=["checks: Small-N breakdown of the expansion"]
scaled = {  # N (E L - B) and its standard error, per system and estimator
    label: {name: ms.summary_arrays(entry) for name, entry in summary["scaled_excess"].items()}
    for label, summary in mc_summary.items()
}
figure = ms.plot.expansion_ratios(
    [
        (label, MC_LENGTHS, scaled[label], mc_constants[label].reducible_error, mc_reliable[label])
        for label in scaled
    ],
    note="the same Monte Carlo; grey band: ±10 %",
)
glue("fig_small_n", figure, display=False)
plt.close(figure)
RATIO_TOLERANCE = ms.RELIABLE_TOLERANCE
worst_reliable, worst_small = {}, {}
for label, by_name in scaled.items():
    v_x, reliable = mc_constants[label].reducible_error, MC_LENGTHS >= mc_reliable[label]
    ratios = {name: (m / v_x[name], e / v_x[name]) for name, (m, e) in by_name.items()}
    # from the reliable length on: within RATIO_TOLERANCE (plus 3 SE) for every estimator
    worst_reliable[label] = max(
        np.max(np.abs(r[reliable] - 1) - 3 * e[reliable]) for r, e in ratios.values()
    )
    assert worst_reliable[label] < RATIO_TOLERANCE, label
    # at the smallest N of the grid (15) the expansion is off by more than 50 % for MS
    assert MC_LENGTHS[0] == 15
    worst_small[label] = ratios["MS"][0][0]
    assert worst_small[label] > 1.5, label
    print(
        f"{label}: reliable from N = {mc_reliable[label]}; largest |ratio - 1| - 3 SE there:"
        f" {worst_reliable[label]:.3f};\n    MS at N = 15: {worst_small[label]:.2f} x v_MS"
    )
# the paper-scale run: the worst ratio from the reliable length on, at its point estimate, and
# the calibration: the smallest factor c such that, on each of the paper's systems, every
# estimator's ratio is within the tolerance at every N of the grid above c q / d_z
calibration = ms.reliable_length_calibration(PAPER, RATIO_TOLERANCE)
worst, factor_needed = calibration.worst, calibration.factor_needed
assert abs(worst[3] - 1) < RATIO_TOLERANCE
assert factor_needed < ms.RELIABLE_FACTOR
print(f"paper scale: the tolerance holds from c q / d_z on for any c above {factor_needed:.1f}")
print(
    f"paper scale: worst N (E L - B) / v_X from the reliable length on:\n    {worst[3]:.3f} "
    f"± {worst[4]:.3f} ({worst[1]} at a = {worst[0]}, N = {worst[2]})"
)
quote(
    paper_worst_ratio_pct=100 * (worst[3] - 1),
    paper_ratio_largest_se_pct=100 * calibration.largest_standard_error,
    paper_factor_needed=factor_needed,
    paper_worst_ratio_se_pct=100 * worst[4],
    paper_worst_ratio_name=worst[1],
    paper_worst_ratio_a=worst[0],
    paper_worst_ratio_length=worst[2],
    ratio_tolerance_pct=100 * RATIO_TOLERANCE,
    reliable_factor=ms.RELIABLE_FACTOR,
)

# %% [markdown]
# ```{glue:figure} fig_small_n
# :name: "figure-which-small-n"
#
# **Where the $1/N$ expansion holds.** The Monte Carlo $N(\mathbf EL(\hat G_N) - B(X))$ divided by $v_X$, against $N$ in units of the reliable length; bands ±2 standard errors, grey ±10 %.
# ```
#
# Below the reliable length the expansion is off by up to a factor at the shortest datasets.
# Mostly it *underestimates* the losses, and in absolute terms most for MS, with its
# $Hd_y(d_y + Hd_u)$ coefficients; for SS it can also overestimate them ($a = 0.5$, the noisy
# sensor). So at small $N$ the advice leans towards MS more than it should (the late crossovers
# to MS above); `msbook advise` warns whenever $N$ or a crossover lies below the reliable length.
#
# (which-small-n-h2)=
# ### At $H = 2$: SS ahead of I where the theory has I ahead
#
# At $H = 2$, $B(\mathrm I)$ and $v_I$ are both below SS's at $a = 0.5$ and $0.75$, so $B + v/N$
# has I ahead at every $N$ ({ref}`which-decision`), the shortest datasets included, which lie
# below the reliable length. A Monte Carlo at $N = 12$ and $N = 100$ measures them.

# %% tags=["checks: Small-N breakdown of the expansion"]
# H = 2 below the reliable length: SS beats I at N = 12, where B + v/N has I ahead. The
# Monte Carlo's E[L(Ĝ^SS_N) - L(Ĝ^I_N)] from paired differences on the same datasets (rollouts
# from x_0 = 0, each loss less its control variate), against B(SS) - B(I) + (v_SS - v_I) / N
SHORT_LENGTHS, SHORT_DATASETS = np.array([12, 100]), 3000
for a in (0.5, 0.75):
    system, key = ms.misspecified_system(a), str(a).replace(".", "p")
    lead = ms.paired_lead(system, 2, SHORT_LENGTHS, SHORT_DATASETS, ms.shifted_seed(2))
    # the theory has I ahead at both N, and N = 12 is below the reliable length
    assert min(lead.theory) > 0 and SHORT_LENGTHS[0] < lead.reliable_length
    (at_12, at_100), (error_12, error_100) = lead.monte_carlo, lead.standard_error
    ms.assert_exceeds(-at_12, error_12, f"SS beats I at H = 2, N = 12, a = {a}")
    ms.assert_exceeds(at_100, error_100, f"I beats SS at H = 2, N = 100, a = {a}")
    glue(f"short_reliable_{key}", int(lead.reliable_length), display=False)
    print(f"a = {a}, H = 2: E[L_SS - L_I]:")
    for n, m, e, t in zip(*lead[:4], strict=True):
        print(f"    N = {n}: {m:+.3f} ± {e:.3f} (theory {t:+.3f})")
        quote(**{f"short_mc_{key}_{n}": float(abs(m)), f"short_se_{key}_{n}": float(e)})
        glue(f"short_theory_{key}_{n}", float(t), display=False)
glue("short_datasets", SHORT_DATASETS, display=False)

# %% [markdown]
# With {glue:text}`short_datasets:,` datasets per system, SS's loss at $N = 12$ is *below* I's,
# by {glue:text}`short_mc_0p5_12:.3f` ± {glue:text}`short_se_0p5_12:.3f` at $a = 0.5$ and
# {glue:text}`short_mc_0p75_12:.3f` ± {glue:text}`short_se_0p75_12:.3f` at $a = 0.75$, where
# $B + v/N$ has I ahead by {glue:text}`short_theory_0p5_12:.3f` and
# {glue:text}`short_theory_0p75_12:.3f`. At $N = 100$ I is ahead, by
# {glue:text}`short_mc_0p5_100:.3f` ± {glue:text}`short_se_0p5_100:.3f` and
# {glue:text}`short_mc_0p75_100:.3f` ± {glue:text}`short_se_0p75_100:.3f` (theory
# {glue:text}`short_theory_0p5_100:.3f` and {glue:text}`short_theory_0p75_100:.3f`), as the
# picture says. So at $H = 2$ the order of SS and I turns over between $N = 12$ and $N = 100$,
# below the reliable lengths ({glue:text}`short_reliable_0p5:,` and
# {glue:text}`short_reliable_0p75:,`): I's lead on the shortest datasets is the $1/N$
# expansion's, not the data's ({ref}`which-small-n`). A Monte Carlo of this size does not say
# where in between the order turns.
#
# (which-well-specified)=
# ## The well-specified special case
#
# With $C = I$ and $D_v = 0$ the three limits are the true predictor $G^\star$, so
# $B(X) = L(G^\star)$ for all three and no curves cross; $\nabla h_X = 0$ for all three
# ($G^\star$ minimises $L$), so the start-up term vanishes; and the residual
# $e_t = Y_t - G^\star z_t$ is future process noise, the noise of times $t..t+H-1$. So
# $\Gamma_{ee}(\tau) = 0$ for $|\tau|\ge H$ (the two windows of noise no longer overlap), and
# the second term of $v_{MS}$ vanishes at every lag: $\Gamma_{ze}(\tau) = 0$ for $\tau\ge0$
# (a regressor is independent of the noise that comes after it) and $\Gamma_{ez}(\tau) = 0$ for
# $\tau\le0$, so $\Gamma_{ez}(\tau)\Sigma_{zz}^{-1}\Gamma_{ze}(\tau) = 0$. (The residual $e_t$ is
# *not* independent of the regressors $z_{t+\tau}$ with $0 < \tau < H$: they contain the same
# noise. What makes the sum finite is that the products vanish.) Only the lags $|\tau| < H$
# contribute. What is left is exactly the sandwich of Section III: $v_X$ must equal the reducible
# errors of Props. III.1–III.3 (`asymptotics.reducible_errors`).

# %%
# NBVAL_CHECK_OUTPUT
for system, title in [
    (ms.well_specified_system(0.5), "2-D, a = 0.5"),
    (ms.well_specified_system(0.9), "2-D, a = 0.9"),
    (ms.scalar_system(0.7), "scalar, a = 0.7"),
]:
    constants = ms.finite_sample_constants(system, HORIZON)
    closed = ms.reducible_errors(system, HORIZON)
    for name in ms.ESTIMATORS:
        assert np.isclose(constants.reducible_error[name], closed[name], rtol=1e-9)
        assert abs(constants.first_order[name]) < 1e-9 * closed[name]
    assert constants.crossovers() == {}
    assert ms.advise(system, HORIZON, 100).best == "SS"  # Prop. III.4 at every N
    print(
        f"{title}: v_X = Props III.1-III.3: "
        + ", ".join(f"{n} {closed[n]:.3f}" for n in ms.ESTIMATORS)
    )

# %% [markdown]
# So in the well-specified case the advice is always "single-step", to order $1/N$, and the
# only question is how much is lost by the others: the ratios of {ref}`chapter-well-specified`.
