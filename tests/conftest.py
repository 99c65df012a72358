import numpy as np
import pytest

import msbook  # noqa: F401  (enables float64 in JAX)
from msbook.systems import LinearSystem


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
