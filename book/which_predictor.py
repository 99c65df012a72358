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
# *I have $N$ samples and need $H$-step forecasts; which of SS, I and MS should I fit now?*
# {ref}`chapter-finite-n` answers it to order $1/N$: the expected loss of each predictor is
# $B(X) + v_X/N$, with the biases $B(X)$ of {ref}`chapter-misspecified` and the variance
# constants $v_X$, and the best predictor changes at the crossover lengths $N^\star(X, Y)$.
# This chapter puts that answer to use: for the paper's system, over a grid of horizons and
# lengths, as the horizon grows, as the observation noise changes, when the inputs arrive
# late, and with the mean estimated from the data; and it says what the advice assumes.
#
# What you need is a model of your system, eq. (1) ($A, B, B_w, C, D_v$, e.g. identified from
# the data or known from physics), your $N$ and your $H$. Then:
#
# ```text
# msbook advise --system my_system.json --H 5 --N 500
# ```
#
# prints the biases, the reducible errors $v_X$, the predicted $\mathbf E L$ of each predictor at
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


theory = {a: decision[a].constants[HORIZON - 1] for a in A_VALUES}  # B(X) and v_X at H = 5
for a in A_VALUES:  # the picture's column at H = 5 is the envelope of the three lines
    for length, index in zip(DECISION_LENGTHS, decision[a].best[HORIZON - 1], strict=True):
        expected = theory[a].expected_loss(length)
        assert ms.ESTIMATORS[index] == min(expected, key=expected.get)
assert all(np.all(decision[a].best[0] == 0) for a in A_VALUES)  # H = 1: one estimator
assert envelope(0.5, 5) == ["SS", "I", "MS"]
assert envelope(0.75, 5) == envelope(0.9, 5) == ["SS", "MS"]
assert envelope(0.5, 2) == envelope(0.75, 2) == ["I", "MS"] and envelope(0.9, 2) == ["SS", "MS"]
assert all(envelope(a, 20) == ["SS", "I", "MS"] for a in A_VALUES)
# at H = 2 the picture has I ahead of SS at every N (a = 0.5, 0.75), its shortest datasets
# below the reliable length (the finite-N chapter's Monte Carlo measures them)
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
# datasets lie below the reliable length (hatched), and there the data disagree
# ({ref}`which-small-n-h2`). At $H = 20$ I wins a band at every $a$. The boundaries move a lot
# with $H$, and not monotonically at short horizons: the bias gaps grow with $H$ (earlier
# crossovers), and so do the reducible errors of MS (later ones); at long horizons the
# gaps level off and the variance wins ({ref}`which-horizon`).

# %% [markdown]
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
            misspecified_by_h["reducible_error"],
            [("∝ H", H, misspecified_by_h["reducible_error"]["MS"][-1] * H / 80)],
        ),
    ],
    note="closed forms (Props III.1-III.3 and msbook.theory.finite_sample), H = 1 to 80",
)
glue("fig_horizon", figure, display=False)
plt.close(figure)

# %% tags=["checks: Horizon scaling of v_X", "hide-input"]
# NBVAL_CHECK_OUTPUT
at = {h: k for k, h in enumerate(SCALING_HORIZONS)}
scalar, planar_v, miss = well_by_h["scalar"], well_by_h["2-D"], misspecified_by_h["reducible_error"]
# scalar, no input: v_SS -> (1 + a^2)/(1 - a^2)^3, v_MS gains scalar_gap_slope(a) per step
assert np.isclose(scalar["SS"][at[80]], ss_limit, rtol=1e-9)
assert np.isclose(scalar["MS"][at[80]] - scalar["MS"][at[79]], slope, rtol=1e-9)
# 2-D with an input: v_MS / H^2 -> d_u tr(Sigma_w) from above, v_SS / H levels off
ms_over_h2 = planar_v["MS"] / SCALING_HORIZONS**2
# (closed forms, exact to about 1e-14 relative: each step down by more than 1e-9 of the value)
falls = np.diff(ms_over_h2[at[20] :]) < -1e-9 * ms_over_h2[at[20] + 1 :]
assert np.all(falls) and ms_over_h2[at[80]] < 1.05 * trace_sigma_w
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
# B(I) and v_I rest on the population limit of I, a minimiser found to a gradient of 1e-9 of
# the loss (theory.limits): a rise by more than 1e-6 relative is beyond its accuracy
for star in (star_ss_ms, star_i_ms):
    assert np.all(np.diff(star) > 1e-6 * star[1:])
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
# **The reducible errors $v_X$ against the horizon**, on log-log axes, up to $H = 80$. Left: the scalar well-specified system (no input): $v_{SS}$ bounded by $(1+a^2)/(1-a^2)^3$, $v_{MS}$ linear with the slope of `asymptotics.scalar_gap_slope`. Middle: the paper's 2-D well-specified system with its input: $v_{MS}\sim d_u\operatorname{tr}(\Sigma_w)H^2$, $v_{SS}$ linear. Right: the misspecified system at $a = 0.75$: $v_{SS}$ and $v_I$ level off, $v_{MS}$ linear.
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
ratio_map = sweep.reducible_error["SS"] / sweep.reducible_error["I"]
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
    v_ss, star = theory[a].reducible_error["SS"], theory[a].crossovers()[("SS", "MS")]
    print(
        f"a = {a}: v_SS from x_0 = 0: {v_ss:.2f}, from stationarity: "
        f"{stationary.reducible_error['SS']:.2f}; N*(SS, MS): {star:.0f}"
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
# adds to each reducible error $v_X$ (`msbook.theory.estimated_mean`)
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
    assert estimated_five.mean_term[name] > known_five.reducible_error[name]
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
glue("known_v_ss", float(known_five.reducible_error["SS"]), display=False)
glue("known_v_i", float(known_five.reducible_error["I"]), display=False)
glue("known_v_ms", float(known_five.reducible_error["MS"]), display=False)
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
# | 0.5 | {glue:text}`finite_n_theory.ipynb::v_SS_a0p5:.2f` | {glue:text}`finite_n_theory.ipynb::v_I_a0p5:.2f` | {glue:text}`finite_n_theory.ipynb::v_MS_a0p5:.2f` | {glue:text}`finite_n_theory.ipynb::star_a0p5_SS_I:.0f` ({glue:text}`finite_n_theory.ipynb::mc_a0p5_SS_I:.0f` ± {glue:text}`finite_n_theory.ipynb::mcse_a0p5_SS_I:.0f`) | {glue:text}`finite_n_theory.ipynb::star_a0p5_SS_MS:.0f` ({glue:text}`finite_n_theory.ipynb::mc_a0p5_SS_MS:.0f` ± {glue:text}`finite_n_theory.ipynb::mcse_a0p5_SS_MS:.0f`) | {glue:text}`finite_n_theory.ipynb::star_a0p5_I_MS:.0f` ({glue:text}`finite_n_theory.ipynb::mc_a0p5_I_MS:.0f` ± {glue:text}`finite_n_theory.ipynb::mcse_a0p5_I_MS:.0f`) | {glue:text}`finite_n_theory.ipynb::order_theory_a0p5:.0f` | {glue:text}`finite_n_theory.ipynb::order_mc_a0p5:.0f` | {glue:text}`misspecified.ipynb::crossover_0p5:d` |
# | 0.75 | {glue:text}`finite_n_theory.ipynb::v_SS_a0p75:.2f` | {glue:text}`finite_n_theory.ipynb::v_I_a0p75:.2f` | {glue:text}`finite_n_theory.ipynb::v_MS_a0p75:.2f` | {glue:text}`finite_n_theory.ipynb::star_a0p75_SS_I:.0f` ({glue:text}`finite_n_theory.ipynb::mc_a0p75_SS_I:.0f` ± {glue:text}`finite_n_theory.ipynb::mcse_a0p75_SS_I:.0f`) | {glue:text}`finite_n_theory.ipynb::star_a0p75_SS_MS:.0f` ({glue:text}`finite_n_theory.ipynb::mc_a0p75_SS_MS:.0f` ± {glue:text}`finite_n_theory.ipynb::mcse_a0p75_SS_MS:.0f`) | {glue:text}`finite_n_theory.ipynb::star_a0p75_I_MS:.0f` ({glue:text}`finite_n_theory.ipynb::mc_a0p75_I_MS:.0f` ± {glue:text}`finite_n_theory.ipynb::mcse_a0p75_I_MS:.0f`) | {glue:text}`finite_n_theory.ipynb::order_theory_a0p75:.0f` | {glue:text}`finite_n_theory.ipynb::order_mc_a0p75:.0f` | {glue:text}`misspecified.ipynb::crossover_0p75:d` |
# | 0.9 | {glue:text}`finite_n_theory.ipynb::v_SS_a0p9:.2f` | {glue:text}`finite_n_theory.ipynb::v_I_a0p9:.2f` | {glue:text}`finite_n_theory.ipynb::v_MS_a0p9:.2f` | {glue:text}`finite_n_theory.ipynb::star_a0p9_SS_I:.0f` ({glue:text}`finite_n_theory.ipynb::mc_a0p9_SS_I:.0f` ± {glue:text}`finite_n_theory.ipynb::mcse_a0p9_SS_I:.0f`) | {glue:text}`finite_n_theory.ipynb::star_a0p9_SS_MS:.0f` ({glue:text}`finite_n_theory.ipynb::mc_a0p9_SS_MS:.0f` ± {glue:text}`finite_n_theory.ipynb::mcse_a0p9_SS_MS:.0f`) | {glue:text}`finite_n_theory.ipynb::star_a0p9_I_MS:.0f` ({glue:text}`finite_n_theory.ipynb::mc_a0p9_I_MS:.0f` ± {glue:text}`finite_n_theory.ipynb::mcse_a0p9_I_MS:.0f`) | {glue:text}`finite_n_theory.ipynb::order_theory_a0p9:.0f` | {glue:text}`finite_n_theory.ipynb::order_mc_a0p9:.0f` | {glue:text}`misspecified.ipynb::crossover_0p9:d` |
#
# The crossovers are the theory's $N^\star$ with the Monte Carlo root ± its standard error
# in brackets. "MS < I < SS from" is the length from which the asymptotic order of Prop. IV.4
# holds for the expected losses: the largest of the three $N^\star$ for the theory, the
# largest Monte Carlo root for the `finite_n` run ({glue:text}`finite_n_theory.ipynb::mc_datasets:d`
# datasets per system), and the first length of the grid from which the order holds at
# every larger length for the misspecified chapter's Monte Carlo
# ({glue:text}`fig2_datasets` datasets, a coarser grid: it scatters around the onset). The
# theory's onset is early, against the paper-scale crossover run, by
# {glue:text}`finite_n_theory.ipynb::onset_early_pct_a0p5:.1f` % at $a = 0.5$ (where it is set by
# $N^\star(\mathrm I, \mathrm{MS})$) and {glue:text}`finite_n_theory.ipynb::onset_early_pct_a0p9:.1f` % at $a = 0.9$
# (set by $N^\star(\mathrm{SS}, \mathrm I)$); at $a = 0.75$, also set by
# $N^\star(\mathrm{SS}, \mathrm I)$, it is on time ({glue:text}`finite_n_theory.ipynb::onset_z_a0p75:+.1f` standard
# errors).

# %% tags=["remove-cell"]
glue("fig2_datasets", ms.FIGURE_SETTINGS["fig2"].datasets["chapter"], display=False)
