"""JAX's persistent compilation cache for long runs: compile each program once per machine.

At reduced and paper scale much of a figure's time is XLA compilation (one program per
horizon and shape, 0.2-5 s each on two cores). With the persistent cache a rerun, a resumed
run or another figure with the same shapes loads the compiled program from disk instead.
The cache is keyed by the program, the compile options, the backend and the JAX version, so
a changed computation is compiled afresh; it changes no number.

The directory is ``$MSBOOK_JAX_CACHE`` if set (``off`` disables the cache), else
``~/.cache/msbook/jax``.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax

__all__ = [
    "DEFAULT_DIRECTORY",
    "MIN_COMPILE_SECONDS",
    "cache_directory",
    "enable_compilation_cache",
]

DEFAULT_DIRECTORY = Path.home() / ".cache" / "msbook" / "jax"
"""The cache's directory where ``$MSBOOK_JAX_CACHE`` is not set."""
MIN_COMPILE_SECONDS = 0.2
"""Programs that compile faster than this are not worth a disk entry (JAX's default: 1 s)."""


def cache_directory() -> Path | None:
    """Where the cache lives (``None``: disabled by ``MSBOOK_JAX_CACHE=off``).

    Returns
    -------
    pathlib.Path or None
        ``$MSBOOK_JAX_CACHE`` if set, else :data:`DEFAULT_DIRECTORY`; None if it is ``off``.
    """
    setting = os.environ.get("MSBOOK_JAX_CACHE", "")
    if setting.lower() == "off":
        return None
    return Path(setting) if setting else DEFAULT_DIRECTORY


def enable_compilation_cache(directory: Path | None = None) -> Path | None:
    """Turn on JAX's persistent compilation cache in ``directory`` (default `cache_directory`).

    Call it before the first compilation of the process.

    Parameters
    ----------
    directory : pathlib.Path, optional
        Where to keep the cache (default: :func:`cache_directory`).

    Returns
    -------
    pathlib.Path or None
        The directory used, or None when the cache is disabled.
    """
    directory = cache_directory() if directory is None else Path(directory)
    if directory is None:
        return None
    directory.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    return directory
