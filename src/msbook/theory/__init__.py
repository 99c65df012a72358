"""Closed forms: limits, biases, 1/N constants, closed-loop constants and the advice.

The population limits and biases, the 1/N constants of Section III and at finite N, the closed-loop
constants of Prop. V.1, the Koopman example, and the advice built on them. Import a module by name
(``from msbook.theory import limits``).
"""

__all__ = [
    "limits",
    "asymptotics",
    "finite_sample",
    "control",
    "control_asymptotics",
    "advice",
    "koopman",
]
