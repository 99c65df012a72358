"""msbook: single-step, multi-step and intermediate predictors for linear systems.

The package behind the executable book on *Statistical Efficiency of Single- and
Multi-step Models for Forecasting and Control* (Somalwar, Lee, Pappas, Matni).
Importing it switches JAX to float64, which every closed-form check relies on.

The names here are what a reader uses: the systems, their simulation and Gram matrices,
the three estimators and their losses, the closed forms, the Monte Carlo, the figures'
settings and the advice. Everything else is in the layers, each an attribute whose modules
load on first use: ``msbook.models``, ``fit``, ``theory``, ``experiments``, ``run`` and
``book`` (e.g. ``msbook.theory.koopman``).
"""

import jax

jax.config.update("jax_enable_x64", True)

from msbook import book, experiments, fit, models, run, theory  # noqa: E402
from msbook.experiments.figure_settings import FIGURE_SETTINGS  # noqa: E402
from msbook.experiments.montecarlo import loss_curves, mean_and_standard_error  # noqa: E402
from msbook.fit.estimators import (  # noqa: E402
    ESTIMATORS,
    intermediate_model,
    intermediate_predictor,
    multi_step_predictor,
    single_step_model,
    single_step_predictor,
)
from msbook.models.grams import regression_grams  # noqa: E402
from msbook.models.loss import empirical_loss, excess_loss, population_loss  # noqa: E402
from msbook.models.rollout import rollout_predictor, true_predictor  # noqa: E402
from msbook.models.simulation import simulate  # noqa: E402
from msbook.models.systems import (  # noqa: E402
    LinearSystem,
    example_system,
    misspecified_controlled_system,
    misspecified_system,
    scalar_system,
    well_specified_system,
)
from msbook.theory.advice import advise  # noqa: E402
from msbook.theory.asymptotics import reducible_errors  # noqa: E402
from msbook.theory.finite_sample import finite_sample_constants  # noqa: E402

__all__ = [
    "ESTIMATORS",
    "FIGURE_SETTINGS",
    "LinearSystem",
    "advise",
    "book",
    "empirical_loss",
    "example_system",
    "excess_loss",
    "experiments",
    "finite_sample_constants",
    "fit",
    "intermediate_model",
    "intermediate_predictor",
    "loss_curves",
    "mean_and_standard_error",
    "misspecified_controlled_system",
    "misspecified_system",
    "models",
    "multi_step_predictor",
    "population_loss",
    "reducible_errors",
    "regression_grams",
    "rollout_predictor",
    "run",
    "scalar_system",
    "simulate",
    "single_step_model",
    "single_step_predictor",
    "theory",
    "true_predictor",
    "well_specified_system",
]
__version__ = "0.1.0"
