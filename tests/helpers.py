"""Systems and checks shared by several test modules (``tests`` is on pytest's pythonpath)."""

import json
import os
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from msbook.models.systems import LinearSystem

COMMITTED_SUMMARIES = Path(__file__).resolve().parents[1] / "book" / "paper_scale"
"""The summaries of the committed ``msbook reproduce`` runs, one folder per scale."""


def committed_summary(scale: str, name: str) -> dict:
    """The committed summary ``name`` (e.g. "fig1") of the run at ``scale``."""
    return json.loads((COMMITTED_SUMMARIES / scale / f"{name}.json").read_text())


def smallest_gap(constants: dict[str, float]) -> float:
    """The smallest distance between two of the constants {"SS", "I", "MS"}: a Monte Carlo
    check within k SE of each tells them apart when 2 k SE is below it."""
    values = sorted(constants.values())
    return min(b - a for a, b in zip(values, values[1:], strict=False))


def forced_host_devices(count: int) -> dict[str, str]:
    """The environment for a subprocess with ``count`` CPU devices: JAX pinned to the CPU, so
    that a GPU jaxlib (whose device count is the GPUs') does not change what is counted, and
    ``XLA_FLAGS`` extended, so that the compile options of the run (``make test``'s) stay."""
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={count}"
    return {**os.environ, "XLA_FLAGS": flags.strip(), "JAX_PLATFORMS": "cpu"}


def vector_output_system() -> LinearSystem:
    """Three states, two noisy outputs, no inputs."""
    return LinearSystem(
        A=np.array([[0.8, 0.3, 0.0], [0.0, 0.6, 0.4], [0.1, 0.0, 0.5]]),
        B=np.zeros((3, 0)),
        Bw=np.eye(3),
        C=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
        Dv=0.5 * np.eye(2),
    )


def assert_loop_report(system, K, rho, cost):
    """A reported loop recomputed independently: rho(A + B K C) by numpy, and the average
    cost through scipy's discrete Lyapunov solver (not the kron solve of the package)."""
    closed = system.A + system.B @ K @ system.C
    assert rho == pytest.approx(np.max(np.abs(np.linalg.eigvals(closed))), rel=1e-10)
    if rho >= 1:
        assert cost is None  # an unstable loop has no finite average cost
        return
    drive = system.Bw @ system.Bw.T + system.B @ K @ system.Dv @ system.Dv.T @ K.T @ system.B.T
    covariance = scipy.linalg.solve_discrete_lyapunov(closed, drive)
    output = system.C @ covariance @ system.C.T + system.Dv @ system.Dv.T
    expected = np.trace((np.eye(system.output_dim) + K.T @ K) @ output)
    assert cost == pytest.approx(expected, rel=1e-9)
