"""The systems of eq. (1) and what follows from them without fitting.

Moments, rollouts, the innovations form, simulation, Gram matrices and the losses. Import a module
by name (``from msbook.models import systems``).
"""

__all__ = [
    "systems",
    "moments",
    "rollout",
    "kalman",
    "simulation",
    "grams",
    "loss",
]
