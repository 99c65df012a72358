"""Closed forms: limits, biases, 1/N constants, closed-loop constants and the advice.

The population limits and biases, the 1/N constants of Section III and at finite N (with the mean
known or estimated by each window's mean), the closed-loop
constants of Prop. V.1, the Koopman example, and the advice built on them. A module is an attribute
(``msbook.theory.limits``), imported on first use.
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submodules=[
        "limits",
        "asymptotics",
        "finite_sample",
        "estimated_mean",
        "control",
        "control_asymptotics",
        "advice",
        "koopman",
        "lagged",
    ],
)
