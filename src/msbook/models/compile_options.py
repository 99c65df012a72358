"""XLA compile options of the programs that stream over the data.

Most of msbook's XLA programs do little work per call: a rollout, a closed form, the
Levenberg-Marquardt fits of a few datasets. A few stream over every sample of every dataset:
the simulation of datasets (:mod:`msbook.models.simulation`, and the Koopman system's in
:mod:`msbook.theory.koopman`) and the Gram sums (:mod:`msbook.models.grams`); and the I fits
of a Monte Carlo chunk work through thousands of fits
(:func:`msbook.fit.estimators.runs_at_scale`). Their run time grows with the data, and LLVM's
optimisations (XLA's *backend optimisation level*) speed them up several-fold. The other
programs run nearly as fast without those optimisations, and compile in about half the time.

So the streaming programs can be given a backend optimisation level of their own:
``MSBOOK_STREAMING_XLA_LEVEL`` (an integer from 0 to 3, read at a streaming program's first
call) sets it for them, whatever ``XLA_FLAGS`` sets for the other programs. Unset, every program
compiles with XLA's own options. ``make test``, which compiles far more programs than it runs
long, compiles the other programs at level 0 and the streaming ones at level 1.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Sequence
from typing import Any

import jax

LEVEL_VARIABLE = "MSBOOK_STREAMING_XLA_LEVEL"
"""The environment variable that sets the streaming programs' backend optimisation level."""
LEVELS = range(4)
"""XLA's backend optimisation levels (LLVM's -O0 to -O3)."""

STREAMING_PROGRAMS: dict[str, StreamingProgram] = {}
"""Every program made by :func:`streaming_jit`, by its module-qualified name."""


def streaming_compiler_options(setting: str | None = None) -> dict[str, int] | None:
    """The ``compiler_options`` of ``jax.jit`` for the streaming programs.

    Parameters
    ----------
    setting : str, optional
        The level, as text (default: ``$MSBOOK_STREAMING_XLA_LEVEL``; unset or empty: none).

    Returns
    -------
    dict or None
        ``{"xla_backend_optimization_level": level}``, or ``None`` (XLA's own options).

    Raises
    ------
    ValueError
        If the setting is not an integer from 0 to 3.
    """
    setting = os.environ.get(LEVEL_VARIABLE, "") if setting is None else setting
    if not setting.strip():
        return None
    try:
        level = int(setting)
    except ValueError:
        level = -1
    if level not in LEVELS:
        raise ValueError(f"{LEVEL_VARIABLE} must be an integer from 0 to 3, got {setting!r}")
    return {"xla_backend_optimization_level": level}


class StreamingProgram:
    """A function jitted as a streaming program: with :func:`streaming_compiler_options`.

    The options are read at the program's first call (so a bad setting is reported there,
    as a ``ValueError``, not at import); calls go to the one ``jax.jit`` made then.
    """

    def __init__(self, function: Callable[..., Any], static_argnames: str | Sequence[str]):
        functools.update_wrapper(self, function)
        self.function = function
        self.static_argnames = static_argnames
        self._jitted: Any = None

    def jitted(self) -> Any:
        """The ``jax.jit`` of the function with the streaming options (made on first use)."""
        if self._jitted is None:
            self._jitted = jax.jit(
                self.function,
                static_argnames=self.static_argnames,
                compiler_options=streaming_compiler_options(),
            )
        return self._jitted

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """Run the jitted function."""
        return self.jitted()(*args, **kwargs)

    def clear_cache(self) -> None:
        """Drop the compiled programs, as ``jax.jit``'s ``clear_cache`` does."""
        if self._jitted is not None:
            self._jitted.clear_cache()


def streaming_jit(
    static_argnames: str | Sequence[str] = (),
) -> Callable[[Callable[..., Any]], StreamingProgram]:
    """``jax.jit`` for a program that streams over the data, with its compile options.

    Parameters
    ----------
    static_argnames : str or sequence of str
        As for ``jax.jit``.

    Returns
    -------
    callable
        A decorator: the function as a :class:`StreamingProgram`, listed in
        ``STREAMING_PROGRAMS``.
    """

    def decorate(function: Callable[..., Any]) -> StreamingProgram:
        program = StreamingProgram(function, static_argnames)
        STREAMING_PROGRAMS[f"{function.__module__}.{function.__qualname__}"] = program
        return program

    return decorate
