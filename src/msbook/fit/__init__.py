"""The estimators of SS, I and MS, and the identification of a recorded series.

Least squares for SS and MS, the intermediate predictor's objective and its
Levenberg–Marquardt solver, and subspace identification (N4SID). A module is an attribute
(``msbook.fit.estimators``), imported on first use.
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submodules=[
        "estimators",
        "levenberg_marquardt",
        "intermediate_objective",
        "identification",
    ],
)
