"""msbook: single-step, multi-step and intermediate predictors for linear systems.

The package behind the executable book on *Statistical Efficiency of Single- and
Multi-step Models for Forecasting and Control* (Somalwar, Lee, Pappas, Matni).
Importing it switches JAX to float64, which every closed-form check relies on.
"""

import jax

jax.config.update("jax_enable_x64", True)

from msbook.systems import (  # noqa: E402
    LinearSystem,
    example_system,
    misspecified_system,
    well_specified_system,
)

__all__ = [
    "LinearSystem",
    "example_system",
    "misspecified_system",
    "well_specified_system",
]
__version__ = "0.1.0"
