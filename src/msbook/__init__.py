"""msbook: single-step, multi-step and intermediate predictors for linear systems.

The package behind the executable book on *Statistical Efficiency of Single- and
Multi-step Models for Forecasting and Control* (Somalwar, Lee, Pappas, Matni).
Importing it switches JAX to float64, which every closed-form check relies on.

The names here are what a reader uses: the systems, their simulation and Gram matrices,
the three estimators and their losses, the closed forms, the Monte Carlo, the figures'
settings and the advice, on a system or on a recorded series (``read_series``,
``advise_series`` and the shipped ``example_csv()``). Everything else is in the layers, each
an attribute whose modules load on first use: ``msbook.models``, ``fit``, ``theory``,
``experiments``, ``run`` and ``book`` (e.g. ``msbook.theory.koopman``).
"""

import jax

jax.config.update("jax_enable_x64", True)

import lazy_loader  # noqa: E402

# Each name loads its module on first use, so that ``import msbook`` costs little more than
# importing JAX (a console command or a kernel imports only what it uses).
_lazy_getattr, _lazy_dir, __all__ = lazy_loader.attach(
    __name__,
    submodules=["book", "experiments", "fit", "models", "run", "theory"],
    submod_attrs={
        "experiments.data_advice": ["advise_from_series", "read_series"],
        "experiments.example_series": ["example_csv"],
        "experiments.figure_settings": ["FIGURE_SETTINGS"],
        "experiments.margins": ["assert_agrees", "assert_exceeds"],
        "experiments.montecarlo": ["loss_curves", "mean_and_standard_error"],
        "fit.estimators": [
            "intermediate_model",
            "intermediate_predictor",
            "multi_step_predictor",
            "single_step_model",
            "single_step_predictor",
        ],
        "models.grams": ["regression_grams"],
        "models.predictors": ["ESTIMATORS"],
        "models.loss": ["empirical_loss", "excess_loss", "population_loss"],
        "models.rollout": ["rollout_predictor", "true_predictor"],
        "models.seeds": ["random_generator", "random_key", "shifted_seed"],
        "models.simulation": ["simulate"],
        "models.systems": [
            "LinearSystem",
            "example_system",
            "misspecified_controlled_system",
            "misspecified_system",
            "scalar_system",
            "well_specified_system",
        ],
        "theory.advice": ["advise"],
        "theory.asymptotics": ["reducible_errors"],
        "theory.finite_sample": ["finite_sample_constants"],
    },
)
ALIASES = {"advise_series": "advise_from_series"}
"""Top-level names that are another top-level name: ``ms.advise_series`` is
:func:`msbook.experiments.data_advice.advise_from_series`, the series' ``ms.advise``."""
__all__ = sorted([*__all__, *ALIASES])


def __getattr__(name: str):
    """A name of ``__all__``, its module loaded on first use (an alias by its target)."""
    return _lazy_getattr(ALIASES.get(name, name))


def __dir__() -> list[str]:
    """The names of ``__all__``."""
    return sorted({*_lazy_dir(), *ALIASES})


__version__ = "0.2.0"
