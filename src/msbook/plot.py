"""``ms.plot``: the book's figures, each named by what it draws.

Each function draws results it is handed and returns a :class:`matplotlib.figure.Figure`;
they live in :mod:`msbook.experiments.plotting`, and this module is where a reader finds
them. ``import msbook`` does not import matplotlib: reading ``ms.plot`` does, the first time.

============================== ===================================================== =========
name                           what it draws                                         figure
============================== ===================================================== =========
reducible_error_convergence    N E[excess loss] against N, beside v_X                Fig. 1
bias_convergence               E[L] - B(MS) against N, beside the biases             Fig. 2
bias_gaps_by_horizon           B(SS) - B(MS) and B(I) - B(MS) against H              Fig. 3
closed_loop_cost_convergence   the clipped closed-loop cost above J* against N       Fig. 4
closed_loop_stability          mean closed-loop rho and the stabilising fraction     Fig. 5
loss_by_horizon                E[L] against H and the paired differences to SS       Fig. 6
control_constants              c_X against its Monte Carlo estimate
crossover_checks               paired differences against 1 - N*/N
decision_maps                  the best predictor over (H, N)
expansion_ratios               N (E L - B) / v_X against N / N_reliable
horizon_scaling                v_X against H, with asymptotic guides
noise_sweep                    where MS is best over the two noises, and v_SS / v_I
real_series_losses             a recorded series' losses against N, beside its model
tie_test_calibration           how often the paired test rejects a true tie
advice_policy                  following the advice against the best fixed choice
forecast_intervals             a series' last rows and its forecast, with intervals
interval_coverage              the intervals' coverage out of sample, per step
============================== ===================================================== =========

``reducible_error_panel`` and ``bias_convergence_panel`` draw one panel of Fig. 1 and Fig. 2
on a given Axes.
"""

from msbook.experiments.plotting import (
    advice_policy,
    bias_convergence,
    bias_convergence_panel,
    bias_gaps_by_horizon,
    closed_loop_cost_convergence,
    closed_loop_stability,
    control_constants,
    crossover_checks,
    decision_maps,
    expansion_ratios,
    forecast_intervals,
    horizon_scaling,
    interval_coverage,
    loss_by_horizon,
    noise_sweep,
    real_series_losses,
    reducible_error_convergence,
    reducible_error_panel,
    tie_test_calibration,
)

__all__ = [
    "advice_policy",
    "bias_convergence",
    "bias_convergence_panel",
    "bias_gaps_by_horizon",
    "closed_loop_cost_convergence",
    "closed_loop_stability",
    "control_constants",
    "crossover_checks",
    "decision_maps",
    "expansion_ratios",
    "forecast_intervals",
    "horizon_scaling",
    "interval_coverage",
    "loss_by_horizon",
    "noise_sweep",
    "real_series_losses",
    "reducible_error_convergence",
    "reducible_error_panel",
    "tie_test_calibration",
]
