"""Monte Carlo checks of the theory, the figures, and scoring on recorded series.

The book's Monte Carlo engine, the finite-N and closed-loop checks, the figures' settings,
computations and plots, recorded series (read from CSV files or from R's datasets) scored
rolling-origin, and the comparison of two identification libraries. A module is an attribute
(``msbook.experiments.montecarlo``), imported on first use.
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submodules=[
        "montecarlo",
        "margins",
        "finite_n_checks",
        "root_lateness",
        "small_n_lead",
        "well_specified_checks",
        "control_checks",
        "figure_settings",
        "figures",
        "plotting",
        "data_advice",
        "example_series",
        "series_file",
        "rolling_origin",
        "recorded_series",
        "identifier_comparison",
        "forecasting",
    ],
)
