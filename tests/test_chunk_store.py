"""msbook.run.chunk_store: atomic, hash-stamped, resumable chunks of reproduce's results."""

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from msbook.run.chunk_store import (
    CorruptFileError,
    DirectoryBusyError,
    ResultsMismatchError,
    chunk_path,
    claim_directory,
    config_hash,
    load_chunk,
    lock_directory,
    remove_stale_temporaries,
    save_atomically,
    temporary_path,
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
    assert list(tmp_path.glob("*.partial")) == []  # nor a temporary file


def _stored_chunk(directory):
    path = chunk_path(directory, 0, 5)
    save_atomically(path, {"x": np.arange(500.0), "config_hash": np.asarray("abc"), "seconds": 1})
    return path


@pytest.mark.parametrize(
    "damage",
    [
        lambda data: data[: len(data) // 2],  # a truncated write
        lambda data: data[:100] + bytes(200) + data[300:],  # bytes overwritten in the middle
        lambda data: b"",
        lambda data: b"not a zip file",
    ],
    ids=["truncated", "overwritten", "empty", "garbage"],
)
def test_an_unreadable_chunk_is_named_not_a_traceback(tmp_path, damage):
    path = _stored_chunk(tmp_path)
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(CorruptFileError, match=f"{path} is unreadable") as caught:
        load_chunk(path, "abc")
    assert "\n" not in str(caught.value)


def test_a_chunk_without_its_stamp_is_unreadable(tmp_path):
    path = chunk_path(tmp_path, 0, 5)
    save_atomically(path, {"x": np.arange(5.0)})
    with pytest.raises(CorruptFileError, match="unreadable"):
        load_chunk(path, "abc")


@pytest.mark.parametrize("text", ["{", "", "[1, 2]", '{"config": {}}', "\xff\xfe"])
def test_an_unreadable_config_record_is_named_with_the_way_out(tmp_path, text):
    directory = tmp_path / "fig1"
    directory.mkdir()
    (directory / "config.json").write_bytes(text.encode("latin-1"))
    with pytest.raises(CorruptFileError, match="config.json") as caught:
        claim_directory(directory, {"seed": 0})
    message = str(caught.value)
    assert str(directory / "config.json") in message and "remove it" in message


def test_each_process_writes_its_own_temporary_file(tmp_path):
    path = chunk_path(tmp_path, 0, 5)
    assert temporary_path(path).name == f"{path.name}.{os.getpid()}.partial"


def test_stale_temporaries_of_ended_processes_are_removed(tmp_path):
    ended = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    stale = tmp_path / f"datasets_000000_000005.npz.{int(ended.stdout)}.partial"
    old_style = tmp_path / "datasets_000000_000005.npz.partial"
    live = temporary_path(chunk_path(tmp_path, 5, 10))
    for path in (stale, old_style, live):
        path.write_bytes(b"half")
    remove_stale_temporaries(tmp_path)
    assert sorted(tmp_path.iterdir()) == [live]


def test_one_process_at_a_time_holds_a_directory(tmp_path):
    with lock_directory(tmp_path):
        with pytest.raises(DirectoryBusyError, match=f"writing {tmp_path} \\(pid {os.getpid()}\\)"):
            with lock_directory(tmp_path):
                pass
    with lock_directory(tmp_path):  # released at the end of the block
        pass


HOLD_THE_LOCK = """
import sys, time
from pathlib import Path
from msbook.run.chunk_store import lock_directory
with lock_directory(Path(sys.argv[1])):
    print("locked", flush=True)
    time.sleep(60)
"""


def test_the_lock_of_a_killed_process_is_not_left_stale(tmp_path):
    """SIGKILL leaves no chance to clean up: the kernel releases the flock."""
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD_THE_LOCK, str(tmp_path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline() == "locked\n"
        with pytest.raises(DirectoryBusyError, match=f"pid {holder.pid}"):
            with lock_directory(tmp_path):
                pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    with lock_directory(tmp_path):
        pass
