"""Monte Carlo checks of the theory, the figures, and scoring on recorded series.

The book's Monte Carlo engine, the finite-N and closed-loop checks, the figures' settings,
computations and plots, and rolling-origin scores on recorded series. Import a module by name
(``from msbook.experiments import montecarlo``).
"""

__all__ = [
    "montecarlo",
    "finite_n_checks",
    "control_checks",
    "figure_settings",
    "figures",
    "plotting",
    "data_advice",
    "rolling_origin",
]
