import os

import numpy as np
import pytest
from hypothesis import settings

import msbook  # noqa: F401  (enables float64 in JAX)
from msbook.models.seeds import random_generator
from msbook.models.systems import LinearSystem

# Hypothesis draws the same examples on every run and machine ("derandomize"), so a failure
# is reproducible on any machine; HYPOTHESIS_PROFILE=explore draws new examples each run.
settings.register_profile("fixed", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fixed"))

# `msbook reproduce` turns on JAX's persistent compilation cache (in ~/.cache by default); the
# tests that run it in-process leave the user's cache alone (tests/test_compilation_cache.py
# checks the cache itself, in a subprocess).
os.environ.setdefault("MSBOOK_JAX_CACHE", "off")

LONGEST_FIRST = (
    "test_reproduce.py",
    "test_montecarlo.py",
    "test_estimators.py",
    "test_levenberg_marquardt.py",
    "test_finite_n_checks.py",
    "test_figures.py",
    "test_intermediate_objective.py",
    "test_control_checks.py",
    "test_control.py",
    "test_koopman.py",
    "test_limits.py",
    "test_asymptotics.py",
    "test_identification.py",
)
"""The package-test files that take longest, longest first (the per-test seconds that
``tools/compile_profile.py`` writes, summed by file). They run first, the other files after them
in their usual order: `make test`'s two workers each take a whole file (pytest-xdist's
``--dist loadfile``, with ``--no-loadscope-reorder`` to keep this order), so the short files
fill in at the end and the two workers finish together, instead of one of them running a long
file alone."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Put the files of ``LONGEST_FIRST`` first, in its order (a stable sort: the other files,
    and the tests within a file, keep their order)."""
    rank = {name: index for index, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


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


def random_rollout_problem(seed: int, horizon: int, d_y: int, d_u: int, n: int = 1):
    """Targets T near a rolled-out model and positive definite weights S, batch of ``n``.

    The shared random instance of the I objective tr((G(G_y, G_u) - T) S (G(G_y, G_u) - T)^T)
    for the optimiser's and the objective's tests; returns (T, S, G_y, G_u).
    """
    import jax.numpy as jnp

    from msbook.models.rollout import rollout_predictor_numpy

    rng = random_generator(seed)
    G_y = 0.5 * rng.standard_normal((n, d_y, d_y)) / np.sqrt(d_y)
    G_u = rng.standard_normal((n, d_y, d_u))
    target = np.stack(
        [rollout_predictor_numpy(G_y[i], G_u[i], horizon) for i in range(n)]
    ) + 0.05 * rng.standard_normal((n, horizon * d_y, d_y + horizon * d_u))
    root = rng.standard_normal((n, d_y + horizon * d_u, d_y + horizon * d_u))
    second_moment = root @ np.swapaxes(root, -1, -2) / (d_y + horizon * d_u)
    return jnp.asarray(target), jnp.asarray(second_moment), G_y, G_u


@pytest.fixture
def rollout_problem():
    """:func:`random_rollout_problem`, for tests that build random I objectives."""
    return random_rollout_problem


@pytest.fixture
def savez_dies_halfway():
    """An ``np.savez`` that writes, cuts the file to half its bytes and raises
    KeyboardInterrupt: a process killed while writing (monkeypatch it in for ``np.savez``)."""
    real_savez = np.savez

    def dies_halfway(handle, **arrays):
        real_savez(handle, **arrays)
        handle.truncate(handle.tell() // 2)
        raise KeyboardInterrupt

    return dies_halfway
