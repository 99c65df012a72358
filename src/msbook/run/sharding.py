"""Spreading a chunk of datasets over every JAX device.

Datasets are independent, so a chunk's per-dataset keys are placed with a
``NamedSharding`` over a one-axis mesh of all devices; every computation downstream
(simulation, Gram prefix sums, the fits, the scores) is batched over datasets, and XLA's
sharding propagation keeps each device on its own datasets. On one device this is a no-op;
on a machine with several GPUs the same code uses all of them.

On a CPU, ``msbook reproduce`` uses the cores through worker processes instead
(:func:`msbook.run.reproduce.default_workers`). Several host devices in one process
(``XLA_FLAGS=--xla_force_host_platform_device_count=2``) give the same numbers at small
scale (``tests/test_reproduce.py``), but with jaxlib 0.10.2 concurrent executions in one
process (two host devices, or two Python threads on one device) deadlocked at paper-scale
chunk sizes: every thread waiting for a buffer, no XLA worker busy (seen in gdb).
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = ["DATASET_AXIS", "device_count", "shard_keys"]

DATASET_AXIS = "datasets"
"""The name of the mesh axis over which the datasets are split."""


def device_count() -> int:
    """Number of JAX devices the work is spread over.

    Returns
    -------
    int
        ``jax.device_count()``.
    """
    return jax.device_count()


def shard_keys(keys: jax.Array) -> tuple[jax.Array, int]:
    """Place per-dataset keys across all devices, padding to a multiple of their number.

    Parameters
    ----------
    keys : jax.Array, shape (n,)
        One PRNG key per dataset.

    Returns
    -------
    sharded_keys : jax.Array
        The keys (the last one repeated as padding, whose results the caller drops) with the
        dataset axis split over devices.
    n : int
        The number of real datasets.
    """
    n_keys = keys.shape[0]
    devices = jax.devices()
    padding = -n_keys % len(devices)
    if padding:
        keys = jax.numpy.concatenate([keys, jax.numpy.repeat(keys[-1:], padding, axis=0)])
    if len(devices) == 1:
        return keys, n_keys
    mesh = Mesh(np.array(devices), (DATASET_AXIS,))
    return jax.device_put(keys, NamedSharding(mesh, PartitionSpec(DATASET_AXIS))), n_keys
