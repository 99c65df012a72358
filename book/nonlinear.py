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
# (chapter-nonlinear)=
# # A nonlinear system with a Koopman lifting
#
# Section VI of the paper asks whether the linear theory's verdicts survive a nonlinear
# system. The state $x_t = [p_t,\ q_t]$ starts at $x_0 = 0$ and evolves as
#
# $$p_{t+1} = \mu p_t + w^{(p)}_t, \qquad q_{t+1} = \lambda\,(q_t - p_t^2) + w^{(q)}_t,$$
#
# with $w^{(p)}_t, w^{(q)}_t$ i.i.d. Gaussian. We lift it to observables in which it is
# linear, explain what "well specified" still means there, compute the **exact** stationary
# moments of the lifted process (so every loss below is exact, not estimated from
# evaluation rollouts), settle how to read the paper's noise parameters, and reproduce
# Fig. 6 at reduced scale with paired confidence statements.

# %%
import matplotlib.pyplot as plt
import numpy as np
from myst_nb import glue

import msbook as ms
from msbook.book import live_explorer, nonlinear_explorer, nonlinear_panels, precompute_explorer

FIG6 = ms.FIGURE_SETTINGS["fig6"]
MU = FIG6.parameters[0]  # mu = lambda = 0.9, as in the paper
LENGTH = FIG6.min_length  # N = 300
HORIZONS = FIG6.horizons("chapter")  # 5, 10, ..., 25; the paper sweeps every H in [5, 25]
N_DATASETS = FIG6.datasets["chapter"]  # 100; the paper uses 200

# %% [markdown]
# ## The Koopman lifting
#
# Take the observables $\tilde x_t = [p_t,\ q_t,\ p_t^2,\ 1]$, a finite Koopman lifting {cite}`korda2018linear`. The first two evolve
# linearly in $\tilde x_t$ by definition, since $q_{t+1} = \lambda q_t - \lambda p_t^2 + w^{(q)}_t$
# is linear in $(q_t, p_t^2)$. The third is closed too:
# $p_{t+1}^2 = \mu^2 p_t^2 + 2\mu p_t w^{(p)}_t + (w^{(p)}_t)^2$, a linear function of
# $(p_t, p_t^2, 1)$ with random coefficients. The constant observable carries the additive
# noise. So $\tilde x_{t+1} = A(w_t)\,\tilde x_t$, eq. (koopman), with
#
# $$A(w) = \begin{bmatrix} \mu & 0 & 0 & w^{(p)} \\ 0 & \lambda & -\lambda & w^{(q)} \\
# 2\mu w^{(p)} & 0 & \mu^2 & (w^{(p)})^2 \\ 0 & 0 & 0 & 1\end{bmatrix}.$$
#
# Write $s_w = \operatorname{Var} w^{(p)}$. Because $w_t$ is independent of $\tilde x_t$,
# splitting $A(w_t) = \bar A + (A(w_t) - \bar A)$ with $\bar A = \mathbf E A(w)$ gives a
# **linear system with additive noise**,
#
# $$\tilde x_{t+1} = \bar A\,\tilde x_t + e_t, \qquad
# e_t = \big[w^{(p)}_t,\ w^{(q)}_t,\ 2\mu p_t w^{(p)}_t + (w^{(p)}_t)^2 - s_w,\ 0\big],$$
#
# where $\bar A$ is $A(w)$ with $w^{(p)}, w^{(q)} \to 0$ and $(w^{(p)})^2 \to s_w$. The noise
# has $\mathbf E[e_t \mid \tilde x_t] = 0$, but it is not the noise of Section III: its
# third entry has conditional variance $4\mu^2 s_w\,p_t^2 + 2 s_w^2$ (it is
# **heteroscedastic**, larger where $|p_t|$ is large), it is not Gaussian, and it is
# correlated with the first entry ($\operatorname{Cov} = 2\mu s_w p_t$).

# %%
well = ms.well_specified_koopman(MU)
A_bar = ms.mean_dynamics(well)
print("Ā =\n", A_bar.round(4))
s_w = well.process_variance
for p in (0.0, 0.3, 0.6):
    print(f"p_t = {p}: Var(e_3 | p_t) = {4 * MU**2 * s_w * p**2 + 2 * s_w**2:.2e}")

# %% [markdown]
# ### In what sense the fully observed case is well specified
#
# With $C = I$ and $\sigma_v = 0$ the regressor is $y_t = \tilde x_t$, and because
# $\mathbf E[e_t \mid \tilde x_t, \tilde x_{t-1}, \ldots] = 0$,
#
# $$\mathbf E[\tilde x_{t+h} \mid \tilde x_{1:t}] = \bar A^h \tilde x_t .$$
#
# The best forecast of the whole future is the rolled-out single-step model $G_y = \bar A$:
# it lies in all three classes (SS, I and MS), the observation sequence is Markov, and all
# three estimators converge to it. That is the sense in which Fig. 6(a) is well specified.
# It is *not* the setting of Props. III.1–III.4 in detail: those constants assume noise
# independent of the state. With heteroscedastic noise the least-squares errors have a
# sandwich covariance, so Section III's closed forms do not apply, and the finite-$N$
# ordering is an empirical question, which the Monte Carlo below answers. The
# constant observable makes the regression affine (it acts as an intercept), which matters
# because $\mathbf E q_t \neq 0$.
#
# With $C = [0\ 1\ 0\ 0]$ only $q_t$ is seen, with sensor noise, and the misspecification
# is of Section IV's kind: $y_t$ is not Markov, and there is no intercept, so the mean of
# $q_t$ is part of what a linear predictor from $y_t$ alone gets wrong. (A reader who
# wants the intercept can pass `C = [[0, 1, 0, 0], [0, 0, 0, 1]]` to `KoopmanSystem`.)
#
# ## Exact stationary moments
#
# Let $M = \mathbf E[\tilde x\tilde x^\top]$ under the stationary distribution. Since
# $w_t$ is independent of $\tilde x_t$, $M = \mathbf E[A(w) M A(w)^\top]$, i.e.
# $\operatorname{vec} M = \mathcal T \operatorname{vec} M$ with
# $\mathcal T = \mathbf E[A(w)\otimes A(w)] = \sum_{ij}\mathbf E[c_i c_j]\,A_i\otimes A_j$ for the
# expansion $A(w) = \sum_i c_i A_i$, $c = (1, w^{(p)}, w^{(q)}, (w^{(p)})^2)$; the moments
# $\mathbf E[c_ic_j]$ need $\mathbf E (w^{(p)})^4 = 3s_w^2$. The entry $M_{44} = 1$ fixes the
# solution of this 16-dimensional linear system. The lagged moments follow from the same
# independence, $\mathbf E[\tilde x_{t+k}\tilde x_t^\top] = \bar A^k M$, so with
# $R_k = \mathbf E[y_{t+k}y_t^\top] = C\bar A^k M C^\top + s_v I\,[k = 0]$ the loss of any
# predictor $\hat y_{t+1:t+H} = G y_t$ is
#
# $$L(G) = \operatorname{tr} S_{YY} - 2\operatorname{tr}(G S_{zY}) + \operatorname{tr}(G R_0 G^\top),$$
#
# with $S_{zY}$, $S_{YY}$ assembled from $R_1,\ldots,R_H$ (`ms.population_grams`). Two checks
# follow: the entries of $M$ against moments derived by hand
# ($\mathbf E p^2 = s_w/(1-\mu^2)$, $\mathbf E p^4 = (6\mu^2 s_w \mathbf E p^2 + 3s_w^2)/(1-\mu^4)$,
# $\mathbf E q = -\lambda\,\mathbf E p^2/(1-\lambda)$), and $L(G)$ against the mean
# $H$-step error on long independent evaluation rollouts.

# %%
# NBVAL_CHECK_OUTPUT
M = ms.stationary_second_moment(well)
p2 = s_w / (1 - MU**2)
p4 = (6 * MU**2 * s_w * p2 + 3 * s_w**2) / (1 - MU**4)
assert np.allclose([M[0, 0], M[2, 2], M[1, 3]], [p2, p4, -MU * p2 / (1 - MU)], rtol=1e-12)
print(f"E p^2 = {M[0, 0]:.6g}, E p^4 = {M[2, 2]:.6g}, E q = {M[1, 3]:.6g}, E q^2 = {M[1, 1]:.6g}")

# %%
# NBVAL_CHECK_OUTPUT
EVAL_H = 10
miss = ms.misspecified_koopman(MU)
for name, system in (("well-specified", well), ("misspecified", miss)):
    # N_DATASETS training sets, of which the first is scored, with I fitted at the shapes of
    # the largest H: the programs of Fig. 6's sweep below (compiled once for both)
    train = ms.simulate_koopman(system, ms.dataset_keys(ms.random_key(1), N_DATASETS), LENGTH)
    predictors, _ = ms.fit_from_data(
        train.outputs, train.inputs, np.array([LENGTH]), EVAL_H, padded_horizon=int(HORIZONS.max())
    )
    evaluation = ms.simulate_koopman(
        system, ms.dataset_keys(ms.random_key(2), 40), 5000, burn_in=300
    )
    grams = ms.regression_grams(evaluation.outputs, evaluation.inputs, EVAL_H, np.array([5000]))
    exact_grams = ms.population_grams(system, EVAL_H)
    for estimator, G in predictors.items():
        rollouts = np.asarray(ms.empirical_loss(G[0, 0], grams))[:, 0]
        simulated, error = ms.mean_and_standard_error(rollouts)
        exact = float(ms.empirical_loss(G[0, 0], exact_grams))
        ms.assert_agrees(simulated, exact, error, f"{name} {estimator}: L by rollouts", within=4)
        print(
            f"{name:15s} {estimator:2s}: exact L = {exact:.4f}, evaluation rollouts "
            f"{simulated:.3f} ± {error:.3f}"
        )


# %% [markdown]
# The exact loss agrees with 200,000 evaluation steps per case within their standard
# error (the cell asserts $< 4$ SE), so the Monte Carlo below scores every fitted predictor
# exactly and needs no evaluation data at all; `tests/test_koopman.py` repeats the check
# for other predictors.
#
# (noise-reading)=
# ## Variance or standard deviation?
#
# The paper writes $w \sim \mathcal N(0, \sigma_w)$ and $v \sim \mathcal N(0,\sigma_v I)$ with
# $\sigma_w = 0.1$, $\sigma_v = 0.4$. Elsewhere it writes $\mathcal N(0, I)$ for a
# covariance, which suggests variances; the symbol $\sigma$ suggests standard deviations.
# `KoopmanSystem(noise_parameter=...)` makes the reading explicit. We run the misspecified
# Monte Carlo under both readings and ask which reproduces the paper's misspecified
# ordering MS < I < SS. Each entry is a paired $z$-score, the mean over datasets of the loss
# difference divided by its standard error (positive: the first estimator is worse).


# %%
# NBVAL_CHECK_OUTPUT
def paired_z(curves, first, second):
    """Mean of L(first) - L(second) over datasets, divided by its standard error."""
    mean, error = curves.paired_difference(first, second)
    return mean / error


readings = {}
for reading in ("standard deviation", "variance"):  # the two readings of noise_parameter
    system = ms.misspecified_koopman(MU, noise_parameter=reading)
    readings[reading] = ms.horizon_curves(
        system, HORIZONS, N_DATASETS, LENGTH, seed=ms.shifted_seed(1)
    )
for reading, curves in readings.items():
    print(f"{reading:18s}  H: {HORIZONS}")
    print(f"{'':18s}  z(SS - I): {paired_z(curves, 'SS', 'I').round(0)}")
    print(f"{'':18s}  z(I - MS): {paired_z(curves, 'I', 'MS').round(0)}")

# %% [markdown]
# Under the **standard-deviation** reading both gaps are positive at every $H$ (SS worse
# than I, I worse than MS): the paper's ordering. Under the **variance** reading
# ($\operatorname{Var} v = 0.4$, a sensor-noise standard deviation of $0.63$) SS is still the
# worst (by a thin margin, $z \approx 2$–$3$), but MS is *worse* than I (negative $z(\mathrm{I} - \mathrm{MS})$) at most horizons: the
# direct regression's variance outweighs its smaller bias when the observations are this
# noisy, and the paper's Fig. 6(b) would not come out. The book therefore reads $\sigma_w$,
# $\sigma_v$ as **standard deviations** (the default of `KoopmanSystem`);
# `tests/test_koopman.py::test_variance_reading_breaks_the_misspecified_ordering` keeps this
# evidence checked.
#
# (fig-6)=
# ## Fig. 6 at reduced scale
#
# Each of `N_DATASETS` datasets is one rollout of length $N = 300$ from $x_0 = 0$; SS, I and
# MS are fitted on the observations with the book's estimators (I by Levenberg–Marquardt
# from SS, to a gradient below $10^{-8}$, rather than the paper's Adam), and each fit is
# scored by its exact population loss. All horizons use the same datasets, so the
# estimators are compared **paired**. Dashed lines are the $N\to\infty$ limits
# (`koopman.limit_losses`).

# %%
curves = {
    "well-specified": ms.horizon_curves(
        well, HORIZONS, N_DATASETS, LENGTH, seed=ms.shifted_seed(0)
    ),
    "misspecified": readings["standard deviation"],
}
figure = ms.plot.loss_by_horizon(
    curves["well-specified"],
    curves["misspecified"],
    note=f"{N_DATASETS} datasets, N = {LENGTH}; bands: 95 %; dashed: N → ∞ limits",
)
glue("fig6", figure, display=False)  # shown, numbered and captioned below
plt.close(figure)


# %% [markdown]
# ```{glue:figure} fig6
# :name: "figure-fig6"
#
# **The paper's Fig. 6 at reduced scale.** $\mathbf E L(\hat G_N)$ of SS, I and MS against $H$ at $N = 300$ (top; 95 % bands; dashed: the $N\to\infty$ limits) and the paired differences I − SS and MS − SS over the same datasets (bottom), (a) well specified, (b) misspecified.
# ```
#

# %%
# NBVAL_CHECK_OUTPUT
for name, c in curves.items():
    assert c.converged.all(), "every fit of I converged"
    print(f"{name}: H = {HORIZONS}")
    for estimator in ms.ESTIMATORS:
        print(f"  E L({estimator:2s}) = {np.array2string(c.mean(estimator), precision=3)}")
    print(
        f"  N→∞ limits: SS {c.limits['SS'].round(3)},\n               MS {c.limits['MS'].round(3)}"
    )

# %% [markdown]
# ## Which orderings hold, and how firmly
#
# The paper reads Fig. 6(a) as SS < I < MS and Fig. 6(b) as MS < I < SS. The cell below
# states each ordering at every $H$ by its paired $z$-score and asserts the ones this
# chapter claims, $z > 3$, so the text cannot drift from the numbers. Each claim is one-sided,
# so $z > 3$ is a level of {glue:text}`one_sided:.5f` per comparison; with a Bonferroni
# correction over the {glue:text}`n_comparisons` comparisons the family-wise error is at most
# {glue:text}`family_wise:.3f` (a family-wise confidence of about
# {glue:text}`family_confidence:.0%`).

# %% tags=["checks: Fig. 6"]
# NBVAL_CHECK_OUTPUT
claims = {"well-specified": [("I", "SS"), ("MS", "I")], "misspecified": [("SS", "I"), ("I", "MS")]}
# well specified, H = 5: SS < I by about 4 SE on these datasets, too close to 3 to claim on
# every seed; it is printed, not asserted
UNRESOLVED = {("well-specified", "I", int(HORIZONS[0]))}
for name, pairs in claims.items():
    for worse, better in pairs:
        z = paired_z(curves[name], worse, better)
        mean, error = curves[name].paired_difference(worse, better)
        for horizon, difference, se in zip(HORIZONS, mean, error, strict=True):
            if (name, worse, horizon) in UNRESOLVED:
                continue
            ms.assert_exceeds(difference, se, f"{name}: {better} < {worse} at H = {horizon}")
        share = (curves[name].values[better] < curves[name].values[worse]).mean(axis=0)
        print(
            f"{name:14s} {better} < {worse}: z = {z.round(0)},\n"
            f"    share of datasets = {share.round(2)}"
        )
ws = curves["well-specified"]
gap = np.abs(ws.mean("I") - ws.mean("SS"))
overlap = gap < 1.96 * (ws.standard_error("I") + ws.standard_error("SS"))
print(f"well-specified, unpaired 95 % bands of SS and I overlap at H = {HORIZONS[overlap]}")

# %% tags=["remove-cell"]
from scipy.stats import norm

n_comparisons = sum(len(pairs) for pairs in claims.values()) * HORIZONS.size - len(UNRESOLVED)
glue("one_sided", float(norm.sf(3)), display=False)
glue("n_datasets", int(N_DATASETS), display=False)
glue("unresolved_z", float(paired_z(curves["well-specified"], "I", "SS")[0]), display=False)
glue("n_comparisons", int(n_comparisons), display=False)
glue("family_wise", float(n_comparisons * norm.sf(3)), display=False)
glue("family_confidence", float(1 - n_comparisons * norm.sf(3)), display=False)


# %% [markdown]
# Both orderings of the paper are **confirmed** at every horizon but one, with paired
# $z$-scores above 3: at $H = 5$ in the well-specified setting, SS < I has a $z$ of
# {glue:text}`unresolved_z:.1f` on these {glue:text}`n_datasets` datasets, too close to 3 to
# be claimed on every seed (the cell prints it and asserts the rest). Where they are fragile:
#
# * **The well-specified gaps are small and vanish with $N$.** At $H = 5$ the three means
#   differ by about 1 % of the loss, and the unpaired 95 % bands of SS and I overlap at the
#   horizons printed above: only the paired comparison resolves them. All three estimators converge to $\bar A^h$ (the dashed lines
#   coincide), so this ordering is a finite-sample (variance) effect, as in Section III;
#   and the "share of datasets" column shows it is a statement about averages, not about
#   every dataset: on a fair fraction of datasets I or MS does better than SS.
# * **The misspecified gap between I and MS is a few per cent,** far smaller than the gap to
#   SS, and it depends on the noise reading (the variance reading reverses it at long
#   horizons). The gap SS − I is large and robust: it is bias, present in the limits.
# * **Optimisation matters for I.** Long-horizon misspecified fits take many more
#   Levenberg–Marquardt steps from SS than short ones; the book's fit stops on the gradient
#   tolerance ($\|\nabla f\|\le 10^{-8}$, at most 60 steps), and the Fig. 6 cell asserts that
#   every fit above converged. The paper's Adam at step $10^{-2}$ would be further from the
#   optimum (see {ref}`chapter-well-specified`).
#
# ## Explore: vary $\mu = \lambda$ and $H$
#
# For the chosen $\mu = \lambda$ and $H$, a small Monte
# Carlo of both settings (as many datasets, and the same $N$, as Fig. 6 above) is run and the paired differences
# I − SS and MS − SS are drawn with 95 % intervals, beside their $N\to\infty$ limits
# (hollow markers). A new $H$ costs a few seconds of compilation the first time.
#
#
# **The sliders.** Directly below, the sliders step through a grid fixed when the book is
# built; the live `interact` further down recomputes for any value in Jupyter
# ({ref}`two versions of the sliders <sliders>`). The grid runs one Monte Carlo per $\mu$
# over its three horizons (`sweep`: the same datasets, every fit padded to the largest $H$),
# so its numbers agree with the live explorer's up to rounding.

# %%
EXPLORER_HORIZONS = [5, 15, 25]
precompute_explorer(
    lambda mu, H: nonlinear_panels(
        nonlinear_explorer(mu, H, n_datasets=N_DATASETS, sweep=EXPLORER_HORIZONS)
    ),
    [0.5, 0.7, 0.9],
    EXPLORER_HORIZONS,
    names=("μ = λ", "H"),
    initial=(0.9, 15),
    alt="paired loss differences of I and MS to SS",
)


# %% tags=["remove-output"]
live_explorer(
    lambda mu, H: nonlinear_panels(nonlinear_explorer(mu, H, n_datasets=N_DATASETS)),
    first=("μ = λ", MU, 0.1, 0.95, 0.05),
    horizon=(15, 1, 25),
)
