"""The results store of ``msbook reproduce``: one directory per figure, resumable by chunk.

DIR/FIGURE/config.json records the configuration (and its hash) the directory belongs to;
DIR/FIGURE/chunks/datasets_START_STOP.npz holds one chunk of datasets' arrays, written via
a temporary file and a rename (so a chunk is complete or absent, and an interrupted run
resumes at the first missing chunk), each stamped with the configuration hash.
"""

from __future__ import annotations

import hashlib
import json
import os
from importlib.metadata import version
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike


class ResultsMismatchError(ValueError):
    """A results directory or chunk that belongs to another configuration."""


def config_hash(config: dict[str, Any]) -> str:
    """SHA-256 (16 hex digits) of the canonical JSON of ``config`` and msbook's version.

    Parameters
    ----------
    config : dict
        A run's configuration, JSON-serialisable.

    Returns
    -------
    str
        The first 16 hex digits of the SHA-256.
    """
    text = json.dumps({**config, "msbook": version("msbook")}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def chunk_path(directory: Path, start: int, stop: int) -> Path:
    """Where the chunk of datasets start..stop-1 is stored."""
    return directory / f"datasets_{start:06d}_{stop:06d}.npz"


def save_atomically(path: Path, arrays: dict[str, ArrayLike]) -> None:
    """Write ``path`` via a temporary file and a rename, so it is complete or absent."""
    temporary = path.with_name(path.name + ".partial")
    with open(temporary, "wb") as handle:
        np.savez(handle, **cast(dict[str, Any], arrays))
    os.replace(temporary, path)


def load_chunk(path: Path, expected_hash: str) -> tuple[dict[str, np.ndarray], float]:
    """A stored chunk's arrays and compute seconds (``ResultsMismatchError``: another run's)."""
    with np.load(path) as stored:
        found = str(stored["config_hash"])
        if found != expected_hash:
            raise ResultsMismatchError(
                f"{path} was written by a different configuration ({found}, this run is "
                f"{expected_hash}); use another --out or delete it"
            )
        arrays = {k: stored[k] for k in stored.files if k not in ("config_hash", "seconds")}
        return arrays, float(stored["seconds"])


def claim_directory(directory: Path, config: dict[str, Any]) -> None:
    """Create ``directory`` for ``config`` or check that it already belongs to it."""
    expected_hash = config_hash(config)
    config_file = directory / "config.json"
    if config_file.exists():
        existing = json.loads(config_file.read_text())
        if existing.get("config_hash") != expected_hash:
            raise ResultsMismatchError(
                f"{directory} holds results of a different configuration "
                f"({existing.get('config', {}).get('scale')}, seed "
                f"{existing.get('config', {}).get('seed')}); use another --out or delete it"
            )
        return
    (directory / "chunks").mkdir(parents=True, exist_ok=True)
    record = {"config_hash": expected_hash, "config": config}
    config_file.write_text(json.dumps(record, indent=1))
