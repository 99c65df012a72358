"""Batched simulation of the system in JAX (float64, explicit PRNG keys).

A dataset is one training rollout {(y_t, u_t)}_{t=1}^N of eq. (1) with x_0 = 0 (as in the
paper) or x_0 drawn from the stationary distribution, and inputs u_t ~ N(0, I).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from msbook.models.compile_options import streaming_jit
from msbook.models.moments import stationary_state_covariance
from msbook.models.systems import LinearSystem

__all__ = [
    "Trajectories",
    "dataset_keys",
    "simulate",
    "simulate_from_keys",
    "standard_normals",
]


class Trajectories(NamedTuple):
    """A batch of rollouts, each of length N (times t = 1..N).

    Each parameter is a field of the same name.

    Parameters
    ----------
    states : jax.Array, shape (n_datasets, N, d_x)
        x_1, ..., x_N.
    inputs : jax.Array, shape (n_datasets, N, d_u)
        u_1, ..., u_N.
    outputs : jax.Array, shape (n_datasets, N, d_y)
        y_t = C x_t + D_v v_t.
    """

    states: jax.Array
    inputs: jax.Array
    outputs: jax.Array


def simulate(
    system: LinearSystem,
    key: jax.Array,
    n_datasets: int,
    length: int,
    stationary_start: bool = False,
) -> Trajectories:
    """Simulate ``n_datasets`` independent rollouts of length N = ``length``.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1).
    key : jax.Array
        A JAX PRNG key (``jax.random.key(seed)``); the same key gives the same arrays.
        Dataset i uses ``jax.random.split(key, n_datasets)[i]``, so any slice of datasets can
        be regenerated on its own (see :func:`simulate_from_keys`).
    n_datasets : int
        Number of independent datasets.
    length : int
        N, the number of recorded times t = 1..N.
    stationary_start : bool
        If False (the paper's choice) x_0 = 0; if True x_0 ~ N(0, Sigma_x), so every x_t is
        stationary.

    Returns
    -------
    Trajectories
        x_t, u_t and y_t, each of shape (n_datasets, N, .).

    Raises
    ------
    ValueError
        If ``n_datasets`` or ``length`` is below 1.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.scalar_system(0.5)
    >>> data = ms.simulate(system, ms.random_key(0), 2, 50)
    >>> data.states.shape, data.inputs.shape, data.outputs.shape
    ((2, 50, 1), (2, 50, 0), (2, 50, 1))
    >>> bool(np.array_equal(data.outputs, data.states))  # C = 1, D_v = 0
    True
    >>> bool(np.array_equal(ms.simulate(system, ms.random_key(0), 2, 50).outputs, data.outputs))
    True
    """
    if n_datasets < 1:
        raise ValueError(f"n_datasets must be >= 1, got {n_datasets}")
    return simulate_from_keys(system, dataset_keys(key, n_datasets), length, stationary_start)


def dataset_keys(key: jax.Array, n_datasets: int) -> jax.Array:
    """The per-dataset keys that :func:`simulate` uses: ``jax.random.split(key, n)``.

    Parameters
    ----------
    key : jax.Array
        A JAX PRNG key.
    n_datasets : int
        Number of independent datasets.

    Returns
    -------
    jax.Array
        One key per dataset, along the first axis.

    Examples
    --------
    >>> import msbook as ms
    >>> system, key = ms.scalar_system(0.5), ms.random_key(0)
    >>> keys = ms.dataset_keys(key, 2)
    >>> keys.shape
    (2,)

    Dataset i of ``simulate(system, key, 2, N)`` is the rollout of ``keys[i]``:

    >>> data = ms.models.simulation.simulate_from_keys(system, keys, 50)
    >>> bool(np.array_equal(data.outputs, ms.simulate(system, key, 2, 50).outputs))
    True
    """
    return jax.random.split(key, n_datasets)


def simulate_from_keys(
    system: LinearSystem, keys: jax.Array, length: int, stationary_start: bool = False
) -> Trajectories:
    """Simulate one rollout of length N per key in ``keys`` (shape (n_datasets,)).

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1).
    keys : jax.Array, shape (n_datasets,)
        One JAX PRNG key per dataset (:func:`dataset_keys`).
    length : int
        N, the number of recorded times t = 1..N.
    stationary_start : bool
        If False x_0 = 0; if True x_0 ~ N(0, Sigma_x).

    Returns
    -------
    Trajectories
        x_t, u_t and y_t, each of shape (n_datasets, N, .).

    Raises
    ------
    ValueError
        If ``length`` is below 1.
    """
    if length < 1:
        raise ValueError(f"length must be >= 1, got {length}")
    if stationary_start:
        initial_factor = jnp.asarray(np.linalg.cholesky(stationary_state_covariance(system)))
    else:
        initial_factor = jnp.zeros((system.state_dim, system.state_dim))
    matrices = tuple(jnp.asarray(getattr(system, name)) for name in ("A", "B", "Bw", "C", "Dv"))
    return _simulate_batch(*matrices, initial_factor, keys, length)


def _simulation_bytes(A, B, Bw, C, Dv, initial_factor, keys, length) -> float:
    """Bytes of a batch's x_t, u_t and y_t (its draws and rollouts are of that size)."""
    return 8.0 * keys.shape[0] * (length + 1) * (A.shape[0] + B.shape[1] + C.shape[0])


@streaming_jit(_simulation_bytes, static_argnames="length")
def _simulate_batch(A, B, Bw, C, Dv, initial_factor, keys, length) -> Trajectories:
    simulate_one = lambda key: _simulate_one(A, B, Bw, C, Dv, initial_factor, key, length)  # noqa: E731
    return jax.vmap(simulate_one)(keys)


def standard_normals(keys: jax.Array, shapes: Sequence[tuple[int, ...]]) -> list[jax.Array]:
    """``jax.random.normal(keys[i], shapes[i])`` for every i, from one generator call.

    JAX's threefry draws (``jax_threefry_partitionable``, its default) number their entries by
    flat index, so the first prod(shape) entries of a longer 1-D draw from the same key are
    the draw of that shape, bit for bit (``tests/test_simulation.py``). One vmapped draw of
    the longest length then serves every array: XLA compiles the generator once, not once per
    array, which is most of a simulation's compile time.

    Parameters
    ----------
    keys : jax.Array, shape (n,)
        One PRNG key per array.
    shapes : sequence of tuple of int
        The n shapes.

    Returns
    -------
    list of jax.Array
        N(0, 1) arrays of the given shapes, one per key.
    """
    sizes = [math.prod(shape) for shape in shapes]
    longest = max(sizes)
    flat = jax.vmap(lambda k: jax.random.normal(k, (longest,)))(keys)
    pieces = zip(flat, sizes, shapes, strict=True)
    return [draw[:size].reshape(shape) for draw, size, shape in pieces]


def _simulate_one(A, B, Bw, C, Dv, initial_factor, key, length) -> Trajectories:
    """One rollout: x_{t+1} = A x_t + B u_t + B_w w_t for t = 0..N-1, recorded for t = 1..N."""
    # x_0's draw, then u_0..u_N, w_0..w_{N-1}, v_1..v_N: each from its own key
    shapes = [(A.shape[0],), (length + 1, B.shape[1]), (length, Bw.shape[1]), (length, Dv.shape[1])]
    initial, inputs, process_noise, sensor_noise = standard_normals(
        jax.random.split(key, 4), shapes
    )
    x0 = initial_factor @ initial
    drive = inputs[:-1] @ B.T + process_noise @ Bw.T

    def step(state: jax.Array, forcing: jax.Array) -> tuple[jax.Array, jax.Array]:
        next_state = A @ state + forcing
        return next_state, next_state

    _, states = jax.lax.scan(step, x0, drive)
    outputs = states @ C.T + sensor_noise @ Dv.T
    return Trajectories(states=states, inputs=inputs[1:], outputs=outputs)
