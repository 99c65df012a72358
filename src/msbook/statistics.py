"""Sufficient statistics of least squares: Gram matrices, accumulated as prefix sums.

Every estimator of the book (SS, MS and the intermediate I) depends on a dataset only through

    S_zz = sum_t z_t z_t^T,   S_Yz = sum_t Y_t z_t^T,   S_YY = sum_t Y_t Y_t^T,

with z_t = [y_t; u_t; ...; u_{t+H-1}] and Y_t = [y_{t+1}; ...; y_{t+H}] for t = 1..N-H. Stacking
s_t = [z_t; Y_t], all three are blocks of one Gram matrix sum_t s_t s_t^T. For the single-step
fit take H = 1: then s_t = [y_t; u_t; y_{t+1}] for t = 1..N-1.

The Gram matrix at every N of a grid comes from one running (prefix) sum along the trajectory,
so a whole N-curve costs about one pass over the data. The prefix sum is computed in blocks
(block sums, their cumulative sum, and a masked partial block), so memory is
O(N / block + grid) Gram matrices per dataset rather than O(N).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class RegressionGrams(NamedTuple):
    """Gram blocks of the regression Y_t ≈ G z_t, summed over ``count`` samples.

    Attributes
    ----------
    zz : jax.Array, shape (..., d_z, d_z)
    Yz : jax.Array, shape (..., d_Y, d_z)
    YY : jax.Array, shape (..., d_Y, d_Y)
    count : jax.Array, shape (...)
        Number of samples t summed.
    """

    zz: jax.Array
    Yz: jax.Array
    YY: jax.Array
    count: jax.Array


def regression_vectors(outputs: jax.Array, inputs: jax.Array, horizon: int) -> jax.Array:
    """s_t = [y_t; u_t; ...; u_{t+H-1}; y_{t+1}; ...; y_{t+H}] for t = 1..N-H.

    Parameters
    ----------
    outputs : array, shape (n_datasets, N, d_y)
        y_1..y_N of each dataset.
    inputs : array, shape (n_datasets, N, d_u)
        u_1..u_N of each dataset.
    horizon : int
        H (use 1 for the single-step regression).

    Returns
    -------
    jax.Array, shape (n_datasets, N - H, d_y + H d_u + H d_y)
    """
    length = outputs.shape[1]
    if length <= horizon:
        raise ValueError(f"need N > H samples, got N = {length}, H = {horizon}")
    n = length - horizon
    pieces = [outputs[:, :n]]
    pieces += [inputs[:, i : i + n] for i in range(horizon)]
    pieces += [outputs[:, k : k + n] for k in range(1, horizon + 1)]
    return jnp.concatenate(pieces, axis=-1)


@partial(jax.jit, static_argnames=("counts", "block_size"))
def _prefix_gram(vectors: jax.Array, counts: tuple[int, ...], block_size: int) -> jax.Array:
    n_datasets, length, dim = vectors.shape
    n_blocks = -(-length // block_size)
    padded = jnp.pad(vectors, ((0, 0), (0, n_blocks * block_size - length), (0, 0)))
    blocks = padded.reshape(n_datasets, n_blocks, block_size, dim)
    block_grams = jnp.einsum("bkti,bktj->bkij", blocks, blocks)
    cumulative = jnp.concatenate(
        [jnp.zeros((n_datasets, 1, dim, dim)), jnp.cumsum(block_grams, axis=1)], axis=1
    )
    counts_array = np.asarray(counts)
    full_blocks = counts_array // block_size
    remainder = counts_array % block_size
    base = cumulative[:, full_blocks]
    partial_blocks = blocks[:, np.minimum(full_blocks, n_blocks - 1)]
    mask = (np.arange(block_size)[None, :] < remainder[:, None]).astype(float)
    masked = partial_blocks * mask[None, :, :, None]
    return base + jnp.einsum("bgti,bgtj->bgij", masked, partial_blocks)


def prefix_gram(vectors: jax.Array, counts: np.ndarray, block_size: int = 32) -> jax.Array:
    """sum_{t < n} s_t s_t^T for every n in ``counts``, batched over datasets.

    Parameters
    ----------
    vectors : array, shape (n_datasets, T, d)
        The per-sample vectors s_t.
    counts : array of int, shape (G,)
        Sample counts n (1 <= n <= T).
    block_size : int
        Length of the blocks of the two-level prefix sum.

    Returns
    -------
    jax.Array, shape (n_datasets, G, d, d)
    """
    counts = np.asarray(counts, dtype=int).ravel()
    if counts.size == 0 or counts.min() < 1 or counts.max() > vectors.shape[1]:
        raise ValueError(f"counts must lie in [1, {vectors.shape[1]}], got {counts}")
    return _prefix_gram(vectors, tuple(int(c) for c in counts), block_size)


def regression_grams(
    outputs: jax.Array, inputs: jax.Array, horizon: int, lengths: np.ndarray
) -> RegressionGrams:
    """Gram blocks of the H-step regression at every dataset length N in ``lengths``.

    A dataset of length N gives N - H samples (t = 1..N-H), the sums of eq. (multistep LS).

    Returns
    -------
    RegressionGrams
        Arrays of shape (n_datasets, G, ., .).
    """
    lengths = np.asarray(lengths, dtype=int).ravel()
    if lengths.size and lengths.max() > outputs.shape[1]:
        raise ValueError(f"lengths exceed the trajectory length {outputs.shape[1]}")
    counts = lengths - horizon
    if counts.size == 0 or counts.min() < 1:
        raise ValueError(f"need every N > H = {horizon}, got lengths {lengths}")
    return _regression_grams(outputs, inputs, horizon, tuple(int(c) for c in counts))


@partial(jax.jit, static_argnames=("horizon", "counts"))
def _regression_grams(outputs, inputs, horizon: int, counts: tuple[int, ...]) -> RegressionGrams:
    # One compiled function per (shapes, H, counts): the slices that build s_t would
    # otherwise each be compiled on their own, for every H.
    vectors = regression_vectors(outputs, inputs, horizon)
    gram = _prefix_gram(vectors, counts, 32)
    d_z = outputs.shape[-1] + horizon * inputs.shape[-1]
    counts = jnp.broadcast_to(jnp.asarray(counts, dtype=float), gram.shape[:2])
    return RegressionGrams(
        zz=gram[..., :d_z, :d_z],
        Yz=gram[..., d_z:, :d_z],
        YY=gram[..., d_z:, d_z:],
        count=counts,
    )
