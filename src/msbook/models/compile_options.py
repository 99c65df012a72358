"""XLA compile options of the programs that stream over the data.

Most of msbook's XLA programs do little work per call: a rollout, a closed form, a few
Levenberg-Marquardt fits. A few work through every sample of every dataset, or through every
fit of a batch: the simulations (:mod:`msbook.models.simulation`, and the Koopman system's in
:mod:`msbook.models.koopman`), the Gram sums (:mod:`msbook.models.grams`) and the I fits
(:mod:`msbook.fit.estimators`). Their run time grows with the data, and at scale (a Monte
Carlo chunk) LLVM's optimisations, XLA's *backend optimisation level*, speed them up
several-fold. The other programs, and the streaming ones on a few datasets, run nearly as
fast without those optimisations, and compile in about half the time.

So a streaming program's calls at scale (``AT_SCALE_BYTES`` of data) can be given a backend
optimisation level of their own: ``MSBOOK_STREAMING_XLA_LEVEL`` (an integer from 0 to 3, read
at the first such call) sets it, whatever ``XLA_FLAGS`` sets for the other programs and calls.
Unset, every program compiles with XLA's own options. ``make test``, which compiles far more
programs than it runs long, compiles everything at level 0 except the calls at scale, which
it compiles at level 1.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Sequence
from typing import Any

import jax

__all__ = [
    "AT_SCALE_BYTES",
    "LEVEL_VARIABLE",
    "STREAMING_PROGRAMS",
    "StreamingProgram",
    "streaming_compiler_options",
    "streaming_jit",
]

LEVEL_VARIABLE = "MSBOOK_STREAMING_XLA_LEVEL"
"""The environment variable that sets the streaming programs' backend optimisation level."""
_LEVELS = range(4)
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
    if level not in _LEVELS:
        raise ValueError(f"{LEVEL_VARIABLE} must be an integer from 0 to 3, got {setting!r}")
    return {"xla_backend_optimization_level": level}


AT_SCALE_BYTES = 2e6
"""A streaming program's call whose data (its ``data_bytes``) reaches this many bytes compiles
with :func:`streaming_compiler_options`; a smaller one with the other programs' options. The
size is a compromise between the cases it separates: a test's few datasets (well under it)
lose little run time without LLVM's optimisations and much compile time with them, while the
nonlinear system's I fits at H = 25 (about 5 MB) lose about as much per call without them as
they save in compiling, and a Monte Carlo (a chunk's simulation, Grams and fits, well above
it) repeats its calls chunk after chunk."""


class StreamingProgram:
    """A function jitted twice: for its calls at scale and for the others.

    Calls with at least ``AT_SCALE_BYTES`` of data compile with
    :func:`streaming_compiler_options`, the others with ``XLA_FLAGS`` alone. ``data_bytes``
    takes a call's arguments and returns the bytes of data the call works through (from
    shapes only). The options are read at the first call at scale (so a bad setting is
    reported there, as a ``ValueError``, not at import); without them both kinds of call
    share one ``jax.jit``.

    Parameters
    ----------
    function : callable
        The program to jit.
    static_argnames : str or sequence of str
        As for ``jax.jit``.
    data_bytes : callable
        The bytes of data a call works through, from the call's arguments (their shapes).
    """

    def __init__(
        self,
        function: Callable[..., Any],
        static_argnames: str | Sequence[str],
        data_bytes: Callable[..., float],
    ):
        functools.update_wrapper(self, function)
        self.function = function
        self.data_bytes = data_bytes
        self._small: Any = jax.jit(function, static_argnames=static_argnames)
        self._static_argnames = static_argnames
        self._at_scale: Any = None

    def at_scale(self) -> Any:
        """The ``jax.jit`` for calls at scale (made on first use)."""
        if self._at_scale is None:
            options = streaming_compiler_options()
            self._at_scale = (
                self._small
                if options is None
                else jax.jit(
                    self.function, static_argnames=self._static_argnames, compiler_options=options
                )
            )
        return self._at_scale

    def program_for(self, *args: Any, **kwargs: Any) -> Any:
        """The ``jax.jit`` that a call with these arguments runs."""
        if self.data_bytes(*args, **kwargs) >= AT_SCALE_BYTES:
            return self.at_scale()
        return self._small

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """Run the function, compiled with the options of its scale."""
        return self.program_for(*args, **kwargs)(*args, **kwargs)

    def clear_cache(self) -> None:
        """Drop the compiled programs, as ``jax.jit``'s ``clear_cache`` does."""
        self._small.clear_cache()
        if self._at_scale is not None:
            self._at_scale.clear_cache()


def streaming_jit(
    data_bytes: Callable[..., float], static_argnames: str | Sequence[str] = ()
) -> Callable[[Callable[..., Any]], StreamingProgram]:
    """``jax.jit`` for a program that streams over the data, with its compile options.

    Parameters
    ----------
    data_bytes : callable
        The bytes of data a call works through, from the call's arguments (their shapes).
    static_argnames : str or sequence of str
        As for ``jax.jit``.

    Returns
    -------
    callable
        A decorator: the function as a :class:`StreamingProgram`, listed in
        ``STREAMING_PROGRAMS``.
    """

    def decorate(function: Callable[..., Any]) -> StreamingProgram:
        program = StreamingProgram(function, static_argnames, data_bytes)
        STREAMING_PROGRAMS[f"{function.__module__}.{function.__qualname__}"] = program
        return program

    return decorate
