"""msbook.experiments.figures: each figure's configuration, chunk arrays and summary."""

import numpy as np
import pytest
from helpers import committed_summary, smallest_gap

from msbook.experiments.figure_settings import FIGURE_SETTINGS
from msbook.experiments.figures import (
    figure_config,
    flatten,
    reliable_length_calibration,
    unflatten,
)
from msbook.experiments.montecarlo import length_grid
from msbook.models.seeds import shifted_seed
from msbook.models.systems import well_specified_system
from msbook.run.reproduce import execute, make_run
from msbook.theory import advice
from msbook.theory.asymptotics import reducible_errors
from msbook.theory.control import ClosedLoop


def test_flatten_names_every_leaf_by_its_path_and_unflatten_inverts_a_level():
    loop = ClosedLoop(np.ones(2), np.zeros(2), np.full(2, 3.0))
    flat = flatten("a=0.5", {"SS": loop, "converged": np.array([True, False])})
    assert set(flat) == {
        "a=0.5/SS/spectral_radius",
        "a=0.5/SS/cost",
        "a=0.5/SS/clipped_cost",
        "a=0.5/converged",
    }
    values = flatten("well-specified", {"SS": np.arange(3.0), "I": np.ones(3), "MS": np.zeros(3)})
    back = unflatten(values, "well-specified")
    np.testing.assert_array_equal(back["SS"], np.arange(3.0))


def test_configurations_are_the_ones_the_chunk_store_hashed_before():
    """A changed configuration would orphan every stored chunk of a resumable run."""
    assert figure_config("fig1", "reduced", 0) == {
        "figure": "fig1",
        "scale": "reduced",
        "seed": 0,
        "a": (0.5, 0.75, 0.9),
        "H": 5,
        "lengths": length_grid(20, 3000, 20).tolist(),
        "n_datasets": 100,
    }
    fig4 = figure_config("fig4", "reduced", 3)
    assert fig4["lengths"] == length_grid(63, 3000, 9).tolist()  # minimum_length + 20 = 63
    assert figure_config("fig3", "paper", 1) == {
        "figure": "fig3",
        "scale": "paper",
        "seed": 1,
        "max_H": 30,
    }
    fig6 = figure_config("fig6", "paper", 0, datasets=50)
    assert fig6["H"] == list(range(5, 26)) and fig6["N"] == 300 and fig6["n_datasets"] == 50


def _committed_crossovers(scale: str) -> dict:
    return committed_summary(scale, "crossovers")


@pytest.mark.parametrize("scale", ["reduced", "paper"])
def test_the_committed_crossover_summaries_are_of_this_code(scale):
    """For a summary left behind by a change of the configuration (seed, grid, datasets):
    its hash must be the one the code computes today."""
    summary = _committed_crossovers(scale)
    assert summary["config_hash"] == make_run("crossovers", scale).config_hash
    chunk_size = FIGURE_SETTINGS["crossovers"].chunk_size
    assert summary["chunks"]["total"] == -(-summary["config"]["n_datasets"] // chunk_size)


@pytest.mark.checks("Crossover lengths N*")
def test_the_paper_scale_crossovers_are_measured_to_two_percent_and_none_comes_early():
    """What the chapter and the status page say of the paper-scale run: each of the nine
    Monte Carlo roots has a standard error of at most 2 % of itself; no root comes earlier
    than the 1/N theory's N* (by more than 3 SE); N*(I, MS), where v_I and v_MS are close,
    comes later on every system (by more than 3 SE); every I fit converged."""
    summary = _committed_crossovers("paper")
    systems = summary["crossovers"]
    pairs = [entry for system in systems.values() for entry in system.values()]
    assert len(pairs) == 9
    for entry in pairs:
        assert entry["standard_error"] <= 0.02 * entry["monte_carlo"], entry
        assert entry["monte_carlo"] - entry["theory"] > -3 * entry["standard_error"], entry
    for system in systems.values():
        entry = system["I->MS"]
        assert entry["monte_carlo"] - entry["theory"] > 3 * entry["standard_error"]
    assert all(count == 0 for count in summary["unconverged_I_fits"].values())


@pytest.mark.checks("Crossover lengths N*")
def test_a_small_crossover_run_agrees_with_the_committed_summary(tmp_path):
    """For a change of the code that moves the crossovers (a sign in a control variate, the
    grid, the root's fit): a fresh run of the reduced scale's 2,000 datasets, other seed, must
    find every root within 4 combined standard errors of the committed paper-scale one. (With
    100 datasets the root, a ratio of noisy fitted coefficients, has a finite-sample bias of
    the order of its standard error, and heavy tails at a = 0.9: the comparison held on some
    seeds only.)"""
    paper = _committed_crossovers("paper")["crossovers"]
    setting = FIGURE_SETTINGS["crossovers"]
    small = execute(
        make_run(
            "crossovers",
            seed=shifted_seed(7),
            datasets=setting.datasets["reduced"],
            chunk_size=setting.chunk_size,
        ),
        tmp_path,
        progress=False,
        figures=False,
    )
    for a, pairs in small["crossovers"].items():
        for key, entry in pairs.items():
            reference = paper[a][key]
            assert entry["theory"] == pytest.approx(reference["theory"], rel=1e-9)
            spread = np.hypot(entry["standard_error"], reference["standard_error"])
            assert abs(entry["monte_carlo"] - reference["monte_carlo"]) < 4 * spread, (a, key)


@pytest.mark.parametrize("scale", ["reduced", "paper"])
def test_the_committed_fig1_summaries_are_of_this_code(scale):
    """For a Fig. 1 summary left behind by a change of the configuration (seed, grid,
    datasets): its hash is the one the code computes today, every chunk was computed and every
    I fit converged."""
    summary = committed_summary(scale, "fig1")
    assert summary["config_hash"] == make_run("fig1", scale).config_hash
    chunk_size = FIGURE_SETTINGS["fig1"].chunk_size
    assert summary["chunks"]["total"] == -(-summary["config"]["n_datasets"] // chunk_size)
    assert all(count == 0 for count in summary["unconverged_I_fits"].values())


@pytest.mark.checks("Prop. III.1", "Prop. III.2", "Prop. III.3")
def test_the_paper_scale_fig1_run_agrees_with_the_closed_forms():
    """Prop. III.1-III.3 against the committed paper-scale Fig. 1 run (2,500 datasets): at
    every a, each extrapolated N E[excess] is within 3.5 SE of its closed form (computed here,
    by today's code), and 7 SE is less than the smallest gap between the three constants, so
    that a swapped constant (I for SS, ...) could not pass."""
    summary = committed_summary("paper", "fig1")
    assert set(summary["monte_carlo"]) == {"0.5", "0.75", "0.9"}
    for a, entries in summary["monte_carlo"].items():
        closed = reducible_errors(well_specified_system(float(a)), summary["config"]["H"])
        for name in ("SS", "I", "MS"):
            entry = entries[name]
            error = abs(entry["N_times_excess_limit"] - closed[name])
            assert error < 3.5 * entry["standard_error"], (a, name)
            assert 7 * entry["standard_error"] < smallest_gap(closed), (a, name)  # power


FINITE_N_SEED = FIGURE_SETTINGS["finite_n"].chapter_seed


def _committed_finite_n() -> dict:
    return committed_summary("paper", "finite_n")


def test_the_committed_finite_n_summary_is_of_this_code():
    """For a summary left behind by a change of the configuration (systems, lengths, seed):
    its hash must be the one the code computes today, with every chunk computed."""
    summary = _committed_finite_n()
    assert summary["config_hash"] == make_run("finite_n", "paper", seed=FINITE_N_SEED).config_hash
    chunk_size = FIGURE_SETTINGS["finite_n"].chunk_size
    assert summary["chunks"]["total"] == -(-summary["config"]["n_datasets"] // chunk_size)
    assert all(count == 0 for count in summary["unconverged_I_fits"].values())


@pytest.mark.checks("Finite-N constants v_X")
def test_a_small_finite_n_run_agrees_with_the_committed_summary(tmp_path):
    """For a change of the code that moves the finite-N chapter's Monte Carlo (a sign
    in a control variate, the extrapolation v + w / N, the root's fit, the lengths): a fresh
    1,000-dataset run, another seed, has the committed theory and finds every extrapolated
    v_X and every root within 4 combined standard errors of the committed 8,000-dataset run
    (4 standard errors of the two runs: about 17 % of v_X); and for a standard error off by a
    factor, each v_X's standard error is sqrt(8) times the committed one's, within 2 to 4."""
    committed = _committed_finite_n()
    paper = committed["systems"]
    chunk_size = FIGURE_SETTINGS["finite_n"].chunk_size  # the committed run's chunk shapes
    small = execute(
        make_run(
            "finite_n", seed=shifted_seed(FINITE_N_SEED + 1), datasets=1000, chunk_size=chunk_size
        ),
        tmp_path,
        progress=False,
        figures=False,
    )["systems"]
    assert set(small) == set(paper) == {"a = 0.5", "a = 0.75", "a = 0.9", "noisy sensor"}
    for label, system in small.items():
        reference = paper[label]
        # the committed run predates the key reducible_error: its v_X is under "variance"
        assert system["reducible_error"] == pytest.approx(reference["variance"], rel=1e-9)
        assert system["variance"] == system["reducible_error"]  # deprecated, one release
        assert system["bias"] == pytest.approx(reference["bias"], rel=1e-9)
        constants = [
            (system["extrapolated_constant"][name], reference["extrapolated_constant"][name])
            for name in reference["variance"]
        ]
        roots = [
            (
                (entry["monte_carlo"], entry["standard_error"]),
                (other["monte_carlo"], other["standard_error"]),
            )
            for key, entry in system["crossovers"].items()
            for other in (reference["crossovers"][key],)
        ]
        assert len(constants) == 3 and len(roots) == len(reference["crossovers"])
        pairs = [
            ((c["estimate"], c["standard_error"]), (r["estimate"], r["standard_error"]))
            for c, r in constants
        ]
        for (_, error), (_, committed_error) in pairs:
            assert 2 < error / committed_error < 4, (label, error, committed_error)
        for (estimate, error), (committed, committed_error) in pairs + roots:
            spread = np.hypot(error, committed_error)
            assert abs(estimate - committed) < 4 * spread, (label, estimate, committed)


def test_the_reliable_length_calibration_reads_the_ratios_it_is_given():
    """On a summary whose answers are known: the worst ratio is taken only from the reliable
    length on, and the factor needed is the largest N / (q / d_z) with |ratio - 1| >= the
    tolerance, from any N."""
    summary = {
        "reliable_length": {"0.5": 100, "0.9": 50},
        "gram_error_constant": {"0.5": 4.0, "0.9": 2.0},
        "scaled_excess_ratio": {
            "0.5": {
                "SS": {
                    "lengths": [20, 100, 400],
                    "ratio": [3.0, 1.12, 0.95],
                    "standard_error": [1, 0.02, 0.01],
                },
                "MS": {
                    "lengths": [20, 100, 400],
                    "ratio": [1.0, 0.9, 1.2],
                    "standard_error": [1, 0.03, 0.04],
                },
            },
            "0.9": {
                "SS": {"lengths": [10, 50], "ratio": [0.5, 1.25], "standard_error": [0.5, 0.06]},
            },
        },
    }
    calibration = reliable_length_calibration(summary, tolerance=0.15)
    assert calibration.worst == ("0.9", "SS", 50, 1.25, 0.06)  # N = 50 is reliable there
    assert calibration.largest_standard_error == 0.06
    assert calibration.factor_needed == 400 / 4.0  # MS at N = 400 is outside the tolerance
    tolerant = reliable_length_calibration(summary, tolerance=0.6)
    assert tolerant.factor_needed == 20 / 4.0  # only SS at N = 20 (ratio 3) is outside
    assert reliable_length_calibration(summary, tolerance=5.0).factor_needed == 0.0


@pytest.mark.checks("Small-N breakdown of the expansion")
def test_the_paper_scale_run_calibrates_the_reliable_length():
    """What the chapter says of the paper-scale crossover run: from the reliable length on,
    every ratio N (E L - B) / v_X is within the tolerance of 1, and the tolerance holds above
    c q / d_z for a factor c below the package's."""
    calibration = reliable_length_calibration(
        _committed_crossovers("paper"), advice.RELIABLE_TOLERANCE
    )
    assert abs(calibration.worst[3] - 1) < advice.RELIABLE_TOLERANCE
    assert 0 < calibration.factor_needed < advice.RELIABLE_FACTOR
