"""The estimated-mean constants against a larger Monte Carlo than the package tests afford.

For each system (the paper's misspecified system at a = 0.5 and 0.9, the one with an input at
a = 0.75, and the well-specified one at a = 0.5), H = 5, a stationary start and every window
centred by its own means: v_X(estimated mean) of the theory against the Monte Carlo's,
extrapolated from N = 100, 300 and 1,000 on over the misspecified chapter's N grid (20 to
3,000), and the z-score of each.

Usage: ``.venv/bin/python tools/estimated_mean_check.py [DATASETS] [SEED]`` (default 2,000, 0).
"""

from __future__ import annotations

import sys

from msbook.experiments.figure_settings import FIGURE_SETTINGS
from msbook.experiments.finite_n_checks import monte_carlo_excess_curves
from msbook.models.seeds import shifted_seed
from msbook.models.systems import (
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.theory.finite_sample import finite_sample_constants

MIN_LENGTHS = (100, 300, 1000)
"""The smallest N of the extrapolation N (L - B - control) = v + w / N."""


def main(n_datasets: int = 2000, seed: int = 0) -> None:
    """Print theory, Monte Carlo (SE) and z for v_X with the estimated mean, per system."""
    lengths = FIGURE_SETTINGS["fig2"].lengths("chapter")
    systems = {
        "misspecified a=0.5": misspecified_system(0.5),
        "misspecified a=0.9": misspecified_system(0.9),
        "with input a=0.75": misspecified_controlled_system(0.75),
        "well specified a=0.5": well_specified_system(0.5),
    }
    for index, (label, system) in enumerate(systems.items()):
        constants = finite_sample_constants(system, 5, True, mean="estimated")
        known = finite_sample_constants(system, 5, True)
        curves = monte_carlo_excess_curves(
            system,
            5,
            lengths,
            n_datasets,
            shifted_seed(seed + index),
            True,
            constants,
            mean="estimated",
        )
        for name in ("SS", "I", "MS"):
            theory = constants.reducible_error[name]
            print(
                f"{label:22s} {name:2s} v known {known.reducible_error[name]:7.1f} "
                f"+ mean term {constants.mean_term[name]:7.1f} = {theory:7.1f}"
            )
            for start in MIN_LENGTHS:
                estimate, error = curves.extrapolated_constant(name, start)
                print(
                    f"    from N = {start:4d}: MC {estimate:7.1f} ({error:5.1f}) "
                    f"z {(estimate - theory) / error:+.2f}"
                )


if __name__ == "__main__":
    main(*(int(argument) for argument in sys.argv[1:]))
