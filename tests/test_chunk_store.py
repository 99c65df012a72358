"""msbook.run.chunk_store: atomic, hash-stamped, resumable chunks of reproduce's results."""

import json

import numpy as np
import pytest

from msbook.run.chunk_store import (
    ResultsMismatchError,
    chunk_path,
    claim_directory,
    config_hash,
    load_chunk,
    save_atomically,
)


def test_config_hash_depends_on_the_configuration_only():
    assert config_hash({"a": 1, "b": [1, 2]}) == config_hash({"b": [1, 2], "a": 1})
    assert config_hash({"a": 1}) != config_hash({"a": 2})
    assert len(config_hash({})) == 16


def test_a_saved_chunk_loads_back_and_leaves_no_partial_file(tmp_path):
    path = chunk_path(tmp_path, 0, 5)
    assert path.name == "datasets_000000_000005.npz"
    arrays = {"x": np.arange(5.0), "ok": np.ones(5, bool)}
    save_atomically(path, {**arrays, "config_hash": np.asarray("abc"), "seconds": 1.5})
    loaded, seconds = load_chunk(path, "abc")
    assert seconds == 1.5 and set(loaded) == {"x", "ok"}
    np.testing.assert_array_equal(loaded["x"], arrays["x"])
    assert not list(tmp_path.glob("*.partial"))
    with pytest.raises(ResultsMismatchError, match="different configuration"):
        load_chunk(path, "other")


def test_a_directory_belongs_to_one_configuration(tmp_path):
    directory = tmp_path / "fig1"
    claim_directory(directory, {"seed": 0, "scale": "reduced"})
    assert (directory / "chunks").is_dir()
    record = json.loads((directory / "config.json").read_text())
    assert record["config_hash"] == config_hash({"seed": 0, "scale": "reduced"})
    claim_directory(directory, {"seed": 0, "scale": "reduced"})  # the same run: fine
    with pytest.raises(ResultsMismatchError, match="seed 0"):
        claim_directory(directory, {"seed": 1, "scale": "reduced"})


def test_a_write_that_dies_halfway_leaves_no_chunk_under_the_final_name(
    tmp_path, monkeypatch, savez_dies_halfway
):
    """For a non-atomic writer (np.savez straight to the final name): the process dies in the
    middle of np.savez, and the half-written file must not be found where a resume reads."""
    import msbook.run.chunk_store as chunk_store

    monkeypatch.setattr(chunk_store.np, "savez", savez_dies_halfway)
    path = chunk_path(tmp_path, 0, 5)
    with pytest.raises(KeyboardInterrupt):
        save_atomically(path, {"x": np.arange(1000.0), "config_hash": np.asarray("abc")})
    assert not path.exists()
    assert list(tmp_path.glob("*.npz")) == []
