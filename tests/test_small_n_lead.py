"""msbook.experiments.small_n_lead: one predictor's lead over another, Monte Carlo and theory."""

import numpy as np
import pytest

from msbook.experiments import finite_n_checks, small_n_lead
from msbook.models.systems import misspecified_system
from msbook.theory.advice import reliable_length
from msbook.theory.finite_sample import finite_sample_constants


def test_the_lead_is_the_paired_difference_set_beside_the_expansion(monkeypatch):
    """On curves made to order (SS's loss above I's by 0.1 at N = 12 and below it by 0.2 at
    N = 100, each dataset's control variate subtracted), the lead is X's loss less Y's, its
    standard error that of the paired differences, and the theory B + v/N's difference."""
    system, horizon, lengths, n_datasets = misspecified_system(0.5), 2, np.array([12, 100]), 4
    noise = np.array([[-1.0, 1.0, -1.0, 1.0]]).T * np.array([0.01, 0.02])
    seen = {}

    def fake(system, horizon, lengths, n_datasets, seed, constants, chunk_size):
        seen.update(horizon=constants.horizon, seed=seed, chunk_size=chunk_size)
        losses = {"I": np.ones((n_datasets, lengths.size))}
        losses["SS"] = losses["I"] + np.array([0.1, -0.2]) + noise + 5.0
        losses["MS"] = losses["I"]
        controls = dict.fromkeys(losses, np.zeros((n_datasets, lengths.size)))
        controls["SS"] = np.full((n_datasets, lengths.size), 5.0)
        return finite_n_checks.MonteCarloCurves(
            lengths, losses, controls, constants.bias, np.zeros(lengths.size, int)
        )

    monkeypatch.setattr(small_n_lead, "monte_carlo_excess_curves", fake)
    lead = small_n_lead.paired_lead(system, horizon, lengths, n_datasets, seed=7)
    assert seen == {"horizon": 2, "seed": 7, "chunk_size": 1000}
    assert lead.monte_carlo == pytest.approx([0.1, -0.2])
    assert lead.standard_error == pytest.approx(np.array([0.01, 0.02]) * 2 / np.sqrt(3) / 2)
    constants = finite_sample_constants(system, horizon)
    expected = [constants.expected_loss(n)["SS"] - constants.expected_loss(n)["I"] for n in lengths]
    assert lead.theory == pytest.approx(expected, rel=1e-12)
    assert np.all(lead.theory > 0)  # the expansion has I ahead at both lengths
    assert lead.reliable_length == reliable_length(system, horizon) > lengths[0]
    reverse = small_n_lead.paired_lead(system, horizon, lengths, n_datasets, 7, pair=("I", "SS"))
    assert reverse.monte_carlo == pytest.approx(-lead.monte_carlo)
    assert reverse.theory == pytest.approx(-lead.theory)
