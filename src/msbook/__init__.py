"""msbook: single-step, multi-step and intermediate predictors for linear systems.

The package behind the executable book on *Statistical Efficiency of Single- and
Multi-step Models for Forecasting and Control* (Somalwar, Lee, Pappas, Matni).
Importing it switches JAX to float64, which every closed-form check relies on.

The names here are what a reader uses (each listed on the book's API page): the systems,
their moments, simulation and Gram matrices, the three estimators and their losses, the
closed forms (limits and biases, the reducible errors v_X, the closed loops, the Koopman
example), the Monte Carlo and its checks, the figures' settings and the advice, on a system
or on a recorded series (``read_series``, ``advise_series`` and the shipped
``example_csv()``), and ``load_summary``, a committed run's summary checked against this
code's configuration. The figures are ``msbook.plot`` (``ms.plot.loss_by_horizon``). Each
layer is an attribute whose modules load on first use: ``msbook.models``, ``fit``,
``theory``, ``experiments``, ``run`` and ``book`` (e.g. ``msbook.models.koopman``).
"""

import jax

jax.config.update("jax_enable_x64", True)

import lazy_loader  # noqa: E402

# Each name loads its module on first use, so that ``import msbook`` costs little more than
# importing JAX (a console command or a kernel imports only what it uses).
_lazy_getattr, _lazy_dir, __all__ = lazy_loader.attach(
    __name__,
    submodules=["book", "experiments", "fit", "models", "plot", "run", "theory"],
    submod_attrs={
        "book.paper_scale": ["load_summary"],
        "experiments.control_checks": [
            "constants_against_theory",
            "control_curves",
            "monte_carlo_constants",
            "wilson_interval",
        ],
        "experiments.data_advice": ["advise_from_series"],
        "experiments.example_series": ["example_csv"],
        "experiments.figure_settings": ["FIGURE_SETTINGS", "NOISY_SENSOR"],
        "experiments.forecasting": ["forecast_series", "interval_coverage"],
        "experiments.figures": [
            "finite_n_panels",
            "finite_n_systems",
            "reliable_length_calibration",
            "summary_arrays",
        ],
        "experiments.finite_n_checks": [
            "known_root_curves",
            "monte_carlo_excess_curves",
            "simulated_crossover_check",
        ],
        "experiments.margins": ["assert_agrees", "assert_exceeds"],
        "experiments.montecarlo": [
            "fit_from_data",
            "horizon_curves",
            "loss_curves",
            "mean_and_standard_error",
            "residual_loss_from_simulation",
        ],
        "experiments.recorded_series": ["load_series"],
        "experiments.rolling_origin": ["rolling_origin"],
        "experiments.root_lateness": ["crossover_roots"],
        "experiments.series_file": ["read_series"],
        "experiments.small_n_lead": ["paired_lead"],
        "experiments.well_specified_checks": [
            "adam_gap",
            "loss_by_rollouts",
            "ordering_on_random_systems",
        ],
        "fit.estimators": [
            "intermediate_model",
            "intermediate_predictor",
            "multi_step_predictor",
            "single_step_model",
            "single_step_predictor",
        ],
        "models.grams": ["regression_grams"],
        "models.koopman": [
            "KoopmanSystem",
            "mean_dynamics",
            "misspecified_koopman",
            "simulate_koopman",
            "stationary_second_moment",
            "well_specified_koopman",
        ],
        "models.kalman": ["innovations_form"],
        "models.lags": ["bic_lag_order", "companion_rollout", "lagged_window_fits"],
        "models.loss": ["empirical_loss", "excess_loss", "innovations_loss", "population_loss"],
        "models.moments": [
            "population_grams",
            "regressor_covariance",
            "stationary_state_covariance",
        ],
        "models.predictors": ["ESTIMATORS"],
        "models.rollout": ["noise_response", "rollout_predictor", "true_predictor"],
        "models.seeds": ["random_generator", "random_key", "shifted_seed"],
        "models.simulation": ["dataset_keys", "simulate"],
        "models.systems": [
            "LinearSystem",
            "example_system",
            "misspecified_controlled_system",
            "misspecified_system",
            "scalar_system",
            "spectral_radius",
            "well_specified_system",
        ],
        "run.real_series": ["level_gaps"],
        "theory.advice": [
            "RELIABLE_FACTOR",
            "RELIABLE_TOLERANCE",
            "advise",
            "best_by_length",
            "constants_by_horizon",
            "decision_map",
            "input_delay",
            "noise_sweep",
            "reliable_length",
        ],
        "theory.asymptotics": [
            "intermediate_reducible_error",
            "loss_curvature",
            "loss_curvature_paper",
            "multi_step_efficiency_gap",
            "multi_step_matrix",
            "multi_step_reducible_error",
            "multi_step_reducible_error_sandwich",
            "reducible_errors",
            "scalar_gap_slope",
            "single_step_matrix",
            "single_step_reducible_error",
            "single_step_reducible_error_paper",
        ],
        "theory.control": ["CLIP_LEVEL", "closed_loop", "feedback_gain", "lqr", "population_gains"],
        "theory.control_asymptotics": ["cost_gradient_norm", "second_order_constants"],
        "theory.finite_sample": ["finite_sample_constants"],
        "theory.lagged": ["lagged_advice", "lagged_constants"],
        "theory.limits": [
            "biases_by_horizon",
            "multi_step_bias_paper",
            "paper_single_step_coefficient",
            "single_step_bias_paper",
            "single_step_spectral_radius",
            "system_limits",
        ],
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
