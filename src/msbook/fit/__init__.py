"""The estimators of SS, I and MS, and the identification of a recorded series.

Least squares for SS and MS, the intermediate predictor's objective and its
Levenberg–Marquardt solver, and subspace identification (N4SID). Import a module by name
(``from msbook.fit import estimators``).
"""

__all__ = [
    "estimators",
    "levenberg_marquardt",
    "intermediate_objective",
    "identification",
]
