"""The results store of ``msbook reproduce``: one directory per figure, resumable by chunk.

DIR/FIGURE/config.json records the configuration (and its hash) the directory belongs to;
DIR/FIGURE/chunks/datasets_START_STOP.npz holds one chunk of datasets' arrays, written via
a temporary file of the writing process (``NAME.PID.partial``) and a rename (so a chunk is
complete or absent, and an interrupted run resumes at the first missing chunk), each stamped
with the configuration hash. DIR/FIGURE/.lock is held (``flock``) by the one run writing the
directory; the kernel releases it when that process ends, however it ends.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "CorruptFileError",
    "DirectoryBusyError",
    "LOCK_NAME",
    "RESULTS_VERSION",
    "ResultsMismatchError",
    "chunk_path",
    "claim_directory",
    "config_hash",
    "load_chunk",
    "lock_directory",
    "read_json",
    "remove_stale_temporaries",
    "save_atomically",
    "temporary_path",
    "write_text_atomically",
]

RESULTS_VERSION = "0.1.0"
"""The version of what the runs compute, part of every configuration hash. A change to the code
that changes a run's numbers raises it (and the committed summaries are rerun); a release of the
package, whose version is ``msbook.__version__``, leaves it and so every stored hash as it is."""

LOCK_NAME = ".lock"
"""The lock file of a figure's directory (it holds the pid of the run writing it)."""

_UNREADABLE = Exception
"""What reading a truncated or corrupt ``.npz`` may raise: zipfile's ``BadZipFile``, zlib's
``error``, ``EOFError``, ``OSError``, ``KeyError``, ``ValueError``, and, from bytes changed in
an array's header (which numpy parses as a Python literal), ``SyntaxError`` or tokenize's
``TokenError``; anything but an interruption (``KeyboardInterrupt``, ``SystemExit``)."""


class ResultsMismatchError(ValueError):
    """A results directory or chunk that belongs to another configuration."""


class CorruptFileError(ValueError):
    """A stored file that cannot be read: truncated, corrupt, or not msbook's."""


class DirectoryBusyError(ValueError):
    """A results directory that another running ``msbook reproduce`` is writing."""


def config_hash(config: dict[str, Any]) -> str:
    """SHA-256 (16 hex digits) of the canonical JSON of ``config`` and :data:`RESULTS_VERSION`.

    Parameters
    ----------
    config : dict
        A run's configuration, JSON-serialisable.

    Returns
    -------
    str
        The first 16 hex digits of the SHA-256.
    """
    text = json.dumps({**config, "msbook": RESULTS_VERSION}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def chunk_path(directory: Path, start: int, stop: int) -> Path:
    """Where the chunk of datasets start..stop-1 is stored.

    Parameters
    ----------
    directory : pathlib.Path
        The figure's ``chunks`` directory.
    start, stop : int
        The chunk's first dataset and the one after its last.

    Returns
    -------
    pathlib.Path
        ``directory/datasets_START_STOP.npz``, the numbers padded to six digits.
    """
    return directory / f"datasets_{start:06d}_{stop:06d}.npz"


def temporary_path(path: Path) -> Path:
    """The temporary file through which this process writes ``path``.

    Its name holds the pid, so that two processes writing one file never share a temporary.

    Parameters
    ----------
    path : pathlib.Path
        The file to be written.

    Returns
    -------
    pathlib.Path
        ``NAME.PID.partial`` beside ``path``.
    """
    return path.with_name(f"{path.name}.{os.getpid()}.partial")


def _replace_atomically(path: Path, write: Any) -> None:
    """Call ``write(handle)`` on this process's temporary file, then rename it to ``path``.

    The temporary file is removed if the write fails or is interrupted.
    """
    temporary = temporary_path(path)
    try:
        with open(temporary, "wb") as handle:
            write(handle)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def save_atomically(path: Path, arrays: dict[str, ArrayLike]) -> None:
    """Write ``path`` via a temporary file and a rename, so it is complete or absent.

    Parameters
    ----------
    path : pathlib.Path
        The ``.npz`` file to write.
    arrays : dict of str to array_like
        The arrays it holds, by name.
    """
    _replace_atomically(path, lambda handle: np.savez(handle, **cast(dict[str, Any], arrays)))


def write_text_atomically(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file and a rename (complete or absent).

    Parameters
    ----------
    path : pathlib.Path
        The file to write.
    text : str
        Its contents (written as UTF-8).
    """
    _replace_atomically(path, lambda handle: handle.write(text.encode()))


def remove_stale_temporaries(directory: Path) -> None:
    """Remove the temporary files in ``directory`` whose writing process has ended.

    A process killed while writing leaves its ``.partial`` file; a live one's is left alone.

    Parameters
    ----------
    directory : pathlib.Path
        The directory to clean.
    """
    for temporary in directory.glob("*.partial"):
        pid = temporary.suffixes[-2].lstrip(".") if len(temporary.suffixes) > 1 else ""
        if pid.isdigit() and _alive(int(pid)):
            continue
        temporary.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def load_chunk(path: Path, expected_hash: str) -> tuple[dict[str, np.ndarray], float]:
    """A stored chunk's arrays and compute seconds.

    Parameters
    ----------
    path : pathlib.Path
        The chunk's file (:func:`chunk_path`).
    expected_hash : str
        The :func:`config_hash` of the run reading it.

    Returns
    -------
    arrays : dict of str to numpy.ndarray
        The chunk's arrays, without its hash and seconds.
    seconds : float
        The seconds the chunk took to compute.

    Raises
    ------
    ResultsMismatchError
        If the chunk was written by another configuration.
    CorruptFileError
        If the chunk cannot be read (truncated or corrupt); it can be computed again.
    """
    try:
        with np.load(path) as stored:
            found = str(stored["config_hash"])
            arrays = {k: stored[k] for k in stored.files if k not in ("config_hash", "seconds")}
            seconds = float(stored["seconds"])
    except FileNotFoundError:
        raise
    except _UNREADABLE as error:
        reason = " ".join(f"{type(error).__name__}: {error}".split())
        raise CorruptFileError(f"{path} is unreadable ({reason})") from None
    if found != expected_hash:
        raise ResultsMismatchError(
            f"{path} was written by a different configuration ({found}, this run is "
            f"{expected_hash}); use another --out or delete it"
        )
    return arrays, seconds


@contextmanager
def lock_directory(directory: Path) -> Iterator[None]:
    """Hold ``directory``'s lock file while the block runs.

    An exclusive ``flock``, released when the block ends or the process ends (even by SIGKILL,
    so no lock is left stale); ``DirectoryBusyError``, naming the holder's pid, if another
    process holds it.

    Parameters
    ----------
    directory : pathlib.Path
        The figure's directory; its lock file is :data:`LOCK_NAME` in it.

    Yields
    ------
    None
        While the lock is held.
    """
    path = directory / LOCK_NAME
    descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(descriptor, 32, 0).decode(errors="replace").strip() or "unknown"
            raise DirectoryBusyError(
                f"another msbook reproduce is writing {directory} (pid {holder}); wait for it "
                "to finish or choose another --out"
            ) from None
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(descriptor)


def read_json(path: Path, recovery: str) -> Any:
    """The JSON in ``path`` (``CorruptFileError``, naming it and ``recovery``, if unreadable).

    Parameters
    ----------
    path : pathlib.Path
        The JSON file.
    recovery : str
        What to do if it is unreadable, for the error's message.

    Returns
    -------
    object
        The parsed JSON.
    """
    try:
        return json.loads(path.read_bytes())
    except ValueError as error:  # JSONDecodeError, UnicodeDecodeError
        reason = " ".join(f"{type(error).__name__}: {error}".split())
        raise CorruptFileError(f"{path} is not valid JSON ({reason}); {recovery}") from None


def claim_directory(directory: Path, config: dict[str, Any]) -> None:
    """Create ``directory`` for ``config`` or check that it already belongs to it.

    Parameters
    ----------
    directory : pathlib.Path
        The figure's results directory.
    config : dict
        The run's configuration; ``config.json`` records it with its :func:`config_hash`.

    Raises
    ------
    ResultsMismatchError
        If the directory belongs to another configuration.
    CorruptFileError
        If its ``config.json`` is unreadable.
    """
    expected_hash = config_hash(config)
    config_file = directory / "config.json"
    if config_file.exists():
        recovery = (
            "remove it (each stored chunk is checked against its own hash) or choose another --out"
        )
        existing = read_json(config_file, recovery)
        if not isinstance(existing, dict) or "config_hash" not in existing:
            raise CorruptFileError(f"{config_file} is not a configuration record; {recovery}")
        if existing["config_hash"] != expected_hash:
            other = existing.get("config")
            other = other if isinstance(other, dict) else {}
            raise ResultsMismatchError(
                f"{directory} holds results of a different configuration "
                f"({other.get('scale')}, seed {other.get('seed')}); use another --out or "
                "delete it"
            )
        return
    (directory / "chunks").mkdir(parents=True, exist_ok=True)
    record = {"config_hash": expected_hash, "config": config}
    write_text_atomically(config_file, json.dumps(record, indent=1))
