"""The identifier comparison: its scores, its paired comparison and its committed summary."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from msbook.experiments import identifier_comparison as comparison
from msbook.models.seeds import random_generator
from msbook.models.systems import misspecified_system
from msbook.run.chunk_store import config_hash
from msbook.theory.finite_sample import finite_sample_constants

SUMMARY = Path(__file__).resolve().parents[1] / "book/paper_scale/paper/identifier-comparison.json"


def series(system, length, generator):
    """y_1..y_T of ``system`` from a stationary start (NumPy, independent of the tool)."""
    covariance = np.eye(system.state_dim)
    for _ in range(200):  # Σ_x = A Σ_x A^T + Bw Bw^T by iteration (spectral radius 0.75)
        covariance = system.A @ covariance @ system.A.T + system.Bw @ system.Bw.T
    state = np.linalg.cholesky(covariance) @ generator.standard_normal(system.state_dim)
    outputs = np.empty(length)
    for t in range(length):
        outputs[t] = (system.C @ state + system.Dv @ generator.standard_normal(1))[0]
        state = system.A @ state + system.Bw @ generator.standard_normal(system.Bw.shape[1])
    return outputs


def test_scores_of_n4sid_fits_on_two_tiny_series():
    system = misspecified_system(0.75)
    truth = finite_sample_constants(system, comparison.HORIZON, stationary_start=True)
    generator = random_generator(3)
    for _ in range(2):
        order, found = comparison.subspace(series(system, 400, generator))
        model = finite_sample_constants(found, comparison.HORIZON, stationary_start=True)
        errors = comparison.scores(truth, model, order)
        assert set(errors) == set(comparison.SCORES)
        gap = (model.bias["SS"] - model.bias["MS"]) / (truth.bias["SS"] - truth.bias["MS"]) - 1
        assert errors["gap_SS-MS"] == pytest.approx(gap, rel=1e-12)
        assert errors["v_MS"] == pytest.approx(
            model.reducible_error["MS"] / truth.reducible_error["MS"] - 1
        )
        assert errors["true_order_found"] == float(order == 2)
        assert 0 <= errors["advice_mismatch"] <= 1


def test_the_truth_scores_zero():
    truth = finite_sample_constants(
        misspecified_system(0.5), comparison.HORIZON, stationary_start=True
    )
    errors = comparison.scores(truth, truth, 2)
    assert all(abs(errors[s]) < 1e-12 for s in comparison.SCORES if s != "true_order_found")


def test_paired_difference_by_hand():
    result = comparison.paired([1.0, -2.0, None, 3.0], [0.5, 1.0, 2.0, None])
    # pairs (1, 0.5) and (-2, 1): |x| - |y| = 0.5 and 1
    assert result["n"] == 2
    assert result["mean_difference"] == pytest.approx(0.75)
    assert result["se"] == pytest.approx(np.std([0.5, 1.0], ddof=1) / math.sqrt(2))
    assert comparison.paired([1.0, 0.0], [0.0, 1.0], signed=True)["mean_difference"] == 0


def test_the_committed_summary_is_of_this_configuration():
    stored = json.loads(SUMMARY.read_text())
    assert stored["config_hash"] == config_hash(comparison.config(stored["config"]["seed"]))
    assert stored["config"] == comparison.config(stored["config"]["seed"])
    for case, (a, length) in zip(stored["cases"], comparison.CASES, strict=True):
        assert (case["a"], case["T"]) == (a, length)
        for entry in case["methods"].values():
            assert len(entry["orders"]) == comparison.REPLICATES
