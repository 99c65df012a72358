"""Gram matrices of least squares as prefix sums, against explicit NumPy sums."""

import jax.numpy as jnp
import numpy as np
import pytest

from msbook.models.grams import RegressionGrams, prefix_gram, regression_grams, regression_vectors
from msbook.models.seeds import random_generator


def _explicit_grams(outputs, inputs, horizon, length):
    """S_zz, S_Yz, S_YY over t = 1..N-H by a Python loop over the samples of one dataset."""
    d_y, d_u = outputs.shape[-1], inputs.shape[-1]
    d_z = d_y + horizon * d_u
    zz, Yz, YY = (
        np.zeros((d_z, d_z)),
        np.zeros((horizon * d_y, d_z)),
        np.zeros((horizon * d_y,) * 2),
    )
    for t in range(length - horizon):
        z = np.concatenate([outputs[t]] + [inputs[t + i] for i in range(horizon)])
        Y = np.concatenate([outputs[t + k] for k in range(1, horizon + 1)])
        zz += np.outer(z, z)
        Yz += np.outer(Y, z)
        YY += np.outer(Y, Y)
    return zz, Yz, YY


@pytest.fixture(scope="module")
def rollouts():
    rng = random_generator(5)
    return rng.standard_normal((2, 100, 2)), rng.standard_normal((2, 100, 1))


def test_prefix_gram_matches_direct_sum():
    rng = random_generator(0)
    vectors = rng.standard_normal((2, 200, 3))
    counts = np.array([1, 63, 64, 65, 127, 128, 200])
    grams = np.asarray(prefix_gram(vectors, counts, block_size=64))
    for g, count in enumerate(counts):
        direct = np.einsum("bti,btj->bij", vectors[:, :count], vectors[:, :count])
        assert np.allclose(grams[:, g], direct, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="counts"):
        prefix_gram(vectors, np.array([0, 5]))


def test_regression_vectors_layout():
    outputs = np.arange(10.0).reshape(1, 10, 1)
    inputs = 100 + np.arange(10.0).reshape(1, 10, 1)
    vectors = np.asarray(regression_vectors(outputs, inputs, 2))
    assert vectors.shape == (1, 8, 5)
    assert np.array_equal(vectors[0, 0], [0.0, 100.0, 101.0, 1.0, 2.0])


def test_regression_vectors_last_sample_and_horizon_check():
    outputs = np.arange(20.0).reshape(1, 10, 2)
    inputs = np.zeros((1, 10, 0))
    vectors = np.asarray(regression_vectors(outputs, inputs, 3))
    assert vectors.shape == (1, 7, 2 + 3 * 2)
    # the last sample t = N - H: z = y_{N-H}, Y = [y_{N-H+1}; ...; y_N]
    np.testing.assert_array_equal(vectors[0, -1], outputs[0, 6:].ravel())
    with pytest.raises(ValueError, match="N > H"):
        regression_vectors(outputs, inputs, 10)


@pytest.mark.parametrize("block_size", [1, 7, 32, 500])
def test_prefix_gram_does_not_depend_on_the_block_size(block_size):
    rng = random_generator(1)
    vectors = rng.standard_normal((1, 90, 2))
    counts = np.array([1, 7, 8, 31, 32, 33, 90])
    reference = np.einsum("bti,btj->bij", vectors, vectors)
    grams = np.asarray(prefix_gram(vectors, counts, block_size=block_size))
    assert grams.shape == (1, counts.size, 2, 2)
    np.testing.assert_allclose(grams[:, -1], reference, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        grams[0, 0], np.outer(vectors[0, 0], vectors[0, 0]), rtol=1e-12, atol=1e-15
    )
    with pytest.raises(ValueError, match="counts"):
        prefix_gram(vectors, np.array([91]), block_size=block_size)


@pytest.mark.parametrize("horizon", [1, 3])
@pytest.mark.parametrize("with_inputs", [True, False])
def test_regression_grams_match_explicit_sums(rollouts, horizon, with_inputs):
    """Lengths on both sides of the 32-sample blocks of the prefix sum, and N = H + 1."""
    outputs, inputs = rollouts
    if not with_inputs:
        inputs = np.zeros(outputs.shape[:2] + (0,))
    lengths = np.array([horizon + 1, 32 + horizon, 33 + horizon, 65 + horizon, 100])
    grams = regression_grams(jnp.asarray(outputs), jnp.asarray(inputs), horizon, lengths)
    assert isinstance(grams, RegressionGrams)
    d_z = 2 + horizon * inputs.shape[-1]
    assert grams.zz.shape == (2, lengths.size, d_z, d_z)
    assert grams.Yz.shape == (2, lengths.size, 2 * horizon, d_z)
    assert grams.YY.shape == (2, lengths.size, 2 * horizon, 2 * horizon)
    np.testing.assert_array_equal(np.asarray(grams.count), np.tile(lengths - horizon, (2, 1)))
    for dataset in range(2):
        for g, length in enumerate(lengths):
            explicit = _explicit_grams(outputs[dataset], inputs[dataset], horizon, length)
            for ours, theirs in zip(grams[:3], explicit, strict=True):
                np.testing.assert_allclose(
                    np.asarray(ours)[dataset, g], theirs, rtol=1e-12, atol=1e-12
                )


def test_regression_grams_refuse_lengths_off_the_trajectory(rollouts):
    outputs, inputs = rollouts
    with pytest.raises(ValueError, match="exceed"):
        regression_grams(outputs, inputs, 2, np.array([50, 101]))
    with pytest.raises(ValueError, match="N > H"):
        regression_grams(outputs, inputs, 2, np.array([2, 50]))
    with pytest.raises(ValueError, match="N > H"):
        regression_grams(outputs, inputs, 2, np.array([], dtype=int))


def test_per_sample_divides_by_the_count_and_leaves_population_grams_unchanged():
    from msbook.models.grams import per_sample

    grams = RegressionGrams(
        np.full((2, 2), 8.0), np.full((1, 2), 4.0), np.full((1, 1), 2.0), np.asarray(4.0)
    )
    scaled = per_sample(grams)
    np.testing.assert_array_equal(scaled.zz, np.full((2, 2), 2.0))
    np.testing.assert_array_equal(scaled.Yz, np.ones((1, 2)))
    assert float(scaled.count) == 1.0
    again = per_sample(scaled)
    np.testing.assert_array_equal(again.YY, scaled.YY)
