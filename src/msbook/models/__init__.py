"""The systems of eq. (1) and of Section VI, and what follows from them without fitting.

The Koopman-lifted system, moments, rollouts, the innovations form, simulation, Gram
matrices, the losses, the names of the three predictor classes, and the compile options of the
programs that stream over the data. A module is an attribute (``msbook.models.systems``),
imported on first use.
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submodules=[
        "systems",
        "koopman",
        "moments",
        "rollout",
        "kalman",
        "simulation",
        "grams",
        "loss",
        "compile_options",
        "seeds",
        "predictors",
        "damped_newton",
        "lags",
    ],
)
