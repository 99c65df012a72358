"""B(X) and v_X at p lags: at p = 1 those of finite_sample, at p = 2 a Monte Carlo's."""

import jax
import numpy as np
import pytest

from msbook.models.lags import (
    intermediate_lagged_fit,
    lagged_predictors,
    lagged_regression_vectors,
    multistep_loss,
)
from msbook.models.simulation import simulate
from msbook.models.systems import (
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.theory import lagged
from msbook.theory.finite_sample import finite_sample_constants, lag_covariances
from msbook.theory.lagged import lagged_constants, lagged_lag_covariances, lagged_second_moment


@pytest.mark.parametrize(
    "system",
    [misspecified_system(0.5), well_specified_system(0.5), misspecified_controlled_system(0.5)],
    ids=["misspecified", "well-specified", "misspecified-with-input"],
)
def test_one_lag_gives_the_finite_sample_constants(system):
    horizon = 3
    mine = lagged_constants(system, horizon, 1)
    reference = finite_sample_constants(system, horizon, stationary_start=True, mean="known")
    for name in ("SS", "I", "MS"):
        assert mine.bias[name] == pytest.approx(reference.bias[name], rel=1e-9)
        assert mine.reducible_error[name] == pytest.approx(
            reference.reducible_error[name], rel=1e-6
        )
    assert all(mine.converged.values())
    covariances, expected = lagged_lag_covariances(system, horizon, 1), lag_covariances(system, 3)
    for got, want in zip(covariances, expected, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_the_tail_of_the_lag_covariances_continues_the_explicit_lags():
    system, horizon, lags = misspecified_controlled_system(0.75), 2, 3
    covariances = lagged_lag_covariances(system, horizon, lags)
    last = horizon + lags - 1
    window = 2 * last + 3
    window_covariance = lagged.output_input_window_covariance(system, window)
    first = lagged._stacked_index(system, horizon, lags, window, 0)
    for shift in range(last + 1, last + 4):
        later = lagged._stacked_index(system, horizon, lags, window, shift)
        np.testing.assert_allclose(
            covariances.at(shift), window_covariance[np.ix_(first, later)], atol=1e-12
        )
    np.testing.assert_allclose(
        covariances.explicit[0], lagged_second_moment(system, horizon, lags), atol=1e-14
    )


def test_the_reducible_errors_at_two_lags_match_a_monte_carlo():
    # y_t of Section IV-B is not an AR(p) for any p: B(SS) > B(I) > B(MS) at p = 2
    system, horizon, lags = misspecified_system(0.5), 3, 2
    length, n_datasets = 1000, 400  # the O(1/N^2) remainder: about 2 % of v_X at N = 1000
    constants = lagged_constants(system, horizon, lags)
    sigma = lagged_second_moment(system, horizon, lags)
    data = simulate(system, jax.random.key(0), n_datasets, length, stationary_start=True)
    w = lagged_regression_vectors(np.asarray(data.outputs), np.asarray(data.inputs), horizon, lags)
    moments = np.einsum("mta,mtb->mab", w, w) / w.shape[1]
    least_squares = lagged_predictors(moments, 1, 0, horizon, lags).predictors
    fit = intermediate_lagged_fit(moments, 1, 0, horizon, lags, derivatives="exact")
    assert fit.converged.all()
    predictors = {"SS": least_squares["SS"], "I": fit.G, "MS": least_squares["MS"]}
    for name, G in predictors.items():
        scaled = length * (multistep_loss(G, sigma) - constants.bias[name])
        error = scaled.std(ddof=1) / np.sqrt(n_datasets)
        assert abs(scaled.mean() - constants.reducible_error[name]) < 3 * error, name


def test_the_lagged_advice_reads_its_constants_and_has_the_advice_keys():
    """best is the least B + v / N among the converged, each N* solves B(X) + v_X / N =
    B(Y) + v_Y / N, and the report has the keys of :meth:`msbook.theory.advice.Advice.to_json`."""
    from msbook.theory.advice import advise
    from msbook.theory.lagged import lagged_advice

    system = misspecified_system(0.5)
    report = lagged_advice(system, 3, 400, 2)
    constants = lagged_constants(system, 3, 2)
    expected = {x: constants.bias[x] + constants.reducible_error[x] / 400 for x in constants.bias}
    assert report["best"] == min(expected, key=expected.get)
    assert report["expected_loss"] == pytest.approx(expected, rel=1e-12)
    for pair, length in report["crossovers"].items():
        first, second = pair.split("->")
        at = {x: constants.bias[x] + constants.reducible_error[x] / length for x in (first, second)}
        assert at[first] == pytest.approx(at[second], rel=1e-10)
    assert set(report) - {"lags"} == set(advise(system, 3, 400, True).to_json())
