import os

import numpy as np
import pytest
from hypothesis import settings

import msbook  # noqa: F401  (enables float64 in JAX)
from msbook.systems import LinearSystem

# Hypothesis draws the same examples on every run and machine ("derandomize"), so a failure
# is reproducible on any machine; HYPOTHESIS_PROFILE=explore draws new examples each run.
settings.register_profile("fixed", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fixed"))

# `msbook reproduce` turns on JAX's persistent compilation cache (in ~/.cache by default); the
# tests that run it in-process leave the user's cache alone (tests/test_compilation_cache.py
# checks the cache itself, in a subprocess).
os.environ.setdefault("MSBOOK_JAX_CACHE", "off")


@pytest.fixture
def rich_system() -> LinearSystem:
    """Two inputs, three noise channels and B_w != I: exercises every block of the formulas."""
    return LinearSystem(
        A=np.array([[0.6, 0.4, 0.0], [-0.2, 0.5, 0.3], [0.0, 0.1, 0.4]]),
        B=np.array([[1.0, 0.0], [0.5, 0.3], [0.0, 1.0]]),
        Bw=np.array([[0.7, 0.0, 0.2], [0.1, 0.5, 0.0], [0.0, 0.3, 0.6]]),
        C=np.eye(3),
        Dv=np.zeros((3, 3)),
    )
