"""msbook: single-step, multi-step and intermediate predictors for linear systems.

The package behind the executable book on *Statistical Efficiency of Single- and
Multi-step Models for Forecasting and Control* (Somalwar, Lee, Pappas, Matni).
Importing it switches JAX to float64, which every closed-form check relies on.

The names here are what a reader uses: the systems, their simulation and Gram matrices,
the three estimators, the closed forms, the Monte Carlo and the advice. Everything else is
in the submodules.
"""

import jax

jax.config.update("jax_enable_x64", True)

from msbook.experiments.montecarlo import loss_curves  # noqa: E402
from msbook.fit.estimators import (  # noqa: E402
    ESTIMATORS,
    intermediate_model,
    intermediate_predictor,
    multi_step_predictor,
    single_step_model,
    single_step_predictor,
)
from msbook.models.grams import regression_grams  # noqa: E402
from msbook.models.simulation import simulate  # noqa: E402
from msbook.models.systems import (  # noqa: E402
    LinearSystem,
    example_system,
    misspecified_system,
    well_specified_system,
)
from msbook.theory.advice import advise  # noqa: E402
from msbook.theory.asymptotics import reducible_errors  # noqa: E402
from msbook.theory.finite_sample import finite_sample_constants  # noqa: E402

__all__ = [
    "ESTIMATORS",
    "LinearSystem",
    "advise",
    "example_system",
    "finite_sample_constants",
    "intermediate_model",
    "intermediate_predictor",
    "loss_curves",
    "misspecified_system",
    "multi_step_predictor",
    "reducible_errors",
    "regression_grams",
    "simulate",
    "single_step_model",
    "single_step_predictor",
    "well_specified_system",
]
__version__ = "0.1.0"
