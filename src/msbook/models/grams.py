"""Sufficient statistics of least squares: Gram matrices, accumulated as prefix sums.

Every estimator of the book (SS, MS and the intermediate I) depends on a dataset only through

    S_zz = sum_t z_t z_t^T,   S_Yz = sum_t Y_t z_t^T,   S_YY = sum_t Y_t Y_t^T,

with z_t = [y_t; u_t; ...; u_{t+H-1}] and Y_t = [y_{t+1}; ...; y_{t+H}] for t = 1..N-H. Stacking
s_t = [z_t; Y_t], all three are blocks of one Gram matrix sum_t s_t s_t^T. For the single-step
fit take H = 1: then s_t = [y_t; u_t; y_{t+1}] for t = 1..N-1.

Every entry of s_t is a coordinate of x_{t+o} = [y_{t+o}; u_{t+o}] for an offset o in 0..H, so
every Gram entry is a sum of lagged products: with Pi_tau(p) = sum_{s <= p} x_s x_{s+tau}^T,

    sum_{t=1}^{n} x_{t+o}[i] x_{t+o'}[j] = Pi_tau(n + o)[i, j] - Pi_tau(o)[i, j],  tau = o' - o >= 0

(transposed for o' < o). :func:`regression_grams` therefore accumulates the (H + 1)
(d_y + d_u)^2 running sums Pi_tau once along each trajectory and gathers the Gram blocks at
every N of a grid from them (:func:`lagged_grams`), instead of summing the whole
(d_z + H d_y)^2 Gram matrix: 189 running sums instead of 3,844 entries at H = 20 for the
paper's system, and S_YY only when asked for. :func:`prefix_gram` (the whole Gram matrix by a
two-level prefix sum) serves general vectors and is the benchmark's baseline.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from msbook.models.compile_options import streaming_jit

__all__ = [
    "LAG_GROUP",
    "RegressionGrams",
    "lagged_grams",
    "per_sample",
    "prefix_gram",
    "regression_grams",
    "regression_vectors",
]


class RegressionGrams(NamedTuple):
    """Gram blocks of the regression Y_t ≈ G z_t, summed over ``count`` samples.

    Each parameter is a field of the same name.

    Parameters
    ----------
    zz : jax.Array or np.ndarray, shape (..., d_z, d_z)
        S_zz = sum_t z_t z_t^T.
    Yz : jax.Array or np.ndarray, shape (..., d_Y, d_z)
        S_Yz = sum_t Y_t z_t^T.
    YY : jax.Array or np.ndarray, shape (..., d_Y, d_Y)
        S_YY = sum_t Y_t Y_t^T (shape (..., 0, 0) where it is not accumulated).
    count : jax.Array or np.ndarray, shape (...)
        Number of samples t summed.
    """

    zz: jax.Array | np.ndarray
    Yz: jax.Array | np.ndarray
    YY: jax.Array | np.ndarray
    count: jax.Array | np.ndarray  # type: ignore[assignment]  # a field named like tuple.count


def per_sample(grams: RegressionGrams) -> RegressionGrams:
    """The Gram blocks of one dataset divided by their count, as NumPy arrays (count 1).

    Population Grams (count 1) come back unchanged.

    Parameters
    ----------
    grams : RegressionGrams
        The Gram blocks of one dataset (a single count).

    Returns
    -------
    RegressionGrams
        S_zz / n, S_Yz / n and S_YY / n, with count 1.
    """
    count = float(np.asarray(grams.count))
    zz, Yz, YY = (np.asarray(g) / count for g in grams[:3])
    return RegressionGrams(zz, Yz, YY, np.asarray(1.0))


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


def _prefix_bytes(vectors, *_, **__) -> float:
    """Bytes of the products v_t v_t^T of a batch."""
    return 8.0 * vectors.shape[0] * vectors.shape[1] * vectors.shape[2] ** 2


@streaming_jit(_prefix_bytes, static_argnames=("counts", "block_size"))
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


LAG_GROUP = 16
"""Datasets whose running lagged sums are held at once (about 5 MB each at H = 20, N = 3,000)."""


def regression_grams(
    outputs: jax.Array,
    inputs: jax.Array,
    horizon: int,
    lengths: np.ndarray,
    output_gram: bool = True,
) -> RegressionGrams:
    """Gram blocks of the H-step regression at every dataset length N in ``lengths``.

    A dataset of length N gives N - H samples (t = 1..N-H), the sums of eq. (multistep LS).
    With ``output_gram=False`` S_YY is not accumulated (the fits never use it) and ``YY`` has
    shape (..., 0, 0); the loss functions refuse such Grams.

    Parameters
    ----------
    outputs : jax.Array, shape (n_datasets, T, d_y)
        y_1..y_T of each dataset.
    inputs : jax.Array, shape (n_datasets, T, d_u)
        u_1..u_T of each dataset (d_u may be 0).
    horizon : int
        H (1 for the single-step regression).
    lengths : array of int, shape (G,)
        The dataset lengths N, each with H < N <= T.
    output_gram : bool
        Whether to accumulate S_YY too.

    Returns
    -------
    RegressionGrams
        Arrays of shape (n_datasets, G, ., .).

    Raises
    ------
    ValueError
        If a length exceeds T or is not above H.

    Examples
    --------
    The single-step Grams (H = 1) of two datasets at N = 25 and N = 50, so N - 1 samples each:

    >>> import msbook as ms
    >>> data = ms.simulate(ms.scalar_system(0.5), ms.random_key(0), 2, 50)
    >>> grams = ms.regression_grams(data.outputs, data.inputs, 1, [25, 50])
    >>> grams.zz.shape, grams.Yz.shape, grams.count.tolist()
    ((2, 2, 1, 1), (2, 2, 1, 1), [[24.0, 49.0], [24.0, 49.0]])
    >>> total = float(np.sum(data.outputs[0, :49] ** 2))
    >>> bool(np.isclose(grams.zz[0, 1, 0, 0], total))
    True
    """
    lengths = np.asarray(lengths, dtype=int).ravel()
    if lengths.size and lengths.max() > outputs.shape[1]:
        raise ValueError(f"lengths exceed the trajectory length {outputs.shape[1]}")
    counts = lengths - horizon
    if counts.size == 0 or counts.min() < 1:
        raise ValueError(f"need every N > H = {horizon}, got lengths {lengths}")
    return lagged_grams(outputs, inputs, horizon, jnp.asarray(counts), output_gram, LAG_GROUP)


def _layout(d_y: int, d_u: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """(offset o, coordinate of x = [y; u]) of every entry of s_t = [z_t; Y_t]."""
    offsets = [0] * d_y + [o for o in range(horizon) for _ in range(d_u)]
    offsets += [o for o in range(1, horizon + 1) for _ in range(d_y)]
    coordinates = list(range(d_y)) + [d_y + c for _ in range(horizon) for c in range(d_u)]
    coordinates += [c for _ in range(horizon) for c in range(d_y)]
    return np.array(offsets, dtype=int), np.array(coordinates, dtype=int)


def _lagged_sums(x: jax.Array, horizon: int) -> jax.Array:
    """Pi_tau(p) = sum_{s < p} x_s x_{s+tau}^T for tau = 0..H, p = 0..T: (n, H+1, T+1, d, d).

    One running sum over every lag at once (x_{s+tau} = 0 beyond T), so that the program's size
    does not grow with H.
    """
    length = x.shape[1]
    padded = jnp.pad(x, ((0, 0), (0, horizon), (0, 0)))
    lagged_index = np.arange(horizon + 1)[:, None] + np.arange(length)[None, :]
    lagged = padded[:, lagged_index]  # (n, H+1, T, d): x_{s+tau}
    products = x[:, None, :, :, None] * lagged[:, :, :, None, :]
    products = jnp.pad(products, ((0, 0), (0, 0), (1, 0), (0, 0), (0, 0)))
    return jnp.cumsum(products, axis=2)


def _lagged_bytes(outputs, inputs, horizon, *_, **__) -> float:
    """Bytes of the lagged products of a batch: x_s x_{s+tau}^T for every s, tau <= H."""
    dim = outputs.shape[-1] + inputs.shape[-1]
    return 8.0 * outputs.shape[0] * (horizon + 1) * outputs.shape[1] * dim * dim


@streaming_jit(_lagged_bytes, static_argnames=("horizon", "output_gram", "group"))
def lagged_grams(
    outputs: jax.Array,
    inputs: jax.Array,
    horizon: int,
    counts: jax.Array,
    output_gram: bool = True,
    group: int = LAG_GROUP,
) -> RegressionGrams:
    """The H-step Gram blocks after ``counts`` samples, from running sums of lagged products.

    Parameters
    ----------
    outputs : jax.Array, shape (n_datasets, T, d_y)
        y_1..y_T of each dataset.
    inputs : jax.Array, shape (n_datasets, T, d_u)
        u_1..u_T of each dataset (d_u may be 0).
    horizon : int
        H.
    counts : jax.Array of int, shape (G,)
        Sample counts n = N - H, each in [1, T - H] (traced: one compilation serves every grid
        of G counts).
    output_gram : bool
        Whether to gather S_YY too.
    group : int
        Datasets processed at once (bounds the memory of the running sums).

    Returns
    -------
    RegressionGrams
        Arrays of shape (n_datasets, len(counts), ., .).
    """
    d_y, d_u = outputs.shape[-1], inputs.shape[-1]
    x = jnp.concatenate([outputs, inputs], axis=-1)
    n_datasets, length, dim = x.shape
    offsets, coordinates = _layout(d_y, d_u, horizon)
    d_z = d_y + horizon * d_u
    columns = offsets.size if output_gram else d_z
    row_offset, column_offset = offsets[:, None], offsets[None, :columns]
    row_coordinate, column_coordinate = coordinates[:, None], coordinates[None, :columns]
    forward = row_offset <= column_offset
    lag = np.abs(column_offset - row_offset)
    start = np.minimum(row_offset, column_offset)
    first = np.where(forward, row_coordinate, column_coordinate)
    second = np.where(forward, column_coordinate, row_coordinate)
    ends = counts[:, None, None] + start[None]

    def gather(x_group):
        sums = _lagged_sums(x_group, horizon)
        return sums[:, lag, ends, first, second] - sums[:, lag, start, first, second][:, None]

    n_groups = -(-n_datasets // group)
    if n_groups == 1:  # no loop over groups: a smaller program, the same sums
        grams = gather(x)
    else:
        padded = jnp.concatenate([x, jnp.zeros((n_groups * group - n_datasets, length, dim))])
        grams = jax.lax.map(gather, padded.reshape(n_groups, group, length, dim))
        grams = grams.reshape(n_groups * group, counts.size, offsets.size, columns)[:n_datasets]
    YY = grams[..., d_z:, d_z:] if output_gram else jnp.zeros((*grams.shape[:2], 0, 0))
    return RegressionGrams(
        zz=grams[..., :d_z, :d_z],
        Yz=grams[..., d_z:, :d_z],
        YY=YY,
        count=jnp.broadcast_to(counts.astype(float), grams.shape[:2]),
    )
