"""Seeds: where a chosen seed becomes random numbers, and the robustness run's seed shift.

Every seed that the chapters, the tests or msbook itself *choose* (a chapter's Monte Carlo
seed, a test's seed, a default such as the random starts of
:func:`msbook.theory.limits.population_limits`) passes through :func:`shifted_seed`. With the
environment variable ``MSBOOK_SEED_SHIFT`` unset (or 0) it is the identity; set to k, every
such seed becomes ``seed + SEED_SHIFT_STRIDE * k``, so that ``make robustness`` reruns every
chapter and Monte Carlo test on other data and every asserted claim must still hold.

A seed that a result *records* is not shifted: the seed of a ``msbook reproduce`` run is part
of its configuration and of its hash (``--seed`` changes it), so the committed summaries stay
the runs they say they are, and a check that recomputes one of them recomputes the same run.
"""

from __future__ import annotations

import os

import jax
import numpy as np

__all__ = [
    "SEED_SHIFT_STRIDE",
    "SEED_SHIFT_VARIABLE",
    "random_generator",
    "random_key",
    "seed_shift",
    "shifted_seed",
]

SEED_SHIFT_VARIABLE = "MSBOOK_SEED_SHIFT"
"""The environment variable that shifts every chosen seed (a non-negative integer k)."""
SEED_SHIFT_STRIDE = 1000
"""Shift k adds ``k * SEED_SHIFT_STRIDE`` to a seed: far from the small seeds that one chapter
uses side by side, so that a shift never makes two of its Monte Carlos share their data."""


def seed_shift() -> int:
    """The shift k read from ``MSBOOK_SEED_SHIFT`` (0 when unset or empty).

    Returns
    -------
    int
        k >= 0.

    Raises
    ------
    ValueError
        If the variable is not a non-negative integer.
    """
    text = os.environ.get(SEED_SHIFT_VARIABLE, "").strip()
    if not text:
        return 0
    try:
        shift = int(text)
    except ValueError:
        raise ValueError(f"{SEED_SHIFT_VARIABLE} must be an integer, got {text!r}") from None
    if shift < 0:
        raise ValueError(f"{SEED_SHIFT_VARIABLE} must be non-negative, got {shift}")
    return shift


def shifted_seed(seed: int) -> int:
    """The seed a chosen ``seed`` stands for: ``seed + SEED_SHIFT_STRIDE * k``.

    Parameters
    ----------
    seed : int
        The seed as written (in a chapter, a test or a default).

    Returns
    -------
    int
        ``seed`` itself unless ``MSBOOK_SEED_SHIFT`` is set.

    Examples
    --------
    >>> import msbook as ms
    >>> from msbook.models.seeds import SEED_SHIFT_STRIDE, seed_shift
    >>> ms.shifted_seed(7) == 7 + SEED_SHIFT_STRIDE * seed_shift()
    True
    """
    return int(seed) + SEED_SHIFT_STRIDE * seed_shift()


def random_key(seed: int) -> jax.Array:
    """A JAX key from a chosen seed: ``jax.random.key(shifted_seed(seed))``.

    Parameters
    ----------
    seed : int
        The seed as written.

    Returns
    -------
    jax.Array
        The key (a typed JAX PRNG key).

    Examples
    --------
    >>> import jax
    >>> import msbook as ms
    >>> key = ms.random_key(0)
    >>> jax.random.normal(key, (3,)).shape
    (3,)
    >>> same = jax.random.key(ms.shifted_seed(0))
    >>> bool(np.array_equal(jax.random.key_data(key), jax.random.key_data(same)))
    True
    """
    return jax.random.key(shifted_seed(seed))


def random_generator(seed: int) -> np.random.Generator:
    """A NumPy generator from a chosen seed: ``numpy.random.default_rng(shifted_seed(seed))``.

    Parameters
    ----------
    seed : int
        The seed as written.

    Returns
    -------
    numpy.random.Generator
        The generator.

    Examples
    --------
    >>> import msbook as ms
    >>> ms.random_generator(0).standard_normal(3).shape
    (3,)
    >>> bool(ms.random_generator(0).integers(100) == ms.random_generator(0).integers(100))
    True
    """
    return np.random.default_rng(shifted_seed(seed))
