import jax
import numpy as np
import pytest
from helpers import committed_summary, smallest_gap

from msbook.experiments.figure_settings import FIGURE_SETTINGS
from msbook.experiments.montecarlo import (
    ESTIMATORS,
    HorizonCurves,
    LossCurves,
    fit_predictors,
    loss_curves,
    mean_and_standard_error,
)
from msbook.fit.estimators import single_step_model
from msbook.models.grams import RegressionGrams, regression_grams, regression_vectors
from msbook.models.loss import empirical_loss
from msbook.models.moments import population_grams, stationary_state_covariance
from msbook.models.seeds import random_generator, random_key, shifted_seed
from msbook.models.simulation import dataset_keys, simulate, simulate_from_keys
from msbook.models.systems import (
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.theory.asymptotics import reducible_errors
from msbook.theory.limits import rolled_out_minimum, starting_points

EXTRAPOLATED_FROM = 200
"""The smallest N of the extrapolation N E[excess] = c + b / N of the closed-form checks."""


def _extrapolated_within_3_5_se(system, horizon, lengths, n_datasets, seed):
    """A Monte Carlo over ``lengths`` whose extrapolated N E[excess] of each estimator lies
    within 3.5 SE of its closed form (deterministic seed; 3.5 SE leaves room for no
    accident); returns {name: (estimate, standard error)} and the closed forms."""
    curves = loss_curves(system, horizon, lengths, n_datasets, seed=shifted_seed(seed))
    assert curves.converged.all()
    closed = reducible_errors(system, horizon)
    estimates = {}
    for name in ESTIMATORS:
        estimate, standard_error = curves.extrapolated(name, min_length=EXTRAPOLATED_FROM)
        assert abs(estimate - closed[name]) < 3.5 * standard_error, (name, estimate, closed)
        estimates[name] = (estimate, standard_error)
    return estimates, closed


@pytest.mark.checks("Prop. III.1", "Prop. III.2", "Prop. III.3")
def test_closed_forms_match_monte_carlo_paper_system():
    """The paper's system (a = 0.5, H = 5): a 200-dataset Monte Carlo on the well-specified
    chapter's N grid (one chunk of the chapter's shapes) has each extrapolated N E[excess]
    within 3.5 SE of its closed form, and within 4 combined SE of the committed paper-scale
    run (2,500 datasets, another seed), the check with the power to tell the constants apart
    (tests/test_figures.py)."""
    estimates, _ = _extrapolated_within_3_5_se(
        well_specified_system(0.5), 5, FIGURE_SETTINGS["fig1"].lengths("chapter"), 200, seed=11
    )
    committed = committed_summary("paper", "fig1")["monte_carlo"]["0.5"]
    for name, (estimate, standard_error) in estimates.items():
        reference = committed[name]
        spread = np.hypot(standard_error, reference["standard_error"])
        assert abs(estimate - reference["N_times_excess_limit"]) < 4 * spread, (name, estimate)


@pytest.mark.checks("Prop. III.1", "Prop. III.2", "Prop. III.3")
def test_closed_forms_match_monte_carlo_rich_system(rich_system):
    """An 800-dataset Monte Carlo of a system with inputs and B_w != I, on the chapter's N
    from N = 200 on (the lengths the extrapolation uses): each extrapolated N E[excess] within
    3.5 SE of its closed form, and 7 SE below the smallest gap between the constants, so that a
    swapped constant (I for SS, ...), which would also need to be within 3.5 SE, fails."""
    lengths = FIGURE_SETTINGS["fig1"].lengths("chapter")
    estimates, closed = _extrapolated_within_3_5_se(
        rich_system, 3, lengths[lengths >= EXTRAPOLATED_FROM], 800, seed=12
    )
    for name, (_, standard_error) in estimates.items():
        assert 7 * standard_error < smallest_gap(closed), name


def test_same_seed_same_numbers_independent_of_chunking():
    system = well_specified_system(0.75)
    lengths = np.array([30, 60, 90])
    first = loss_curves(system, 3, lengths, n_datasets=10, seed=shifted_seed(5), chunk_size=3)
    again = loss_curves(system, 3, lengths, n_datasets=10, seed=shifted_seed(5), chunk_size=3)
    second = loss_curves(system, 3, lengths, n_datasets=10, seed=shifted_seed(5), chunk_size=10)
    other = loss_curves(system, 3, lengths, n_datasets=10, seed=shifted_seed(6))
    for name in ESTIMATORS:
        # Same seed, same shapes, same machine: bitwise equal (XLA is deterministic on CPU).
        assert np.array_equal(first.values[name], again.values[name])
        # Another chunking changes the batch shapes, and XLA may vectorise differently: the
        # last bits can move (by an ulp). Rounding of 1e-16 relative, amplified
        # by the conditioning of the least-squares and LM solves (here < 1e4), stays far below
        # 1e-10; a dataset given another key would change the losses by O(1).
        np.testing.assert_allclose(first.values[name], second.values[name], rtol=1e-10, atol=0)
        assert np.all(np.abs(first.values[name] - other.values[name]) > 1e-6 * first.values[name])


def test_simulation_is_reproducible_and_stationary_start():
    system = well_specified_system(0.9)
    a = simulate(system, random_key(0), 4, 50)
    b = simulate(system, random_key(0), 4, 50)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.inputs, b.inputs)
    assert np.allclose(a.outputs, a.states)  # C = I, D_v = 0
    n = 20000
    first = simulate(system, random_key(1), n, 1, stationary_start=True).states[:, 0]
    _assert_covariance_within_4_se(np.asarray(first), stationary_state_covariance(system))
    # from x_0 = 0, x_1 = B u_0 + w_0 with u_0, w_0 ~ N(0, I): covariance B B^T + I
    cold = simulate(system, random_key(1), n, 1).states[:, 0]
    _assert_covariance_within_4_se(np.asarray(cold), system.B @ system.B.T + np.eye(2))


def _assert_covariance_within_4_se(samples, covariance):
    """Each entry of the sample covariance within 4 SE of ``covariance``: for Gaussian
    samples Var(S_ij) = (Sigma_ii Sigma_jj + Sigma_ij^2) / n."""
    n = samples.shape[0]
    standard_error = np.sqrt(
        (np.outer(np.diag(covariance), np.diag(covariance)) + covariance**2) / n
    )
    assert np.all(np.abs(np.cov(samples.T) - covariance) < 4 * standard_error)


def test_bad_monte_carlo_input():
    with pytest.raises(ValueError, match="lengths"):
        loss_curves(well_specified_system(0.5), 5, [8, 50], 10, seed=shifted_seed(0))
    with pytest.raises(ValueError, match="H must be"):
        loss_curves(well_specified_system(0.5), 0, [50], 10, seed=shifted_seed(0))


def _synthetic_curves(rng, n_datasets, lengths, c, b, noise):
    """N * value = c + b / N + noise, the noise i.i.d. N(0, noise^2) per dataset and N."""
    scaled = c + b / lengths + noise * rng.standard_normal((n_datasets, lengths.size))
    values = {name: scaled / lengths for name in ESTIMATORS}
    converged = np.ones((n_datasets, lengths.size), dtype=bool)
    return LossCurves(lengths, values, converged, horizon=1, seed=0)


def test_standard_errors_on_synthetic_data_have_the_stated_coverage():
    """scaled_mean, standard_error, scaled_standard_error and extrapolated on data with a known
    answer: the 95 % intervals they imply must cover it in 95 % of 400 replications.

    An inflated standard error would make every Monte Carlo test of the suite vacuous, a
    deflated one would make its "z > 3" trivial. With 400 replications the coverage has a
    binomial SE of 1.1 %, so [0.92, 0.98] rejects an SE off by a factor 1.3 either way
    (coverage 86 % or 99 %).
    """
    rng = random_generator(2026)
    lengths = np.array([100, 200, 400, 800, 1600])
    c, b, noise, n_datasets = 5.0, 300.0, 2.0, 50
    design = np.column_stack([np.ones(lengths.size), 1.0 / lengths])
    intercept_weights = np.linalg.pinv(design)[0]
    covered = {"extrapolated": [], "scaled_mean": [], "standard_error": []}
    ratios = []
    for _ in range(400):
        curves = _synthetic_curves(rng, n_datasets, lengths, c, b, noise)
        estimate, error = curves.extrapolated("SS", min_length=100)
        covered["extrapolated"].append(abs(estimate - c) < 1.96 * error)
        # the stated SE against the true one, sigma ||w|| / sqrt(n)
        true_error = noise * np.linalg.norm(intercept_weights) / np.sqrt(n_datasets)
        ratios.append(error / true_error)
        truth = c + b / lengths
        mean, scaled_error = curves.scaled_mean("I"), curves.scaled_standard_error("I")
        covered["scaled_mean"].append(np.abs(mean - truth) < 1.96 * scaled_error)
        plain = curves.standard_error("MS") * lengths
        np.testing.assert_allclose(plain, scaled_error, rtol=1e-12, atol=0)
        covered["standard_error"].append(
            np.abs(curves.mean("MS") - truth / lengths) < 1.96 * curves.standard_error("MS")
        )
    for name, hits in covered.items():
        assert 0.92 <= np.mean(hits) <= 0.98, name
    # a sample SD over n = 50 has relative SD 1 / sqrt(2 (n - 1)) = 0.1, so the mean ratio
    # over 400 replications has SD 0.005 (and a bias of about -1 / (4 n)): 0.03 is 6 SD
    assert abs(np.mean(ratios) - 1) < 0.03


def test_extrapolated_limit_on_synthetic_data_has_the_stated_coverage():
    """value = B + v / N + noise with the noise correlated across N within a dataset (as for
    nested prefixes of one trajectory): the intercept and its SE cover B at 95 %."""
    rng = random_generator(7)
    lengths = np.array([15_000, 60_000])
    B, v = 4.0, 900.0
    hits = []
    for _ in range(400):
        shared = rng.standard_normal((40, 1))
        own = rng.standard_normal((40, lengths.size))
        noise = 0.02 * (shared + 0.5 * own) * np.sqrt(15_000 / lengths)
        values = {name: B + v / lengths + noise for name in ESTIMATORS}
        curves = LossCurves(lengths, values, np.ones((40, 2), bool), horizon=1, seed=0)
        estimate, error = curves.extrapolated_limit("SS")
        hits.append(abs(estimate - B) < 1.96 * error)
    assert 0.92 <= np.mean(hits) <= 0.98
    with pytest.raises(ValueError, match="2 lengths"):
        LossCurves(
            lengths[:1],
            {n: values[n][:, :1] for n in ESTIMATORS},
            np.ones((40, 1), bool),
            horizon=1,
            seed=0,
        ).extrapolated_limit("SS")


def test_paired_difference_on_synthetic_data_has_the_stated_coverage():
    """HorizonCurves.paired_difference: two losses sharing a large common part; the paired
    SE must cover the true mean difference at 95 % (and be far below the unpaired one)."""
    rng = random_generator(11)
    n_datasets, horizons = 60, np.array([5, 10])
    true_difference = np.array([0.05, -0.02])
    hits, ratios = [], []
    for _ in range(400):
        common = rng.standard_normal((n_datasets, 2))
        first = 3 + common + 0.1 * rng.standard_normal((n_datasets, 2))
        second = first - true_difference - 0.1 * rng.standard_normal((n_datasets, 2))
        values = {"SS": first, "I": second, "MS": second}
        curves = HorizonCurves(
            horizons, values, np.ones((n_datasets, 2), bool), length=300, seed=0, limits={}
        )
        mean, error = curves.paired_difference("SS", "I")
        hits.append(np.abs(mean - true_difference) < 1.96 * error)
        # the difference is true_difference + 0.1 N(0, 1): the paired SE is 0.1 / sqrt(n),
        # while the unpaired one would be about sqrt(2) / sqrt(n), ten times larger
        ratios.append(error / (0.1 / np.sqrt(n_datasets)))
    assert 0.92 <= np.mean(hits) <= 0.98
    assert abs(np.mean(ratios) - 1) < 0.03  # as above: SD 0.1 / sqrt(800) per entry


@pytest.mark.parametrize("controlled", [False, True], ids=["misspecified", "with input"])
def test_single_start_fits_land_in_the_global_basin(controlled):
    """The Monte Carlo fits I from SS only; B(I) and the population controllers use many
    starts. On a sample of datasets at small, middle and large N, a multi-start refit on the
    same Grams (limits.rolled_out_minimum: SS, MS, zero and a 13-point grid) finds no lower
    multi-step loss beyond rounding."""
    system = misspecified_controlled_system(0.75) if controlled else misspecified_system(0.9)
    horizon, lengths = 10, np.array([40, 150, 1500])
    keys = dataset_keys(random_key(13), 8)
    predictors, fit = fit_predictors(system, keys, lengths, horizon)
    assert bool(np.all(fit.converged))
    data = simulate_from_keys(system, keys, int(lengths.max()))
    single = regression_grams(data.outputs, data.inputs, 1, lengths)
    multi = regression_grams(data.outputs, data.inputs, horizon, lengths)
    G_y, G_u = single_step_model(single)
    losses = np.asarray(empirical_loss(predictors["I"], multi))
    for dataset in range(8):
        for g in range(lengths.size):
            grams = RegressionGrams(*(np.asarray(g_)[dataset, g] for g_ in multi))
            starts = starting_points(
                (np.asarray(G_y[dataset, g]), np.asarray(G_u[dataset, g])),
                np.asarray(predictors["MS"][dataset, g]),
                n_random=0,
                seed=0,
            )
            best = rolled_out_minimum(grams, horizon, *starts)
            assert losses[dataset, g] <= best.bias + 1e-9 * abs(best.bias), (dataset, g)


def test_chunk_bounds_cover_every_dataset_once():
    from msbook.experiments.montecarlo import chunk_bounds

    assert chunk_bounds(10, 4) == [(0, 4), (4, 8), (8, 10)]
    assert chunk_bounds(3, 10) == [(0, 3)]
    with pytest.raises(ValueError, match="chunk_size"):
        chunk_bounds(3, 0)


def test_over_chunks_joins_pytrees_by_dataset():
    """Each chunk's leaves are concatenated along the dataset axis, whatever the nesting."""
    from msbook.experiments.montecarlo import over_chunks

    keys = dataset_keys(random_key(0), 7)

    def compute(chunk):
        first = np.asarray(jax.random.key_data(chunk))[:, -1].astype(float)
        return {"a": first, "b": (first[:, None] * np.ones((1, 2)),)}, first > 0

    seen = []
    joined = over_chunks(keys, 3, lambda chunk: seen.append(chunk.shape) or compute(chunk))
    whole = compute(keys)
    np.testing.assert_array_equal(joined[0]["a"], whole[0]["a"])
    np.testing.assert_array_equal(joined[0]["b"][0], whole[0]["b"][0])
    np.testing.assert_array_equal(joined[1], whole[1])
    # 7 keys in chunks of at most 3: three chunks of 3, the last padded (one shape, one compile)
    assert seen == [(3,), (3,), (3,)]


def test_balanced_chunks_are_equal_and_within_the_chunk_size():
    from msbook.experiments.montecarlo import balanced_chunk_size

    assert balanced_chunk_size(400, 250) == 200
    assert balanced_chunk_size(800, 250) == 200
    assert balanced_chunk_size(7, 3) == 3
    assert balanced_chunk_size(5, 10) == 5
    for n in range(1, 60):
        for chunk_size in range(1, 20):
            size = balanced_chunk_size(n, chunk_size)
            assert size <= chunk_size and -(-n // size) == -(-n // chunk_size)


def test_mean_and_standard_error_over_datasets():
    """The mean over axis 0 and s / sqrt(n) with the n - 1 sample deviation, per column."""
    values = np.array([[1.0, 10.0], [2.0, 10.0], [4.0, 13.0], [5.0, 7.0]])
    mean, error = mean_and_standard_error(values)
    np.testing.assert_allclose(mean, [3.0, 10.0])
    np.testing.assert_allclose(error, [np.sqrt(10 / 3) / 2, np.sqrt(6) / 2])
    mean, error = mean_and_standard_error(values[:, 0])
    assert mean == 3.0 and error == pytest.approx(np.sqrt(10 / 3) / 2)


def _centred_moments(outputs, inputs, length, horizon):
    """sum_t w_t w_t^T of the first N samples centred by hand (y and u each by its mean)."""
    y, u = outputs[:, :length], inputs[:, :length]
    y_bar, u_bar = y.mean(axis=1), u.mean(axis=1)
    vectors = np.asarray(regression_vectors(y - y_bar[:, None], u - u_bar[:, None], horizon))
    return np.einsum("nti,ntj->nij", vectors, vectors), y_bar, u_bar


def test_centred_fits_are_fits_of_centred_windows_and_the_offset_is_exact():
    """Centring from prefix sums (fit_from_data(centred=True)) is centring the first N samples
    by hand, y and u each by its own mean: the single-step and H-step Grams (every block), the
    means, and so SS and MS (closed forms of those Grams); and trajectory_losses'
    estimated-mean value is L(Ĝ) + ‖m_Y - Ĝ m_z‖² with m_z = [ȳ; ū; ...; ū] and
    m_Y = [ȳ; ...; ȳ] built here. The shapes of test_single_start_fits_land_in_the_global_basin
    (a system with an input, H = 10, three N), whose fit programs it reuses."""
    from msbook.experiments.montecarlo import centred_grams, fit_from_data, trajectory_losses
    from msbook.models.rollout import rollout_predictor_numpy

    system, horizon, lengths = misspecified_controlled_system(0.75), 10, np.array([40, 150, 1500])
    data = simulate_from_keys(system, dataset_keys(random_key(13), 8), int(lengths.max()))
    outputs, inputs = np.asarray(data.outputs), np.asarray(data.inputs)
    predictors, _, means = fit_from_data(data.outputs, data.inputs, lengths, horizon, centred=True)
    estimated, _, _ = trajectory_losses(system, data, lengths, horizon, mean="estimated")
    population = population_grams(system, horizon)
    grams = {
        h: centred_grams(
            regression_grams(data.outputs, data.inputs, h, lengths),
            data.outputs,
            data.inputs,
            h,
            jax.numpy.asarray(lengths),
        )[0]
        for h in (1, horizon)
    }
    for column, length in enumerate(lengths):
        for h, centred in grams.items():
            moments, y_bar, u_bar = _centred_moments(outputs, inputs, length, h)
            d_z = 1 + h
            scale = np.abs(moments).max()
            for block, expected in (
                (centred.zz, moments[:, :d_z, :d_z]),
                (centred.Yz, moments[:, d_z:, :d_z]),
                (centred.YY, moments[:, d_z:, d_z:]),
            ):
                assert np.abs(np.asarray(block[:, column]) - expected).max() < 1e-12 * scale
        assert np.asarray(means.outputs[:, column]) == pytest.approx(y_bar, rel=1e-12)
        assert np.asarray(means.inputs[:, column]) == pytest.approx(u_bar, rel=1e-12)
        single, _, _ = _centred_moments(outputs, inputs, length, 1)
        multi, _, _ = _centred_moments(outputs, inputs, length, horizon)
        d_z = 1 + horizon
        for dataset in range(outputs.shape[0]):
            by_hand = {
                "MS": multi[dataset, d_z:, :d_z] @ np.linalg.inv(multi[dataset, :d_z, :d_z]),
            }
            theta = single[dataset, 2:, :2] @ np.linalg.inv(single[dataset, :2, :2])
            by_hand["SS"] = rollout_predictor_numpy(theta[:, :1], theta[:, 1:], horizon)
            for name, G in by_hand.items():
                fitted = np.asarray(predictors[name][dataset, column])
                assert fitted == pytest.approx(G, rel=1e-8, abs=1e-10), (name, length)
        m_z = np.concatenate([y_bar] + [u_bar] * horizon, axis=-1)
        m_Y = np.concatenate([y_bar] * horizon, axis=-1)
        for name, G in predictors.items():
            G = np.asarray(G[:, column])
            offset = np.sum((m_Y - np.einsum("nij,nj->ni", G, m_z)) ** 2, axis=-1)
            loss = np.asarray(empirical_loss(G[:, None], population))[:, 0]
            assert estimated[name][:, column] == pytest.approx(loss + offset, rel=1e-9), name


def test_a_mean_of_another_name_is_refused():
    """mean is "known" (the default) or "estimated"; anything else fails before any fit."""
    from msbook.experiments.montecarlo import trajectory_losses
    from msbook.models.simulation import Trajectories

    data = Trajectories(np.zeros((2, 20, 2)), np.zeros((2, 20, 0)), np.ones((2, 20, 1)))
    with pytest.raises(ValueError, match="mean must be"):
        trajectory_losses(misspecified_system(0.75), data, np.array([20]), 3, mean="centred")
