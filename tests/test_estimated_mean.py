"""msbook.theory.estimated_mean: the centring term of v_X, against closed forms and simulation."""

import numpy as np
import pytest

from msbook.experiments import finite_n_checks
from msbook.experiments.figure_settings import FIGURE_SETTINGS
from msbook.experiments.margins import assert_agrees
from msbook.models.rollout import true_predictor
from msbook.models.seeds import random_key, shifted_seed
from msbook.models.simulation import dataset_keys, simulate_from_keys
from msbook.models.systems import (
    LinearSystem,
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.theory import estimated_mean as em
from msbook.theory import finite_sample as fs
from msbook.theory.limits import system_limits


def noisy_input_system() -> LinearSystem:
    """One input, two states and a loud sensor: D_v D_v^T is a third of S_yy, S_yu is large."""
    return LinearSystem(
        A=np.array([[0.5, 0.2], [0.0, 0.3]]),
        B=np.array([[1.0], [0.5]]),
        Bw=0.5 * np.eye(2),
        C=np.array([[1.0, 0.0]]),
        Dv=np.array([[1.5]]),
    )


@pytest.mark.checks("v_X with the estimated mean")
def test_long_run_covariance_matches_batch_means():
    """Batch means: 1,000 stationary rollouts of 3,000 samples (in chunks of 250: the
    simulation program of test_finite_n_checks' N = 3,000 runs), each cut into three batches
    of L = 1,000; L Cov of the batch means of [y; u] agrees with the closed form S entry by
    entry within 3 SE (SE from the spread of L m m^T over the 3,000 batches, the mean being
    zero). The batches' bias, -(1/L) sum |τ| Γ(τ), is 0.1 % of S_yy and 0.2 % of S_yu, a
    tenth of the SE, and so is the correlation of neighbouring batches. D_v D_v^T (2.25 of
    S_yy = 8.6) and S_yu = C R B (2.3) are each more than 6 SE: S without either fails."""
    system, length, n_rollouts, chunk, batch = noisy_input_system(), 3000, 1000, 250, 1000
    covariance = em.long_run_covariance(system)
    keys = dataset_keys(random_key(71), n_rollouts)
    means = []
    for start in range(0, n_rollouts, chunk):
        data = simulate_from_keys(system, keys[start : start + chunk], length, True)
        joint = np.concatenate([np.asarray(data.outputs), np.asarray(data.inputs)], axis=-1)
        means.append(joint.reshape(chunk * length // batch, batch, -1).mean(axis=1))
    batch_means = np.concatenate(means)
    products = batch * batch_means[:, :, None] * batch_means[:, None, :]
    estimate = products.mean(axis=0)
    error = products.std(axis=0, ddof=1) / np.sqrt(batch_means.shape[0])
    for (i, j), label in {(0, 0): "S_yy", (0, 1): "S_yu", (1, 1): "S_uu"}.items():
        assert_agrees(estimate[i, j], covariance[i, j], error[i, j], label, within=3)
    assert 2.25 > 6 * error[0, 0] and abs(covariance[0, 1]) > 6 * error[0, 1]


def test_mean_loading_and_window_covariance_layout():
    """m_w = [ȳ; ū; ū; ȳ; ȳ] at H = 2 with one output and one input; S_w = J S J^T."""
    system = misspecified_controlled_system(0.75)
    loading = em.mean_loading(system, 2)
    assert np.array_equal(loading, np.array([[1, 0], [0, 1], [0, 1], [1, 0], [1, 0]]))
    covariance = em.long_run_covariance(system)
    assert covariance[1, 1] == 1.0
    window = em.window_mean_covariance(system, 2)
    assert window == pytest.approx(loading @ covariance @ loading.T, rel=1e-15)
    with pytest.raises(ValueError, match="mean must be"):
        em.check_mean("centred")


@pytest.mark.parametrize("system", [well_specified_system(0.5), misspecified_system(0.75)])
def test_the_known_mean_is_unchanged(system):
    """The default is the known mean: no mean term, the same v_X as before to the bit."""
    known = fs.finite_sample_constants(system, 3)
    assert known.mean == "known" and set(known.mean_term.values()) == {0.0}
    assert known.reducible_error == {
        name: known.first_order[name] + known.second_order[name] for name in known.bias
    }
    estimated = fs.finite_sample_constants(system, 3, mean="estimated")
    assert estimated.bias == known.bias and estimated.second_order == known.second_order
    for name in known.bias:
        assert estimated.reducible_error[name] == pytest.approx(
            known.reducible_error[name] + estimated.mean_term[name], rel=1e-15
        )


def test_well_specified_closed_form_mean_term_is_the_expansion():
    """Well specified: the closed form tr(Q(G*) S_w) for every X equals the expansion's mean
    terms (SS's first-order part vanishes there, I's and MS's by construction)."""
    system, horizon = well_specified_system(0.5), 4
    closed = fs.finite_sample_constants(system, horizon, mean="estimated")
    limits = system_limits(system, horizon)
    expanded = fs.mean_terms(system, horizon, limits)
    offset = em.offset_term(
        true_predictor(system.A, system.B, horizon), em.window_mean_covariance(system, horizon)
    )
    for name in closed.bias:
        assert closed.mean_term[name] == pytest.approx(offset, rel=1e-12)
        assert expanded[name] == pytest.approx(offset, rel=1e-6), name


MEAN_TERM_LENGTHS = FIGURE_SETTINGS["fig2"].lengths("chapter")
"""The N of the estimated-mean Monte Carlo: the misspecified chapter's 20 to 3,000 (so its
fits are the chapter's programs, in chunks of 250), the extrapolation from N = 300 on."""


@pytest.mark.checks("v_X with the estimated mean")
@pytest.mark.parametrize(("a", "seed"), [(0.5, 81), (0.9, 82)], ids=["a=0.5", "a=0.9"])
def test_estimated_mean_constants_match_monte_carlo(a, seed):
    """The paper's misspecified system at H = 5 from a stationary start, every window
    centred by its own mean: v_X(estimated mean), extrapolated from 500 datasets over
    N = 300..3,000 (a per-dataset fit of N (L - B - control) = v + w / N), agrees within
    3 SE for SS, I and MS. The mean term is most of v_X (at a = 0.9 v_SS = 87 of which
    -63 is SS's first-order centring term: without it the check fails by 6 SE)."""
    system, horizon = misspecified_system(a), 5
    constants = fs.finite_sample_constants(system, horizon, True, mean="estimated")
    curves = finite_n_checks.monte_carlo_excess_curves(
        system,
        horizon,
        MEAN_TERM_LENGTHS,
        500,
        shifted_seed(seed),
        stationary_start=True,
        constants=constants,
        mean="estimated",
    )
    assert curves.mean == "estimated" and curves.unconverged.sum() == 0
    for name in ("SS", "I", "MS"):
        estimate, error = curves.extrapolated_constant(name, 300)
        assert_agrees(
            estimate,
            constants.reducible_error[name],
            error,
            f"v_{name} estimated mean a={a}",
            within=3,
        )
