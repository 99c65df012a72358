"""The names of the three predictor classes, shared by every layer.

The theory, the fits, the Monte Carlo and the plots all index their results by these names,
in this order (the simplest first: ties go to it).
"""

from __future__ import annotations

__all__ = ["ESTIMATORS"]

ESTIMATORS = ("SS", "I", "MS")
"""The three predictor classes: single-step rolled out, intermediate, multi-step."""
