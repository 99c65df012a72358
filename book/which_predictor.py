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
# (chapter-which-predictor)=
# # Which predictor for my system?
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
# with the biases $B(X)$ of {ref}`chapter-misspecified` and **variance constants** $v_X$
# derived here for the misspecified setting, where the paper gives none. The curves
# cross at the lengths $N^\star(X, Y) = (v_Y - v_X)/(B(X) - B(Y))$: below $N^\star$ the
# estimator with the smaller variance wins, above it the one with the smaller bias. We derive
# $v_X$, check it and the crossovers against a Monte Carlo on four systems, show where the
# $1/N$ expansion breaks (small $N$), how the constants grow with the horizon, how the
# observation noise moves the crossovers, and what the advice assumes.
#
# What you need is a model of your system, eq. (1) ($A, B, B_w, C, D_v$, e.g. identified from
# the data or known from physics), your $N$ and your $H$. Then:
#
# ```text
# msbook advise --system my_system.json --H 5 --N 500
# ```
#
# prints the biases, the variance constants, the predicted $\mathbf E L$ of each predictor at
# that $N$, the best one, the crossovers and the lengths over which each predictor is best,
# with warnings where the advice cannot be trusted (the file format is that of
# `msbook theory`: `{"A": ..., "B": ..., "Bw": ..., "C": ..., "Dv": ...}`, nested lists). It
# evaluates closed forms only, no Monte Carlo, so it answers in about the time it takes to
# start Python and import JAX.

# %%

import matplotlib.pyplot as plt
import numpy as np
from myst_nb import glue

import msbook as ms
from msbook.book import (
    live_explorer,
    precompute_grid,
    which_predictor_explorer,
    which_predictor_panels,
)

HORIZON = 5  # the paper's horizon for its misspecified system (Fig. 2)
A_VALUES = (0.5, 0.75, 0.9)
# a, D_v and (B_w)_22 of the noisy-sensor system below
NOISY = ms.NOISY_SENSOR

# %% [markdown]
# (which-advise)=
# ## The answer for the paper's system
#
# The partially observed system of Section IV-B ($A = \begin{bmatrix} a & 1\\ 0 & 0.75\end{bmatrix}$,
# $B_w = I$, $C = [1\ \ 0]$, $D_v = 1$) at $H = 5$ and $N = 500$: `advice.advise` is what
# `msbook advise --setting misspecified --a 0.75 --H 5 --N 500` prints.

# %%
# NBVAL_CHECK_OUTPUT
ms.advise(ms.misspecified_system(0.75), HORIZON, 500).to_json()
best_at_500 = {}
for a in A_VALUES:
    report = ms.advise(ms.misspecified_system(a), HORIZON, 500)
    best_at_500[a] = report.best
    assert report.best_by_length[0]["best"] == "SS"  # SS for the shortest datasets
    losses = ", ".join(f"{name} {report.expected_loss[name]:.3f}" for name in ms.ESTIMATORS)
    ranges = ", ".join(
        f"{entry['best']} from N = {entry['from_N']:.0f}" for entry in report.best_by_length
    )
    print(f"a = {a}: E L at N = 500: {losses}; best: {report.best}")
    print(
        f"    best predictor: {ranges};\n    the expansion is reliable from N = "
        f"{report.reliable_length}; {len(report.warnings)} warning(s)"
    )
assert best_at_500 == {0.5: "I", 0.75: "MS", 0.9: "MS"}

# %% [markdown]
# At $a = 0.5$ the intermediate predictor is the best choice at $N = 500$, at $a = 0.75$ and
# $0.9$ the multi-step one; at every $a$ the single-step predictor is the best for the
# shortest datasets. The warnings say where these numbers lean on the $1/N$ expansion more
# than it can bear ({ref}`which-small-n`).
#
# (which-decision)=
# ## The decision as a picture
#
# The same question over a grid of horizons and dataset lengths: colour is the predictor
# with the smallest $B(X) + v_X/N$, the black lines are the crossover lengths against $H$, and
# the hatched region is below the length from which the expansion is reliable.

# %%
DECISION_LENGTHS = np.geomspace(10, 10_000, 80)
DECISION_HORIZONS = np.arange(1, 21)
decision = {
    a: ms.decision_map(ms.misspecified_system(a), DECISION_HORIZONS, DECISION_LENGTHS)
    for a in A_VALUES
}
figure = ms.plot.decision_maps(
    [(a, decision[a]) for a in A_VALUES],
    note="closed forms; the crossover lines are N*(X, Y): X is better below, Y above",
)
glue("fig_decision", figure, display=False)
plt.close(figure)

# %% [markdown]
# ```{glue:figure} fig_decision
# :name: "figure-which-decision"
#
# **Which predictor, for the paper's misspecified system.** The predictor with the smallest predicted $\mathbf E L(\hat G_N) = B(X) + v_X/N$ over horizons $H = 1,\dots,20$ and dataset lengths $N = 10, \dots, 10^4$, for $a = 0.5, 0.75, 0.9$. Black: the crossover lengths $N^\star(X, Y)$; hatched: $N$ below the reliable length of {ref}`which-small-n`.
# ```


# %% tags=["checks: Crossover lengths N*", "hide-input"]
# NBVAL_CHECK_OUTPUT
def envelope(a, horizon):
    """Who is best, in the order of increasing N, at (a, H)."""
    return [name for name, _, _ in ms.best_by_length(decision[a].constants[horizon - 1])]


at_h5 = {a: decision[a].constants[HORIZON - 1] for a in A_VALUES}
for a in A_VALUES:  # the picture's column at H = 5 is the envelope of the three lines
    for length, index in zip(DECISION_LENGTHS, decision[a].best[HORIZON - 1], strict=True):
        expected = at_h5[a].expected_loss(length)
        assert ms.ESTIMATORS[index] == min(expected, key=expected.get)
assert all(np.all(decision[a].best[0] == 0) for a in A_VALUES)  # H = 1: one estimator
assert envelope(0.5, 5) == ["SS", "I", "MS"]
assert envelope(0.75, 5) == envelope(0.9, 5) == ["SS", "MS"]
assert envelope(0.5, 2) == envelope(0.75, 2) == ["I", "MS"] and envelope(0.9, 2) == ["SS", "MS"]
assert all(envelope(a, 20) == ["SS", "I", "MS"] for a in A_VALUES)
# at H = 2 the picture has I ahead of SS at every N (a = 0.5, 0.75), its shortest datasets
# below the reliable length (the Monte Carlo further down measures them)
assert all(decision[a].reliable[1] > DECISION_LENGTHS[0] for a in (0.5, 0.75))
for horizon in (2, 5, 20):
    print(
        f"H = {horizon}: "
        + "; ".join(f"a = {a}: {' -> '.join(envelope(a, horizon))}" for a in A_VALUES)
    )

# %% [markdown]
# Reading the picture (the cell above asserts each statement). At $H = 1$ the three
# estimators coincide. At the paper's $H = 5$ the single-step predictor is the best for
# short datasets and the multi-step one for long datasets; the intermediate predictor wins
# the band between $N^\star(\mathrm{SS}, \mathrm I)$ and $N^\star(\mathrm I, \mathrm{MS})$ at $a = 0.5$, but at
# $a = 0.75$ and $0.9$ MS overtakes I *before* I overtakes SS, so I is never the best there.
# At $H = 2$, in the theory's picture, the intermediate predictor beats SS at every $N$ at
# $a = 0.5$ and $0.75$, the shortest datasets included (its $B(\mathrm I)$ and $v_I$ are both
# below SS's: it fits the same single-step model to two steps of every sample). The shortest
# datasets lie below the reliable length (hatched), and there the data disagree (the
# Monte Carlo below). At $H = 20$ I wins a band at every $a$. The boundaries move a lot
# with $H$, and not monotonically at short horizons: the bias gaps grow with $H$ (earlier
# crossovers), and so do the variance constants of MS (later ones); at long horizons the
# gaps level off and the variance wins ({ref}`which-horizon`).

# %% tags=["checks: Small-N breakdown of the expansion"]
# H = 2 below the reliable length: SS beats I at N = 12, where B + v/N has I ahead. The
# Monte Carlo's E[L(Ĝ^SS_N) - L(Ĝ^I_N)] from paired differences on the same datasets (rollouts
# from x_0 = 0, each loss less its control variate), against B(SS) - B(I) + (v_SS - v_I) / N
SHORT_HORIZON, SHORT_LENGTHS, SHORT_DATASETS = 2, np.array([12, 100]), 3000
SHORT_SEED = ms.shifted_seed(2)
for a in (0.5, 0.75):
    short_curves = ms.monte_carlo_excess_curves(
        ms.misspecified_system(a),
        SHORT_HORIZON,
        SHORT_LENGTHS,
        SHORT_DATASETS,
        SHORT_SEED,
        chunk_size=1000,  # three chunks: fewer, larger calls than the default 250
    )
    short_lead, short_error = ms.mean_and_standard_error(short_curves.paired_difference("SS", "I"))
    short_constants = decision[a].constants[SHORT_HORIZON - 1]
    short_predicted = [
        short_constants.expected_loss(n)["SS"] - short_constants.expected_loss(n)["I"]
        for n in SHORT_LENGTHS
    ]
    # the theory has I ahead at both N, and N = 12 is below the reliable length
    assert min(short_predicted) > 0 and SHORT_LENGTHS[0] < decision[a].reliable[SHORT_HORIZON - 1]
    ms.assert_exceeds(-short_lead[0], short_error[0], f"SS beats I at H = 2, N = 12, a = {a}")
    ms.assert_exceeds(short_lead[1], short_error[1], f"I beats SS at H = 2, N = 100, a = {a}")
    short_key = str(a).replace(".", "p")
    glue(f"short_reliable_{short_key}", int(decision[a].reliable[SHORT_HORIZON - 1]), display=False)
    for index, length in enumerate(SHORT_LENGTHS):
        glue(f"short_mc_{short_key}_{length}", float(abs(short_lead[index])), display=False)
        glue(f"short_se_{short_key}_{length}", float(short_error[index]), display=False)
        glue(f"short_theory_{short_key}_{length}", float(short_predicted[index]), display=False)
    print(
        f"a = {a}, H = {SHORT_HORIZON}: E[L_SS - L_I]:\n    "
        + ";\n    ".join(
            f"N = {n}: {m:+.3f} ± {e:.3f} (theory {t:+.3f})"
            for n, m, e, t in zip(
                SHORT_LENGTHS, short_lead, short_error, short_predicted, strict=True
            )
        )
    )
glue("short_datasets", SHORT_DATASETS, display=False)

# %% [markdown]
# With {glue:text}`short_datasets:,` datasets per system, SS's loss at $N = 12$ is *below*
# I's, by {glue:text}`short_mc_0p5_12:.3f` ± {glue:text}`short_se_0p5_12:.3f` at $a = 0.5$ and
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
# the *start-up term* (zero from a stationary start, and zero for MS and I). It is a
# small share of $v_{SS}$ on the paper's system at $a = 0.5$ and $0.75$
# ({glue:text}`startup_share_0p5:.1f` % and {glue:text}`startup_share_0p75:.1f` %), below the
# standard error that the $v_X$ checks below allow ({glue:text}`se_bound_pct:.0f` % of $v_X$),
# so they cannot see it there; it is a large one at $a = 0.9$
# ({glue:text}`startup_share_0p9:.0f` %). `tests/test_finite_sample.py` checks the term on its
# own, against raw simulated Grams.
#
# **Crossovers.** Two lines $B(X) + v_X s$ and $B(Y) + v_Y s$ in $s = 1/N$ with
# $B(X) > B(Y)$ and $v_X < v_Y$ cross once, at
#
# $$N^\star(X, Y) = \frac{v_Y - v_X}{B(X) - B(Y)};$$
#
# the best predictor at each $N$ is the lower envelope of the three lines
# (`advice.best_by_length`).

# %%
# NBVAL_CHECK_OUTPUT
theory = {a: ms.finite_sample_constants(ms.misspecified_system(a), HORIZON) for a in A_VALUES}
for a, constants in theory.items():
    glue(
        f"startup_share_{a}".replace(".", "p"),
        100 * abs(constants.first_order["SS"]) / constants.variance["SS"],
        display=False,
    )
for a, constants in theory.items():
    crossings = ", ".join(
        f"N*({x}, {y}) = {value:.0f}" for (x, y), value in constants.crossovers().items()
    )
    print(
        f"a = {a}: v = "
        + ", ".join(f"{n} {constants.variance[n]:.2f}" for n in ms.ESTIMATORS)
        + f" (SS start-up term {constants.first_order['SS']:.2f});\n    {crossings}"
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
# `finite_n_checks.monte_carlo_excess_curves`, the run
# subtracts from each dataset's loss the first-order control variate
# $\langle\nabla h_X, \hat\Sigma - \mathbf E\hat\Sigma\rangle$ (exactly mean zero, with
# $\mathbf E\hat\Sigma$ at each $N$ in closed form), which removes the $O(N^{-1/2})$
# fluctuation of SS's loss.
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

# %%
# the committed run, checked against this code's configuration (systems, N, datasets, seed)
FINITE_N = ms.load_summary("finite_n", seed=ms.FIGURE_SETTINGS["finite_n"].chapter_seed)
MC_DATASETS = FINITE_N["config"]["n_datasets"]
MC_LENGTHS = np.asarray(FINITE_N["config"]["lengths"])
SE_BOUND = 0.04  # the v_X checks must resolve v_X to this relative standard error
mc_summary = FINITE_N["systems"]
mc_systems = ms.finite_n_systems(FINITE_N["config"])
mc_constants = {
    label: ms.finite_sample_constants(system, HORIZON) for label, system in mc_systems.items()
}
mc_reliable = {label: ms.reliable_length(system, HORIZON) for label, system in mc_systems.items()}
for label, summary in mc_summary.items():
    # the summary's theory is this code's theory
    for name in ms.ESTIMATORS:
        assert np.isclose(summary["variance"][name], mc_constants[label].variance[name], rtol=1e-9)
    assert summary["reliable_length"] == mc_reliable[label]
    print(
        f"{label}: {FINITE_N['unconverged_I_fits'][label]} of "
        f"{MC_DATASETS * MC_LENGTHS.size} fits of I did not meet the gradient tolerance"
    )

# %% tags=["checks: Finite-N constants v_X"]
extrapolated = {}
for label, summary in mc_summary.items():
    constants = mc_constants[label]
    extrapolated[label] = {
        name: (entry["estimate"], entry["standard_error"])
        for name, entry in summary["extrapolated_constant"].items()
    }
    line = ", ".join(
        f"{name} {constants.variance[name]:.1f} vs {estimate:.1f} ± {error:.1f}"
        for name, (estimate, error) in extrapolated[label].items()
    )
    print(f"{label}: v_X (theory vs Monte Carlo):\n    {line}")
    for name, (estimate, error) in extrapolated[label].items():
        assert abs(estimate - constants.variance[name]) < 3 * error, (label, name)
        assert error < SE_BOUND * constants.variance[name]  # a check with teeth

# %% tags=["checks: Crossover lengths N*", "hide-input"]
roots = {
    label: {
        key: (entry["theory"], entry["monte_carlo"], entry["standard_error"])
        for key, entry in summary["crossovers"].items()
    }
    for label, summary in mc_summary.items()
}
for label, pairs in roots.items():
    theory_stars = {
        ms.theory.advice.pair_key(*pair): star
        for pair, star in mc_constants[label].crossovers().items()
    }
    assert set(pairs) == set(theory_stars)
    for key, (star, estimate, error) in pairs.items():
        assert np.isclose(star, theory_stars[key], rtol=1e-9)
        print(
            f"{label}: N*({key}) = {star:.0f} (theory), {estimate:.0f} ± {error:.0f} "
            f"(Monte Carlo), {(estimate - star) / error:+.1f} SE; reliable from "
            f"{mc_reliable[label]}"
        )
# no crossover to MS comes significantly earlier than the theory's (by more than 2 SE) ...
assert all(
    estimate - star > -2 * error
    for pairs in roots.values()
    for key, (star, estimate, error) in pairs.items()
    if key.endswith("MS")
)
# ... and I -> MS comes later than the theory's, every time
late = {label: pairs["I->MS"] for label, pairs in roots.items()}
for label, (star, estimate, error) in late.items():
    ms.assert_exceeds(estimate - star, error, f"N*(I, MS) later than the theory's at {label}")
# N*(I, MS) lies above the reliable length at a = 0.5 only
assert late["a = 0.5"][0] > mc_reliable["a = 0.5"]
assert all(late[label][0] < mc_reliable[label] for label in late if label != "a = 0.5")
# the noisy-sensor system: SS has the LARGER variance constant and loses to I from N = 30
# on; only at the shortest datasets, far below the reliable length, does it win
assert mc_constants["noisy sensor"].variance["SS"] > mc_constants["noisy sensor"].variance["I"]
mean, error = ms.summary_arrays(mc_summary["noisy sensor"]["paired_difference"]["SS->I"])
NOISY_FROM = 30
assert np.all((mean > 3 * error)[MC_LENGTHS >= NOISY_FROM]) and mean[0] < -3 * error[0]

# %%
figure = ms.plot.crossover_checks(
    ms.finite_n_panels(mc_summary, MC_LENGTHS, mc_constants),
    note=f"{MC_DATASETS} datasets per system, {MC_LENGTHS.size} lengths from "
    f"{MC_LENGTHS[0]} to {MC_LENGTHS[-1]}, seed {FINITE_N['config']['seed']}, H = {HORIZON}",
)
glue("fig_crossovers", figure, display=False)
plt.close(figure)

# %% tags=["checks: Crossover lengths N*", "hide-input"]
PAPER = ms.load_summary("crossovers")
paper_roots = {f"a = {a}": pairs for a, pairs in PAPER["crossovers"].items()}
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
for label, pairs in paper_roots.items():
    for key, entry in pairs.items():
        star, estimate, error = entry["theory"], entry["monte_carlo"], entry["standard_error"]
        z = (estimate - star) / error
        print(
            f"{label}: N*({key}) = {star:.0f} (theory), {estimate:.0f} ± {error:.1f} "
            f"(Monte Carlo), {100 * (estimate / star - 1):+.1f} %, {z:+.1f} SE"
        )
        assert error <= PRECISION * estimate
        assert z > -3  # none comes earlier than the theory's
        if z > 3:
            significantly_late[f"N*({key}) at {label}"] = ms.assert_exceeds(
                estimate - star, error, f"N*({key}) at {label} later than the theory's"
            )
        else:
            agreeing.append(f"N*({key}) at {label}")
        # the finite_n run (another seed, other lengths) agrees with the crossover run
        _, chapter_estimate, chapter_error = roots[label][key]
        ms.assert_agrees(
            chapter_estimate,
            estimate,
            np.hypot(chapter_error, error),
            f"N*({key}) at {label}: the finite_n run agrees with the crossover run",
            within=4,
        )
# where N*(I, MS) lies below the reliable length (a = 0.75, 0.9) it is the latest, relative to
# the theory; at a = 0.5, far above it, it is later than the theory's by less than both
# crossovers out of SS (each by its combined standard errors)
lateness = {
    label: {
        key: (entry["monte_carlo"] / entry["theory"], entry["standard_error"] / entry["theory"])
        for key, entry in pairs.items()
    }
    for label, pairs in paper_roots.items()
}
for label, ratios in lateness.items():
    (late_i_ms, late_i_ms_error), others = ratios["I->MS"], ("SS->I", "SS->MS")
    below = paper_roots[label]["I->MS"]["theory"] < mc_reliable[label]
    for other in others:
        gap = (late_i_ms - ratios[other][0]) * (1 if below else -1)
        ms.assert_exceeds(
            gap,
            np.hypot(late_i_ms_error, ratios[other][1]),
            f"N*(I, MS) {'later' if below else 'less late'} than N*({other}) at {label}",
        )
least_late = min(significantly_late, key=significantly_late.get)
print(
    f"{len(significantly_late)} of 9 later than the theory's by more than 3 SE\n    (the least, "
    f"{least_late}, by {significantly_late[least_late]:.1f});\n    within 3 SE: "
    f"{', '.join(agreeing)}"
)

# %% tags=["remove-cell"]
for label, pairs in roots.items():
    tag = label.replace("a = ", "a").replace(".", "p").replace(" ", "_")
    for key, (star, estimate, error) in pairs.items():
        name = f"{tag}_{key.replace('->', '_')}"
        glue(f"star_{name}", float(star), display=False)
        glue(f"mc_{name}", float(estimate), display=False)
        glue(f"mcse_{name}", float(error), display=False)
for label in mc_reliable:
    glue(
        f"reliable_{label.replace('a = ', 'a').replace('.', 'p').replace(' ', '_')}",
        mc_reliable[label],
        display=False,
    )
glue("se_bound_pct", 100 * SE_BOUND, display=False)
glue("noisy_from", NOISY_FROM, display=False)
glue("mc_datasets", MC_DATASETS, display=False)
glue("mc_shortest", int(MC_LENGTHS[0]), display=False)
for label, (star, estimate, _) in late.items():
    tag = label.replace("a = ", "a").replace(".", "p").replace(" ", "_")
    glue(f"late_ratio_{tag}", estimate / star, display=False)
for label, pairs in paper_roots.items():
    tag = label.replace("a = ", "a").replace(".", "p")
    for key, entry in pairs.items():
        name = f"{tag}_{key.replace('->', '_')}"
        glue(f"paper_star_{name}", entry["theory"], display=False)
        glue(f"paper_mc_{name}", entry["monte_carlo"], display=False)
        glue(f"paper_mcse_{name}", entry["standard_error"], display=False)
        glue(
            f"paper_late_pct_{name}",
            100 * (entry["monte_carlo"] / entry["theory"] - 1),
            display=False,
        )
ss_late = [
    100 * (entry["monte_carlo"] / entry["theory"] - 1)
    for pairs in paper_roots.values()
    for key, entry in pairs.items()
    if key.startswith("SS")
]
glue("paper_ss_late_min", min(ss_late), display=False)
glue("paper_ss_late_max", max(ss_late), display=False)
glue("paper_datasets", PAPER["config"]["n_datasets"], display=False)
glue(
    "paper_largest_se_pct",
    max(
        100 * entry["standard_error"] / entry["monte_carlo"]
        for pairs in paper_roots.values()
        for entry in pairs.values()
    ),
    display=False,
)
glue("paper_precision_pct", 100 * PRECISION, display=False)
glue("paper_late_count", len(significantly_late), display=False)
glue("paper_agreeing", " and ".join(agreeing) if agreeing else "none", display=False)
glue("paper_least_late", least_late, display=False)
glue("paper_least_late_z", significantly_late[least_late], display=False)
glue("accuracy_bound", ACCURACY, display=False)
glue("accuracy_repeats", next(iter(simulated.values())).repeats, display=False)
glue(
    "accuracy_bias_max",
    max(abs(check.bias) / check.standard_error for check in simulated.values()),
    display=False,
)
glue(
    "accuracy_se_off_pct",
    max(100 * abs(check.standard_error / check.spread - 1) for check in simulated.values()),
    display=False,
)
for a in ("0.75", "0.9"):
    check = straight[a, "I->MS"]
    tag = f"a{a}".replace(".", "p")
    glue(f"straight_bias_{tag}", check.bias, display=False)
    glue(f"straight_bias_se_{tag}", check.bias / check.standard_error, display=False)
noisy_v = mc_constants["noisy sensor"].variance
glue("noisy_v_SS", noisy_v["SS"], display=False)
glue("noisy_v_I", noisy_v["I"], display=False)
glue("noisy_mc_v_SS", extrapolated["noisy sensor"]["SS"][0], display=False)
glue("noisy_mc_v_I", extrapolated["noisy sensor"]["I"][0], display=False)
chapter_se_pct = [
    100 * error / estimate for label in paper_roots for _, estimate, error in roots[label].values()
]
glue("chapter_se_pct_min", min(chapter_se_pct), display=False)
glue("chapter_se_pct_max", max(chapter_se_pct), display=False)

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
# **The crossovers come later than the theory's.** The
# {glue:text}`mc_datasets:,` datasets per system above resolve a root to
# {glue:text}`chapter_se_pct_min:.1f` % to {glue:text}`chapter_se_pct_max:.1f` % of itself,
# too coarse to tell a crossover a few per cent late from one on time. So
# `msbook reproduce crossovers --scale paper` computes the same paired differences on
# {glue:text}`paper_datasets:,` datasets per system, on a grid around each theory $N^\star$
# (its summary, committed, is on {doc}`paper_scale`; the cell above reads it).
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
# theory's by {glue:text}`paper_ss_late_min:+.1f` % to {glue:text}`paper_ss_late_max:+.0f` %;
# for example
# $N^\star(\mathrm{SS}, \mathrm{MS})$ at $a = 0.5$ is {glue:text}`paper_mc_a0p5_SS_MS:.0f` ±
# {glue:text}`paper_mcse_a0p5_SS_MS:.0f` against the theory's
# {glue:text}`paper_star_a0p5_SS_MS:.0f`. $N^\star(\mathrm I, \mathrm{MS})$ lies below the
# reliable length at $a = 0.75$ and $0.9$, and there it is the latest:
# {glue:text}`paper_mc_a0p75_I_MS:.0f` against {glue:text}`paper_star_a0p75_I_MS:.0f`
# ({glue:text}`paper_late_pct_a0p75_I_MS:+.0f` %) and {glue:text}`paper_mc_a0p9_I_MS:.0f` against
# {glue:text}`paper_star_a0p9_I_MS:.0f` ({glue:text}`paper_late_pct_a0p9_I_MS:+.0f` %; in the
# `finite_n` run a factor {glue:text}`late_ratio_noisy_sensor:.2f` for the noisy sensor).
# At $a = 0.5$ it lies far above the reliable length, and it is late by less than the
# crossovers out of SS, which lie below it: {glue:text}`paper_mc_a0p5_I_MS:.0f` ±
# {glue:text}`paper_mcse_a0p5_I_MS:.0f` against {glue:text}`paper_star_a0p5_I_MS:.0f`
# ({glue:text}`paper_late_pct_a0p5_I_MS:+.1f` %).
#
# **Why.** The $1/N$ theory drops an $O(1/N^2)$ remainder, and the remainder is systematic,
# not noise: more datasets make it plainer, not smaller. At a crossover the two $1/N$ terms
# are equal by construction, so what decides the root is the difference of the two
# remainders, divided by the slope of the difference at the root. The root moves far where
# the remainder is large, below the reliable length, and where the slope is small: I and MS
# have nearly the same $v$, so their difference is the small difference of two large $1/N$
# terms. Below the reliable length, where $N^\star(\mathrm I, \mathrm{MS})$ lies at
# $a = 0.75$ and $0.9$, both hold. The theory's
# $N^\star$ is therefore an early estimate, a **lower bound** on these systems: MS needs more
# data to overtake I, and SS keeps its lead longer, than the $1/N$ expansion says, because at
# small $N$ the expansion underestimates the losses of the larger models by more
# ({ref}`which-small-n`). The theory stays the fast first answer; where a crossover matters,
# a Monte Carlo of the user's own system gives the finite-$N$ one:
# `msbook advise ... --monte-carlo DATASETS` (`finite_n_checks.monte_carlo_advice`) adds $\mathbf E L$ at $N$ and
# the crossovers near each theory $N^\star$, with standard errors.
#
# **The noisy sensor.** With $D_v = 2.5$ the single-step predictor has the *larger*
# variance constant, $v_{SS} =$ {glue:text}`noisy_v_SS:.0f` against
# $v_I =$ {glue:text}`noisy_v_I:.0f` (Monte Carlo {glue:text}`noisy_mc_v_SS:.0f` and
# {glue:text}`noisy_mc_v_I:.0f`), on top of its larger bias, so the theory says SS loses to
# I at every $N$. The Monte Carlo agrees from $N =$ {glue:text}`noisy_from` on (significantly,
# at every length of the grid from there, asserted above); only on the shortest datasets
# ($N =$ {glue:text}`mc_shortest`, far below the reliable length) does SS win. "SS has the fewest
# parameters, so it wins at small $N$" is not a theorem when the model is misspecified.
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
# (Isserlis again, the same closed-form lag sum; `advice.gram_error_constant` returns
# $q/d_z$, which is $d_z + 1$ for white regressors and grows with the correlation time). We
# call $N$ **reliable** when $N\ge c\,q/d_z$ with $c =$ {glue:text}`reliable_factor:.0f`
# (`advice.RELIABLE_FACTOR`, `advice.reliable_length`): when the root-mean-square relative
# error of the sample Gram per regressor dimension, $\sqrt{q/(d_zN)}$, is at most
# $1/\sqrt c$. The factor is calibrated, not derived. The paper-scale crossover run measures
# $N(\mathbf EL - B)/v_X$ on the paper's three systems at every length of its grid, and the
# tolerance holds from $c\,q/d_z$ on for any $c$ above {glue:text}`paper_factor_needed:.1f`
# (the cell below asserts that the package's $c$ is above it). The cell also checks it on this
# chapter's four systems: from
# the reliable length on, $N(\mathbf EL - B)$ is within {glue:text}`ratio_tolerance_pct:.0f` %
# of $v_X$ for every estimator (with 3 standard errors of slack). That slack is wide; the
# paper-scale crossover run measures the ratio to a standard error of at most
# {glue:text}`paper_ratio_largest_se_pct:.1f` %, and there the
# worst ratio from the reliable length on is {glue:text}`paper_worst_ratio_pct:+.1f` % ±
# {glue:text}`paper_worst_ratio_se_pct:.1f` % ({glue:text}`paper_worst_ratio_name` at
# $a =$ {glue:text}`paper_worst_ratio_a`, $N =$ {glue:text}`paper_worst_ratio_length`): within
# {glue:text}`ratio_tolerance_pct:.0f` % at its point estimate, close to the edge of it.

# %%
figure = ms.plot.expansion_ratios(
    [
        (
            label,
            MC_LENGTHS,
            {name: ms.summary_arrays(entry) for name, entry in summary["scaled_excess"].items()},
            mc_constants[label].variance,
            mc_reliable[label],
        )
        for label, summary in mc_summary.items()
    ],
    note="the same Monte Carlo; grey band: ±10 %",
)
glue("fig_small_n", figure, display=False)
plt.close(figure)

# %% tags=["checks: Small-N breakdown of the expansion"]
RATIO_TOLERANCE = ms.RELIABLE_TOLERANCE
worst_reliable, worst_small = {}, {}
for label, summary in mc_summary.items():
    scaled = {name: ms.summary_arrays(entry) for name, entry in summary["scaled_excess"].items()}
    ratios = {name: scaled[name][0] / mc_constants[label].variance[name] for name in ms.ESTIMATORS}
    errors = {name: scaled[name][1] / mc_constants[label].variance[name] for name in ms.ESTIMATORS}
    reliable = MC_LENGTHS >= mc_reliable[label]
    # from the reliable length on: within RATIO_TOLERANCE (plus 3 SE) for every estimator
    worst_reliable[label] = max(
        np.max(np.abs(ratios[n][reliable] - 1) - 3 * errors[n][reliable]) for n in ms.ESTIMATORS
    )
    assert worst_reliable[label] < RATIO_TOLERANCE, label
    # at the smallest N of the grid (15) the expansion is off by more than 50 % for MS
    worst_small[label] = ratios["MS"][0]
    assert worst_small[label] > 1.5, label
    print(
        f"{label}: reliable from N = {mc_reliable[label]};\n    largest excess over "
        f"|ratio - 1| - 3 SE there: {worst_reliable[label]:.3f}; MS at N = "
        f"{MC_LENGTHS[0]}: {worst_small[label]:.2f} x v_MS"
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
glue("paper_worst_ratio_pct", 100 * (worst[3] - 1), display=False)
glue("paper_ratio_largest_se_pct", 100 * calibration.largest_standard_error, display=False)
glue("paper_factor_needed", factor_needed, display=False)
glue("paper_worst_ratio_se_pct", 100 * worst[4], display=False)
glue("paper_worst_ratio_name", worst[1], display=False)
glue("paper_worst_ratio_a", worst[0], display=False)
glue("paper_worst_ratio_length", worst[2], display=False)
glue("ratio_tolerance_pct", 100 * RATIO_TOLERANCE, display=False)
glue("reliable_factor", ms.RELIABLE_FACTOR, display=False)

# %% [markdown]
# ```{glue:figure} fig_small_n
# :name: "figure-which-small-n"
#
# **Where the $1/N$ expansion holds.** The Monte Carlo $N(\mathbf EL(\hat G_N) - B(X))$ divided by $v_X$, against $N$ in units of the reliable length; bands ±2 standard errors, grey ±10 %.
# ```
#
# Below the reliable length the expansion is off by up to a factor at the shortest
# datasets. Mostly it *underestimates* the losses, and in absolute terms most for MS, with
# its $Hd_y(d_y + Hd_u)$ coefficients; for SS it can also overestimate them ($a = 0.5$, the
# noisy sensor). The consequence for the advice: in the `finite_n` run no crossover
# *to* MS comes significantly earlier than predicted, and those predicted below the reliable
# length come far later (the $N^\star(\mathrm I, \mathrm{MS})$ above), so at small $N$ the
# advice leans towards MS more than it should. `msbook advise` warns whenever $N$ or a
# crossover lies below the reliable length.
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
# contribute.
# What is left is exactly the sandwich of Section III: $v_X$ must equal the reducible errors
# of Props. III.1–III.3 (`asymptotics.reducible_errors`).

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
        assert np.isclose(constants.variance[name], closed[name], rtol=1e-9)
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
#
# (which-horizon)=
# ## How the constants grow with the horizon
#
# **Well specified, no input** (the scalar system $x_{t+1} = ax_t + w_t$). The $k$-step
# prediction of the rolled-out fit is $\hat a^k$, with error $ka^{k-1}(\hat a - a)$ to first
# order, and $N\operatorname{Var}(\hat a)\,\Sigma_x = (1-a^2)\cdot\frac{1}{1-a^2} = 1$, so
# $v_{SS} = \sum_{k=1}^H k^2a^{2(k-1)}\to(1+a^2)/(1-a^2)^3$: **bounded in $H$**. From Prop.
# III.1, $v_{MS} = \operatorname{tr}(\Gamma_w(M_{MS}\otimes I)\Gamma_w^\top)$ gains
# $\sum_m a^{2|m|}/(1-a^2) = (1+a^2)/(1-a^2)^2$ per added step (`asymptotics.scalar_gap_slope`):
# **linear in $H$**.
#
# **Well specified, with an input** (the paper's 2-D system, $d_u = 1$). MS fits $Hd_u$ more
# input coefficients in each of its $H$ block rows: Prop. III.1's
# $\operatorname{tr}(\Gamma_w((M_{MS} + Hd_uI_H)\otimes I)\Gamma_w^\top)$ contains
# $Hd_u\|\Gamma_w\|_F^2$, and $\|\Gamma_w\|_F^2 = \sum_{k<H}(H-k)\|A^kB_w\|_F^2\sim H\operatorname{tr}\Sigma_w$
# with $\Sigma_w = \sum_{k\ge0}A^kB_wB_w^\top A^{k\top}$, so $v_{MS}\sim d_u\operatorname{tr}(\Sigma_w)\,H^2$:
# **quadratic**. SS estimates $B$ once, and the error of each input response
# $A^kB$ is summable in $k$, so $v_{SS}$ grows only **linearly** (through the $H$ input
# positions each response is used in). The ratio $v_{MS}/v_{SS}$ grows like $H$.
#
# **Misspecified** (the paper's system, $a = 0.75$): the same shapes as the scalar
# well-specified system, without an input: $v_{SS}$ and $v_I$ level off (the rolled-out
# models decay like $\rho(G_y)^k$), $v_{MS}$ grows linearly, and so does every bias (the
# irreducible noise of $H$ steps).

# %%
SCALING_HORIZONS = np.array([1, 2, 3, 5, 7, 10, 14, 20, 28, 40, 57, 79, 80])
A_SCALING = 0.5
scaling_systems = {
    "scalar": ms.scalar_system(A_SCALING),
    "2-D": ms.well_specified_system(A_SCALING),
}
well_by_h = {}
for label, system in scaling_systems.items():
    rows = [ms.reducible_errors(system, int(h)) for h in SCALING_HORIZONS]
    well_by_h[label] = {name: np.array([row[name] for row in rows]) for name in ms.ESTIMATORS}
misspecified_by_h = ms.constants_by_horizon(ms.misspecified_system(0.75), SCALING_HORIZONS)
planar = scaling_systems["2-D"]
process_only = ms.LinearSystem(planar.A, np.zeros((2, 0)), planar.Bw, planar.C, planar.Dv)
trace_sigma_w = float(np.trace(ms.stationary_state_covariance(process_only)))
ss_limit = (1 + A_SCALING**2) / (1 - A_SCALING**2) ** 3
slope = ms.scalar_gap_slope(A_SCALING)
H = SCALING_HORIZONS.astype(float)
figure = ms.plot.horizon_scaling(
    [
        (
            f"well specified, scalar, a = {A_SCALING}",
            SCALING_HORIZONS,
            well_by_h["scalar"],
            [("(1 + a²)/(1 − a²)³", H, np.full(H.size, ss_limit)), ("slope · H", H, slope * H)],
        ),
        (
            f"well specified, 2-D with input, a = {A_SCALING}",
            SCALING_HORIZONS,
            well_by_h["2-D"],
            [
                ("d_u tr(Σ_w) H²", H, trace_sigma_w * H**2),
                ("∝ H", H, well_by_h["2-D"]["SS"][-1] * H / 80),
            ],
        ),
        (
            "misspecified (paper), a = 0.75",
            SCALING_HORIZONS,
            misspecified_by_h["variance"],
            [("∝ H", H, misspecified_by_h["variance"]["MS"][-1] * H / 80)],
        ),
    ],
    note="closed forms (Props III.1-III.3 and msbook.theory.finite_sample), H = 1 to 80",
)
glue("fig_horizon", figure, display=False)
plt.close(figure)

# %% tags=["checks: Horizon scaling of v_X", "hide-input"]
# NBVAL_CHECK_OUTPUT
at = {h: k for k, h in enumerate(SCALING_HORIZONS)}
scalar, planar_v, miss = well_by_h["scalar"], well_by_h["2-D"], misspecified_by_h["variance"]
# scalar, no input: v_SS -> (1 + a^2)/(1 - a^2)^3, v_MS gains scalar_gap_slope(a) per step
assert np.isclose(scalar["SS"][at[80]], ss_limit, rtol=1e-9)
assert np.isclose(scalar["MS"][at[80]] - scalar["MS"][at[79]], slope, rtol=1e-9)
# 2-D with an input: v_MS / H^2 -> d_u tr(Sigma_w) from above, v_SS / H levels off
ms_over_h2 = planar_v["MS"] / SCALING_HORIZONS**2
assert np.all(np.diff(ms_over_h2[at[20] :]) < 0) and ms_over_h2[at[80]] < 1.05 * trace_sigma_w
ss_over_h = planar_v["SS"] / SCALING_HORIZONS
assert abs(ss_over_h[at[80]] / ss_over_h[at[40]] - 1) < 0.02
# misspecified: v_SS, v_I level off; v_MS grows linearly (equal increments per step)
for name in ("SS", "I"):
    assert abs(miss[name][at[80]] / miss[name][at[57]] - 1) < 0.005
increments = np.diff(miss["MS"][[at[40], at[57], at[80]]]) / np.array([17, 23])
assert abs(increments[1] / increments[0] - 1) < 0.1
# ... while the bias gaps level off, so at long horizons the crossovers grow with H
bias_by_h = misspecified_by_h["bias"]
gap = bias_by_h["SS"] - bias_by_h["MS"]
assert abs(gap[at[80]] / gap[at[57]] - 1) < 0.01
long_h = [at[40], at[57], at[80]]
star_ss_ms = (miss["MS"] - miss["SS"])[long_h] / gap[long_h]
star_i_ms = (miss["MS"] - miss["I"])[long_h] / (bias_by_h["I"] - bias_by_h["MS"])[long_h]
assert np.all(np.diff(star_ss_ms) > 0) and np.all(np.diff(star_i_ms) > 0)
print(
    f"scalar: v_SS(80) = {scalar['SS'][at[80]]:.4f} = (1 + a²)/(1 − a²)³, "
    f"v_MS(80) - v_MS(79) = {slope:.4f}"
)
print(
    "2-D: v_MS/H² at H = 20, 40, 80: "
    + ", ".join(f"{ms_over_h2[at[h]]:.3f}" for h in (20, 40, 80))
    + f" -> d_u tr(Σ_w) = {trace_sigma_w:.3f};\n    v_SS/H: "
    + ", ".join(f"{ss_over_h[at[h]]:.2f}" for h in (20, 40, 80))
)
print(
    f"misspecified a = 0.75: v_SS, v_I at H = 80: {miss['SS'][at[80]]:.1f}, "
    f"{miss['I'][at[80]]:.1f};\n"
    f"    v_MS per step: {increments[0]:.1f}, {increments[1]:.1f};\n    "
    f"N*(SS, MS) at H = 40, 57, 80: " + ", ".join(f"{v:.0f}" for v in star_ss_ms)
)

# %% [markdown]
# ```{glue:figure} fig_horizon
# :name: "figure-which-horizon"
#
# **The variance constants against the horizon**, on log-log axes, up to $H = 80$. Left: the scalar well-specified system (no input): $v_{SS}$ bounded by $(1+a^2)/(1-a^2)^3$, $v_{MS}$ linear with the slope of `asymptotics.scalar_gap_slope`. Middle: the paper's 2-D well-specified system with its input: $v_{MS}\sim d_u\operatorname{tr}(\Sigma_w)H^2$, $v_{SS}$ linear. Right: the misspecified system at $a = 0.75$: $v_{SS}$ and $v_I$ level off, $v_{MS}$ linear.
# ```
#
# For the decision this means: at long horizons the multi-step predictor needs more data
# the longer the horizon before its smaller bias pays (its variance keeps growing while the
# bias gaps level off; the cell above asserts that the crossovers grow from $H = 40$ to 80),
# and with inputs its handicap grows like $H^2$ against the single-step predictor's $H$.
#
# (which-noise)=
# ## Noise and observability move the crossover
#
# Two things make the output $y_t$ of the paper's system non-Markov: the sensor noise $D_v$
# (how much of $x_1$ the measurement hides) and the noise on the unmeasured state $x_2$ (how
# much of $y$'s future is driven by what $y$ does not show). `ms.misspecified_system(a,
# sensor_noise, hidden_noise)` varies
# both, $D_v$ and $(B_w)_{22}$, at $a = 0.75$. (Scaling $B_w$ and $D_v$ *together* changes
# nothing: every $B$ and $v$ scales alike, so $N^\star$ depends only on the ratios;
# `tests/test_advice.py` checks it.)

# %%
SENSOR_NOISE = np.geomspace(0.05, 4, 14)
HIDDEN_NOISE = np.geomspace(0.05, 3, 10)
sweep = ms.noise_sweep(0.75, HORIZON, SENSOR_NOISE, HIDDEN_NOISE)
figure = ms.plot.noise_sweep(
    sweep,
    marks=[(1.0, 1.0, "paper"), (NOISY[1], NOISY[2], "noisy sensor")],
    note="closed forms; left: the start of MS's range in the envelope of B + v / N",
)
glue("fig_noise", figure, display=False)
plt.close(figure)

# %%
# NBVAL_CHECK_OUTPUT
corner = sweep.multi_step_from[0, 0]  # D_v = 0.05, (B_w)_22 = 0.05: y nearly Markov
paper_like = ms.best_by_length(
    ms.finite_sample_constants(ms.misspecified_system(0.75, 1.0, 1.0), HORIZON)
)[-1][1]
assert np.isclose(paper_like, theory[0.75].crossovers()[("SS", "MS")], rtol=1e-9)
assert corner > 1e4 * np.nanmin(sweep.multi_step_from)
ratio_map = sweep.variance["SS"] / sweep.variance["I"]
assert ratio_map.max() > 1 > ratio_map.min()  # SS is not always the low-variance choice
steps = np.diff(np.log(sweep.multi_step_from), axis=0)  # along D_v, for each hidden noise
assert np.any(np.any(steps > 0, axis=0) & np.any(steps < 0, axis=0))  # not monotone in D_v
print(
    f"MS best from N = {corner:.3g} when y is nearly Markov;\n    from {paper_like:.0f} with the "
    f"paper's noise; as early as N = {np.nanmin(sweep.multi_step_from):.0f} on the grid"
)
print(
    f"v_SS / v_I ranges from {ratio_map.min():.2f} to {ratio_map.max():.2f}; "
    f"above 1 on {np.mean(ratio_map > 1):.0%} of the grid"
)

# %% [markdown]
# ```{glue:figure} fig_noise
# :name: "figure-which-noise"
#
# **Observability and the crossover** ($a = 0.75$, $H = 5$). Left: the length from which MS is the best predictor (log scale) over the sensor noise $D_v$ and the noise on the hidden state. Right: $v_{SS}/v_I$; black: $v_{SS} = v_I$. Stars: the paper's system and the noisy-sensor system of the Monte Carlo.
# ```
#
# When $y_t$ is nearly Markov (both noises small, bottom left) the bias gaps vanish and the
# single-step predictor stays the best for any realistic $N$: the well-specified limit. The
# less observable the state, the larger the bias gaps and the sooner MS wins. But the effect
# of the sensor noise is not monotone: a strong sensor noise buries the signal, the
# single-step regression on the noisy $y_t$ becomes poorly determined, and its rollout
# amplifies that error over $H$ steps, so that $v_{SS}$ exceeds $v_I$ (right, inside the
# black contour), as the Monte Carlo confirmed for the noisy-sensor system, where I beats SS
# at every $N$ but the shortest. The cell above asserts the corner, the paper's point, the
# non-monotone rows and that $v_{SS}/v_I$ crosses 1.
#
# (which-relative-degree)=
# ## Inputs that arrive late: $CB = 0$
#
# The control chapter's system gives the paper's misspecified system the input
# $B = [0\ \ 1]^\top$, so $CB = 0$: $u_t$ reaches $y$ only after two steps. The single-step
# regression of $y_{t+1}$ on $(y_t, u_t)$ then has $\hat G_u\to\mathbf E[y_{t+1}u_t^\top] = CB = 0$,
# and the rolled-out single-step model predicts *no* effect of the inputs at any horizon
# ($G_y^{k}G_u = 0$ although $CA^{k}B\neq0$). For prediction this shows up as a large bias of SS
# and tiny crossovers; for control it is worse: the SS controller's gain is zero in the limit
# ({ref}`chapter-control`). `msbook advise` warns whenever the relative degree is 2 or more.

# %%
# NBVAL_CHECK_OUTPUT
late_system = ms.misspecified_controlled_system(0.75)
report = ms.advise(late_system, HORIZON, 2000)
G_y, G_u = ms.system_limits(late_system, HORIZON).single_step
assert ms.input_delay(late_system) == 2 and np.abs(G_u).max() < 1e-10
assert any(text.startswith("C B = 0") for text in report.warnings)
assert report.best == "MS"
print(
    f"relative degree {ms.input_delay(late_system)}; population single-step "
    "input gain "
    f"below 1e-10;\n    B(SS) - B(MS) = {report.bias['SS'] - report.bias['MS']:.3f}"
    f" vs {theory[0.75].bias['SS'] - theory[0.75].bias['MS']:.3f} without the input"
)
print(
    "crossovers: "
    + ", ".join(f"{k} {v:.0f}" for k, v in report.crossovers.items())
    + f" (reliable from N = {report.reliable_length})"
)

# %% [markdown]
# (which-limits)=
# ## What the advice assumes
#
# * **Gaussian noise.** Isserlis' theorem is what reduces $\Omega$ to second moments. With
#   heavy-tailed noise the long-run covariance gains fourth-cumulant terms and every $v_X$
#   changes (the biases $B(X)$ do not: they depend on second moments only). The advice's
#   ordering may survive, its numbers will not.
# * **A stationary, known system.** The constants are those of the model you give. In practice
#   the model is itself estimated, usually from the same data; the constants are smooth in
#   the system, so a rough model gives rough advice. $N^\star$ does not depend on the overall
#   noise scale, only on the noise *ratios* ({ref}`which-noise`), which is the part to get right.
# * **White inputs.** The closed forms assume $u_t$ i.i.d. $\mathcal N(0, I)$, the book's
#   excitation. For white inputs of covariance $\sigma_u^2I$, give the system $\sigma_uB$
#   (the fits are invariant to rescaling the input); coloured or feedback inputs are not covered.
# * **The start of the data.** One rollout from $x_0 = 0$, as the book simulates; from a
#   stationary start (`--stationary-start`) the start-up term of SS disappears. It matters
#   most when the system has a long memory:

# %%
# NBVAL_CHECK_OUTPUT
for a in A_VALUES:
    stationary = ms.finite_sample_constants(
        ms.misspecified_system(a), HORIZON, stationary_start=True
    )
    assert all(stationary.first_order[name] == 0 for name in ms.ESTIMATORS)
    print(
        f"a = {a}: v_SS from x_0 = 0: {theory[a].variance['SS']:.2f}, from stationarity: "
        f"{stationary.variance['SS']:.2f}; N*(SS, MS): {theory[a].crossovers()[('SS', 'MS')]:.0f}"
        f" and {stationary.crossovers()[('SS', 'MS')]:.0f}"
    )

# %% [markdown]
# * **The expansion.** Everything is to $O(1/N)$; below the reliable length it underestimates
#   the losses and flatters MS and I ({ref}`which-small-n`), and a crossover between two
#   estimators of nearly equal $v$ is sensitive to the remainder even above it
#   ($N^\star(\mathrm I, \mathrm{MS})$ in {ref}`which-monte-carlo`).
# * **The intermediate fit.** $v_I$ is the constant of the minimiser the fit converges to
#   (started at SS, as the book fits it); the population limit must be that minimiser
#   (`msbook advise` reports whether its minimisation converged).
# * **The mean.** The constants take the mean as known (zero) unless asked for
#   `mean="estimated"`, the window centring of {ref}`which-estimated-mean`.

# %% [markdown]
# (which-estimated-mean)=
# ## The estimated mean
#
# The constants so far take the mean of the process as known (zero), as the paper does. On
# data every fit estimates it: the window $y_1..y_N$, $u_1..u_N$ is centred by its own means
# $\bar y$, $\bar u$, SS, I and MS are fitted on the centred Grams, and the forecast is
# $m_Y + \hat G(z - m_z)$ with $m_z = [\bar y; 1_H\otimes\bar u]$, $m_Y = 1_H\otimes\bar y$.
# For a test pair independent of the window the loss is exactly
# $L(\hat G) + \|m_Y - \hat G m_z\|^2$, and the means are $O(N^{-1/2})$, so the centring
# adds to each variance constant (`msbook.theory.estimated_mean`)
#
# $$v_X \mathrel{+}= \operatorname{tr}\big(Q(G_X)\,S_w\big) - \langle\nabla h_X, S_w^{(X)}\rangle,
# \qquad S_w = \lim_N N\,\mathbf E[m_w m_w^\top] = J S J^\top,$$
#
# with $Q(G) = [-G, I]^\top[-G, I]$, $S$ the long-run covariance of $(y_t, u_t)$ (its
# spectral density at frequency zero, times $2\pi$: $S_{yy} = CR(BB^\top + B_wB_w^\top)R^\top C^\top
# + D_vD_v^\top$, $R = (I - A)^{-1}$) and $J$ the copy of $(\bar y, \bar u)$ into the layout of
# $w = [z; Y]$. The first part is the forecast's offset at the limit $G_X$; the second is the
# first-order term of the expansion with the centring's shift $-m_wm_w^\top$ of the Gram,
# which only SS has ($\nabla h = 0$ for I and MS). `finite_sample_constants(...,
# mean="estimated")` adds it, `msbook.theory.advice.advise` and `decision_map` take the same
# argument, and the Monte Carlo engine fits centred windows with `mean="estimated"` (the
# centred Grams from the same prefix sums). `tests/test_estimated_mean.py` checks the
# constants against that Monte Carlo at $a = 0.5$ and $0.9$.
#
# On a persistent series $S$ is large ($R = (I - A)^{-1}$ grows with the memory), and the
# term is of the size of $v_X$ itself: for $a = 0.9$ at $H = 5$ from a stationary start it
# adds {glue:text}`mean_term_ss:.1f` to $v_{SS} =$ {glue:text}`known_v_ss:.1f`,
# {glue:text}`mean_term_i:.1f` to $v_I =$ {glue:text}`known_v_i:.1f` and
# {glue:text}`mean_term_ms:.1f` to $v_{MS} =$ {glue:text}`known_v_ms:.1f`. Since it adds more to
# I and MS than to SS, every crossover comes later: $N^\star(\mathrm{SS}, \mathrm{MS})$ moves
# from {glue:text}`star_known:.0f` to {glue:text}`star_estimated:.0f`, and at every $H$ of the
# figure the crossovers away from SS are at least {glue:text}`star_factor:.1f` times later.

# %%
MEAN_A, MEAN_HORIZONS = 0.9, np.arange(2, 11)
mean_system = ms.misspecified_system(MEAN_A)
mean_maps = {
    mean: ms.decision_map(
        mean_system, MEAN_HORIZONS, DECISION_LENGTHS, stationary_start=True, mean=mean
    )
    for mean in ("known", "estimated")
}
figure, axis = plt.subplots(figsize=(6.4, 3.6))
for key, colour in zip(("SS->I", "SS->MS", "I->MS"), ("C0", "C1", "C2"), strict=True):
    for mean, style in (("known", "-"), ("estimated", "--")):
        axis.semilogy(
            MEAN_HORIZONS,
            mean_maps[mean].crossovers[key],
            style,
            color=colour,
            marker="o",
            label=f"N*({key.replace('->', ', ')}), {mean} mean",
        )
axis.set_xlabel("horizon H")
axis.set_ylabel("crossover length N*")
axis.set_title(f"misspecified system, a = {MEAN_A}, stationary start", fontsize=10)
axis.legend(fontsize=7, ncol=2)
figure.tight_layout()
glue("fig_estimated_mean", figure, display=False)
plt.close(figure)

# %% tags=["checks: v_X with the estimated mean", "hide-input"]
at_five = int(np.flatnonzero(MEAN_HORIZONS == HORIZON)[0])
known_five = mean_maps["known"].constants[at_five]
estimated_five = mean_maps["estimated"].constants[at_five]
for name in ms.ESTIMATORS:  # the term is of the size of v_X itself ...
    assert estimated_five.mean_term[name] > known_five.variance[name]
# ... and larger for I and MS than for SS, so the crossovers away from SS come later
assert estimated_five.mean_term["SS"] < min(estimated_five.mean_term[n] for n in ("I", "MS"))
ratios = [
    mean_maps["estimated"].crossovers[key] / mean_maps["known"].crossovers[key]
    for key in ("SS->I", "SS->MS")
]
star_factor = float(np.floor(10 * min(np.min(r) for r in ratios)) / 10)
assert star_factor > 1.5 and np.all(
    mean_maps["estimated"].crossovers["I->MS"] > mean_maps["known"].crossovers["I->MS"]
)
glue("mean_term_ss", float(estimated_five.mean_term["SS"]), display=False)
glue("mean_term_i", float(estimated_five.mean_term["I"]), display=False)
glue("mean_term_ms", float(estimated_five.mean_term["MS"]), display=False)
glue("known_v_ss", float(known_five.variance["SS"]), display=False)
glue("known_v_i", float(known_five.variance["I"]), display=False)
glue("known_v_ms", float(known_five.variance["MS"]), display=False)
glue("star_known", float(known_five.crossovers()[("SS", "MS")]), display=False)
glue("star_estimated", float(estimated_five.crossovers()[("SS", "MS")]), display=False)
glue("star_factor", star_factor, display=False)
print(
    f"a = {MEAN_A}, H = {HORIZON}, stationary: mean term SS, I, MS = "
    + ", ".join(f"{estimated_five.mean_term[n]:.0f}" for n in ms.ESTIMATORS)
)

# %% [markdown]
# ```{glue:figure} fig_estimated_mean
# :name: "figure-which-estimated-mean"
#
# **The estimated mean moves the crossovers.** $N^\star$ of each pair against $H$ for the misspecified system at $a = 0.9$ from a stationary start: the mean known (solid) and estimated by centring each window (dashed). Closed forms (`finite_sample_constants(..., mean="estimated")`).
# ```
#
# The term grows with the memory of the series through $R$; the data are almost always
# centred before fitting, so `mean="estimated"` is the setting that describes them.

# %% [markdown]
# ## Explore: vary $a$, $H$ and $N$
#
# Left: the predicted $\mathbf E L(\hat G_N) - B(MS)$ of the paper's system against $N$ at the
# chosen $a$ and $H$ (dotted: the chosen $N$). Right: how much each predictor loses against
# the best one at the chosen $N$, for every $H$ from 1 to 20 (dotted: the chosen $H$). As in
# the other chapters, the sliders below step through a grid computed when the book is built
# (no kernel needed); the live `interact` further down recomputes for any value in Jupyter.

# %%
precompute_grid(
    lambda a, H, N: which_predictor_panels(which_predictor_explorer(a, H), N),
    [[0.3, 0.5, 0.75, 0.9], [2, 3, 5, 10, 20], [50, 100, 200, 500, 1000, 2000, 5000]],
    names=("a", "H", "N"),
    initial=(0.75, 5, 500),
    alt="predicted expected losses of SS, I and MS and their regret against the best",
)

# %% tags=["remove-output"]
live_explorer(
    lambda a, H, N: which_predictor_panels(which_predictor_explorer(a, H), N),
    first=("a", 0.75, 0.0, 0.95, 0.05),
    horizon=(5, 1, 20),
    third=("N", 500, [20, 50, 100, 200, 500, 1000, 2000, 5000, 10000]),
)
# %% [markdown]
# (which-closing)=
# ## Closing note: the paper's system at $H = 5$
#
# | $a$ | $v_{SS}$ | $v_I$ | $v_{MS}$ | $N^\star(\mathrm{SS}, \mathrm I)$ | $N^\star(\mathrm{SS}, \mathrm{MS})$ | $N^\star(\mathrm I, \mathrm{MS})$ | MS < I < SS from (theory) | (this Monte Carlo) | ({ref}`misspecified chapter <fig-2>`) |
# | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |
# | 0.5 | {glue:text}`v_SS_a0p5:.2f` | {glue:text}`v_I_a0p5:.2f` | {glue:text}`v_MS_a0p5:.2f` | {glue:text}`star_a0p5_SS_I:.0f` ({glue:text}`mc_a0p5_SS_I:.0f` ± {glue:text}`mcse_a0p5_SS_I:.0f`) | {glue:text}`star_a0p5_SS_MS:.0f` ({glue:text}`mc_a0p5_SS_MS:.0f` ± {glue:text}`mcse_a0p5_SS_MS:.0f`) | {glue:text}`star_a0p5_I_MS:.0f` ({glue:text}`mc_a0p5_I_MS:.0f` ± {glue:text}`mcse_a0p5_I_MS:.0f`) | {glue:text}`order_theory_a0p5:.0f` | {glue:text}`order_mc_a0p5:.0f` | {glue:text}`misspecified.ipynb::crossover_0p5:d` |
# | 0.75 | {glue:text}`v_SS_a0p75:.2f` | {glue:text}`v_I_a0p75:.2f` | {glue:text}`v_MS_a0p75:.2f` | {glue:text}`star_a0p75_SS_I:.0f` ({glue:text}`mc_a0p75_SS_I:.0f` ± {glue:text}`mcse_a0p75_SS_I:.0f`) | {glue:text}`star_a0p75_SS_MS:.0f` ({glue:text}`mc_a0p75_SS_MS:.0f` ± {glue:text}`mcse_a0p75_SS_MS:.0f`) | {glue:text}`star_a0p75_I_MS:.0f` ({glue:text}`mc_a0p75_I_MS:.0f` ± {glue:text}`mcse_a0p75_I_MS:.0f`) | {glue:text}`order_theory_a0p75:.0f` | {glue:text}`order_mc_a0p75:.0f` | {glue:text}`misspecified.ipynb::crossover_0p75:d` |
# | 0.9 | {glue:text}`v_SS_a0p9:.2f` | {glue:text}`v_I_a0p9:.2f` | {glue:text}`v_MS_a0p9:.2f` | {glue:text}`star_a0p9_SS_I:.0f` ({glue:text}`mc_a0p9_SS_I:.0f` ± {glue:text}`mcse_a0p9_SS_I:.0f`) | {glue:text}`star_a0p9_SS_MS:.0f` ({glue:text}`mc_a0p9_SS_MS:.0f` ± {glue:text}`mcse_a0p9_SS_MS:.0f`) | {glue:text}`star_a0p9_I_MS:.0f` ({glue:text}`mc_a0p9_I_MS:.0f` ± {glue:text}`mcse_a0p9_I_MS:.0f`) | {glue:text}`order_theory_a0p9:.0f` | {glue:text}`order_mc_a0p9:.0f` | {glue:text}`misspecified.ipynb::crossover_0p9:d` |
#
# The crossovers are the theory's $N^\star$ with the Monte Carlo root ± its standard error
# in brackets. "MS < I < SS from" is the length from which the asymptotic order of Prop. IV.4
# holds for the expected losses: the largest of the three $N^\star$ for the theory, the
# largest Monte Carlo root for the `finite_n` run ({glue:text}`mc_datasets`
# datasets per system), and the first length of the grid from which the order holds at
# every larger length for the misspecified chapter's Monte Carlo
# ({glue:text}`fig2_datasets` datasets, a coarser grid: it scatters around the onset). The
# theory's onset is early, against the paper-scale crossover run, by
# {glue:text}`onset_early_pct_a0p5:.1f` % at $a = 0.5$ (where it is set by
# $N^\star(\mathrm I, \mathrm{MS})$) and {glue:text}`onset_early_pct_a0p9:.1f` % at $a = 0.9$
# (set by $N^\star(\mathrm{SS}, \mathrm I)$); at $a = 0.75$, also set by
# $N^\star(\mathrm{SS}, \mathrm I)$, it is on time ({glue:text}`onset_z_a0p75:+.1f` standard
# errors).

# %% tags=["remove-cell"]
glue("fig2_datasets", ms.FIGURE_SETTINGS["fig2"].datasets["chapter"], display=False)
for a in A_VALUES:  # the onset of the order: the latest crossover, theory against paper scale
    pairs = paper_roots[f"a = {a}"]
    latest_key = max(pairs, key=lambda key: pairs[key]["monte_carlo"])
    latest = pairs[latest_key]
    onset = max(theory[a].crossovers().values())
    assert latest_key == ("I->MS" if a == 0.5 else "SS->I")  # what sets it, as the text says
    assert abs(latest["theory"] - onset) < 1e-9 * onset  # the same closed form
    if a == 0.75:  # on time
        ms.assert_agrees(
            latest["monte_carlo"], onset, latest["standard_error"], "onset at a = 0.75", within=3
        )
    else:  # the theory's onset is early
        ms.assert_exceeds(
            latest["monte_carlo"] - onset, latest["standard_error"], f"onset early at a = {a}"
        )
    tag = f"a{a}".replace(".", "p")
    glue(f"onset_early_pct_{tag}", 100 * (1 - onset / latest["monte_carlo"]), display=False)
    glue(
        f"onset_z_{tag}", (latest["monte_carlo"] - onset) / latest["standard_error"], display=False
    )
for a in A_VALUES:
    tag = f"a{a}".replace(".", "p")
    for name in ms.ESTIMATORS:
        glue(f"v_{name}_{tag}", theory[a].variance[name], display=False)
    glue(f"order_theory_{tag}", max(theory[a].crossovers().values()), display=False)
    glue(f"order_mc_{tag}", max(v[1] for v in roots[f"a = {a}"].values()), display=False)
