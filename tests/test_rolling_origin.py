"""Rolling origins: each score is the loss of the window's fit on the block after it."""

import numpy as np
import pytest

from msbook.experiments.rolling_origin import RollingOrigin, rolling_origin
from msbook.models.seeds import random_generator, random_key
from msbook.models.simulation import simulate
from msbook.models.systems import misspecified_controlled_system


@pytest.fixture(scope="module")
def series():
    data = simulate(misspecified_controlled_system(0.75), random_key(3), 1, 400, True)
    return np.asarray(data.outputs[0]) + 5.0, 2.0 * np.asarray(data.inputs[0]) - 1.0


def explicit_multi_step_loss(y, u, origin, length, horizon, evaluation_length):
    """MS by numpy least squares on the centred window, scored by explicit residuals on the
    block after it (centred and scaled by the window's statistics): the oracle."""
    window, block = (
        slice(origin, origin + length),
        slice(origin + length, origin + length + evaluation_length),
    )
    mean_y, mean_u, sd_u = y[window].mean(0), u[window].mean(0), u[window].std(0)

    def regression(rows):
        yy, uu = y[rows] - mean_y, (u[rows] - mean_u) / sd_u
        count = len(yy) - horizon
        z = np.hstack([yy[:count]] + [uu[k : k + count] for k in range(horizon)])
        target = np.hstack([yy[k + 1 : k + 1 + count] for k in range(horizon)])
        return z, target

    z, target = regression(window)
    G = np.linalg.lstsq(z, target, rcond=None)[0].T
    z, target = regression(block)
    return np.mean(np.sum((target - z @ G.T) ** 2, axis=1))


def test_scores_are_the_window_fits_on_the_following_block(series):
    y, u = series
    result = rolling_origin(y, u, 3, [40, 80], 50, 30)
    assert result.origins[-1] + 80 + 50 <= len(y)
    for k in (0, len(result.origins) - 1):
        for g, length in enumerate((40, 80)):
            expected = explicit_multi_step_loss(y, u, result.origins[k], length, 3, 50)
            assert result.losses["MS"][k, g] == pytest.approx(expected, rel=1e-8)
    # every score of every predictor is a finite, positive mean squared error
    assert all(np.all(np.isfinite(v)) and np.all(v > 0) for v in result.losses.values())


def test_newey_west_standard_error_is_the_bartlett_formula():
    """statsmodels' HAC SE of a mean against the Bartlett-kernel formula written out."""
    rng = random_generator(0)
    values = np.convolve(rng.standard_normal(60), np.ones(4), mode="valid")
    result = RollingOrigin(2, np.array([10]), np.arange(0, 57 * 5, 5), 20, {}, np.ones((57, 1)))
    lags = result.overlap_lags
    assert lags == 6  # ceil((10 + 20) / 5)
    centred = values - values.mean()
    n = len(values)
    variance = centred @ centred / n
    for lag in range(1, lags + 1):
        variance += 2 * (1 - lag / (lags + 1)) * (centred[lag:] @ centred[:-lag]) / n
    mean, error = result.mean_and_standard_error(values)
    assert mean == pytest.approx(values.mean())
    assert error == pytest.approx(np.sqrt(variance / n), rel=1e-10)


def test_a_series_too_short_is_refused(series):
    y, u = series
    with pytest.raises(ValueError, match="fewer than"):
        rolling_origin(y, u, 3, [380], 50, 10)
    with pytest.raises(ValueError, match="longer than H"):
        rolling_origin(y, u, 3, [40], 3, 10)
