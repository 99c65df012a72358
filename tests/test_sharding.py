"""Spreading datasets over JAX devices: padding, placement, and unchanged results."""

import json
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest
from helpers import forced_host_devices

from msbook.models.seeds import random_key
from msbook.models.simulation import dataset_keys
from msbook.run.sharding import DATASET_AXIS, device_count, shard_keys


def test_device_count_is_the_number_of_jax_devices():
    assert device_count() == len(jax.devices()) >= 1


def test_keys_are_padded_to_a_multiple_of_the_devices_by_repeating_the_last():
    """On whatever devices this process has (one CPU device here)."""
    keys = dataset_keys(random_key(0), 5)
    sharded, n_keys = shard_keys(keys)
    assert n_keys == 5
    padded = jax.random.key_data(sharded)
    assert padded.shape[0] % device_count() == 0 and padded.shape[0] >= 5
    assert padded.shape[0] - 5 < device_count()
    original = np.asarray(jax.random.key_data(keys))
    np.testing.assert_array_equal(np.asarray(padded)[:5], original)
    for row in np.asarray(padded)[5:]:
        np.testing.assert_array_equal(row, original[-1])


def test_one_device_leaves_the_keys_as_they_are():
    if device_count() != 1:
        pytest.skip("this process has several devices")
    keys = dataset_keys(random_key(1), 3)
    sharded, n_keys = shard_keys(keys)
    assert sharded is keys and n_keys == 3


_SEVERAL_DEVICES = textwrap.dedent(
    """
    import json
    import jax
    import numpy as np
    from msbook.run.sharding import DATASET_AXIS, device_count, shard_keys
    from msbook.models.simulation import dataset_keys, simulate_from_keys
    from msbook.models.systems import well_specified_system

    keys = dataset_keys(jax.random.key(0), 5)
    sharded, n_keys = shard_keys(keys)
    system = well_specified_system(0.5)
    spread = np.asarray(simulate_from_keys(system, sharded, 12).states)
    local = np.asarray(simulate_from_keys(system, keys, 12).states)
    data = np.asarray(jax.random.key_data(sharded))
    print(json.dumps({
        "devices": device_count(),
        "n_keys": n_keys,
        "padded": int(sharded.shape[0]),
        "spec": [str(axis) for axis in sharded.sharding.spec],
        "shards": sorted(int(s.data.shape[0]) for s in sharded.addressable_shards),
        "padding_is_last_key": bool(np.array_equal(data[5], data[4])),
        "same_keys": bool(np.array_equal(data[:5], np.asarray(jax.random.key_data(keys)))),
        "largest_difference": float(np.max(np.abs(spread[:5] - local))),
    }))
    """
)


def test_several_cpu_devices_split_the_padded_keys_and_change_no_result():
    """Three forced host devices, five datasets: six keys, two per device, and the simulation
    on the sharded keys equals the one on the plain keys."""
    environment = forced_host_devices(3)
    completed = subprocess.run(
        [sys.executable, "-c", _SEVERAL_DEVICES],
        env=environment,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    result = json.loads(completed.stdout.strip().splitlines()[-1])
    assert result["devices"] == 3
    assert result["n_keys"] == 5 and result["padded"] == 6
    assert result["spec"] == [DATASET_AXIS]
    assert result["shards"] == [2, 2, 2]
    assert result["padding_is_last_key"] and result["same_keys"]
    assert result["largest_difference"] <= 1e-12
