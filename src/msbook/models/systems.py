"""Linear time-invariant systems of the paper, with the paper's standing assumptions checked.

The system (Section II, eq. (1)) is

    x_{t+1} = A x_t + B u_t + B_w w_t,    y_t = C x_t + D_v v_t,

with w_t ~ N(0, I), v_t ~ N(0, I) and random inputs u_t ~ N(0, I), all i.i.d., and x_0 = 0.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "LinearSystem",
    "SPECTRAL_RADIUS_MARGIN",
    "check_horizon",
    "example_system",
    "load_system",
    "minimum_length",
    "misspecified_controlled_system",
    "misspecified_system",
    "scalar_system",
    "spectral_radius",
    "system_from_dict",
    "well_specified_system",
]

SPECTRAL_RADIUS_MARGIN = 1e-9
"""A system counts as stable when rho(A) <= 1 - SPECTRAL_RADIUS_MARGIN."""


def spectral_radius(matrix: np.ndarray) -> float:
    """Largest eigenvalue modulus rho(M) of a square matrix.

    Parameters
    ----------
    matrix : array_like, shape (n, n)
        The square matrix M (an empty one has rho = 0).

    Returns
    -------
    float
        rho(M) = max_i abs(lambda_i(M)).

    Examples
    --------
    >>> import msbook as ms
    >>> round(ms.spectral_radius(np.array([[0.5, 1.0], [0.0, -0.8]])), 6)
    0.8
    """
    matrix = np.asarray(matrix, dtype=float)
    if matrix.size == 0:
        return 0.0
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def _as_matrix(name: str, value: Any, rows: int | None = None) -> np.ndarray:
    """Convert ``value`` to a finite 2-D float array, naming ``name`` in any error."""
    try:
        matrix = np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a numeric matrix (nested lists): {error}") from None
    if matrix.ndim == 1 and rows is not None and matrix.size in (0, rows):
        matrix = matrix.reshape(rows, -1)
    if matrix.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix, got an array of shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise ValueError(f"{name} has non-finite entries")
    return matrix


def _rank_of_krylov(A: np.ndarray, columns: np.ndarray) -> int:
    """Rank of [M, A M, ..., A^{n-1} M] for M = ``columns``."""
    blocks = [columns]
    for _ in range(A.shape[0] - 1):
        blocks.append(A @ blocks[-1])
    return int(np.linalg.matrix_rank(np.hstack(blocks)))


@dataclass(frozen=True, eq=False)
class LinearSystem:
    """A stable LTI system (A, B, B_w, C, D_v) satisfying the paper's assumptions.

    Parameters
    ----------
    A : array_like, shape (d_x, d_x)
        State transition matrix; must satisfy rho(A) < 1.
    B : array_like, shape (d_x, d_u)
        Input matrix; ``d_u = 0`` (shape (d_x, 0), or empty) means no inputs.
    Bw : array_like, shape (d_x, d_w)
        Process-noise matrix B_w, so the process noise has covariance B_w B_w^T.
    C : array_like, shape (d_y, d_x)
        Observation matrix; (A, C) must be observable.
    Dv : array_like, shape (d_y, d_v)
        Sensor-noise matrix D_v.

    Raises
    ------
    ValueError
        Naming the offending argument, if a shape is wrong, an entry is not finite,
        rho(A) >= 1, (A, C) is not observable or (A, [B, B_w]) is not controllable.

    Examples
    --------
    A scalar system x_{t+1} = 0.5 x_t + u_t + w_t, observed exactly:

    >>> import msbook as ms
    >>> system = ms.LinearSystem(A=[[0.5]], B=[[1.0]], Bw=[[1.0]], C=[[1.0]], Dv=[[0.0]])
    >>> system.state_dim, system.input_dim, system.output_dim
    (1, 1, 1)
    >>> system.is_well_specified
    True

    An unstable A is refused, naming the matrix:

    >>> ms.LinearSystem(A=[[1.5]], B=[], Bw=[[1.0]], C=[[1.0]], Dv=[[0.0]])
    Traceback (most recent call last):
    ...
    ValueError: A must be stable (rho(A) < 1), got rho(A) = 1.5
    """

    A: np.ndarray
    B: np.ndarray
    Bw: np.ndarray
    C: np.ndarray
    Dv: np.ndarray

    def __post_init__(self) -> None:
        A = _as_matrix("A", self.A)
        if A.shape[0] != A.shape[1] or A.shape[0] == 0:
            raise ValueError(f"A must be a non-empty square matrix, got shape {A.shape}")
        d_x = A.shape[0]
        B = _as_matrix("B", [] if self.B is None else self.B, rows=d_x)
        if B.size == 0:
            B = np.zeros((d_x, 0))
        Bw = _as_matrix("Bw", self.Bw, rows=d_x)
        C = _as_matrix("C", self.C)
        Dv = _as_matrix("Dv", self.Dv, rows=C.shape[0] if C.ndim == 2 else None)
        for name, matrix in (("B", B), ("Bw", Bw)):
            if matrix.shape[0] != d_x:
                raise ValueError(f"{name} must have d_x = {d_x} rows, got shape {matrix.shape}")
        if Bw.shape[1] == 0:
            raise ValueError("Bw must have at least one column (the process noise)")
        if C.shape[1] != d_x or C.shape[0] == 0:
            raise ValueError(f"C must have shape (d_y, {d_x}) with d_y >= 1, got {C.shape}")
        if Dv.shape[0] != C.shape[0]:
            raise ValueError(f"Dv must have d_y = {C.shape[0]} rows, got shape {Dv.shape}")
        rho = spectral_radius(A)
        if rho > 1 - SPECTRAL_RADIUS_MARGIN:
            raise ValueError(f"A must be stable (rho(A) < 1), got rho(A) = {rho:.6g}")
        if _rank_of_krylov(A.T, C.T) < d_x:
            raise ValueError("C: the pair (A, C) is not observable")
        if _rank_of_krylov(A, np.hstack([B, Bw])) < d_x:
            raise ValueError("B, Bw: the pair (A, [B, B_w]) is not controllable")
        for name, matrix in (("A", A), ("B", B), ("Bw", Bw), ("C", C), ("Dv", Dv)):
            matrix.setflags(write=False)
            object.__setattr__(self, name, matrix)

    @property
    def state_dim(self) -> int:
        """d_x, the state dimension."""
        return self.A.shape[0]

    @property
    def input_dim(self) -> int:
        """d_u, the input dimension (0 for an autonomous system)."""
        return self.B.shape[1]

    @property
    def noise_dim(self) -> int:
        """d_w, the number of process-noise channels."""
        return self.Bw.shape[1]

    @property
    def output_dim(self) -> int:
        """d_y, the observation dimension."""
        return self.C.shape[0]

    @property
    def sensor_noise_dim(self) -> int:
        """d_v, the number of sensor-noise channels."""
        return self.Dv.shape[1]

    @property
    def is_well_specified(self) -> bool:
        """True when the state is observed exactly (C = I, D_v = 0), Section III."""
        return (
            self.C.shape == self.A.shape
            and np.array_equal(self.C, np.eye(self.state_dim))
            and not np.any(self.Dv)
        )

    @property
    def spectral_radius(self) -> float:
        """rho(A)."""
        return spectral_radius(self.A)

    def to_dict(self) -> dict[str, list]:
        """The matrices as nested lists, the format that :func:`load_system` reads."""
        return {name: getattr(self, name).tolist() for name in ("A", "B", "Bw", "C", "Dv")}


def check_horizon(horizon: object) -> int:
    """H as an ``int``; ``ValueError`` unless it is a Python or NumPy integer (not a bool) >= 1.

    The one validation of a horizon in the package (the explorers first turn a slider's
    integral float into an int).

    Parameters
    ----------
    horizon : object
        The horizon H to check.

    Returns
    -------
    int
        H.

    Raises
    ------
    ValueError
        If ``horizon`` is not an integer >= 1 (a bool or an integral float is not one).
    """
    if (
        not isinstance(horizon, (int, np.integer))
        or isinstance(horizon, (bool, np.bool_))
        or horizon < 1
    ):
        raise ValueError(f"H must be an integer >= 1, got {horizon!r}")
    return int(horizon)


def well_specified_system(a: float) -> LinearSystem:
    """The fully observed system of Section III-C, eq. (numerical ex. well specified).

    A = [[a, 1], [0, 0.75]], B = [0, 1]^T, B_w = I, C = I, D_v = 0.

    Parameters
    ----------
    a : float
        The entry a of A; the system is stable for -1 < a < 1.

    Returns
    -------
    LinearSystem
        The system with d_x = d_y = 2 and d_u = 1.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.well_specified_system(0.5)
    >>> system.A.tolist(), system.B.tolist()
    ([[0.5, 1.0], [0.0, 0.75]], [[0.0], [1.0]])
    >>> system.is_well_specified
    True
    """
    return LinearSystem(
        A=np.array([[a, 1.0], [0.0, 0.75]]),
        B=np.array([[0.0], [1.0]]),
        Bw=np.eye(2),
        C=np.eye(2),
        Dv=np.zeros((2, 2)),
    )


def scalar_system(a: float) -> LinearSystem:
    """The scalar system without inputs of Section III-B: x_{t+1} = a x_t + w_t, y_t = x_t.

    Parameters
    ----------
    a : float
        The coefficient a = A; the system is stable for -1 < a < 1.

    Returns
    -------
    LinearSystem
        The system with d_x = d_y = 1 and d_u = 0.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.scalar_system(0.5)
    >>> system.A.tolist(), system.input_dim, system.is_well_specified
    ([[0.5]], 0, True)
    """
    return LinearSystem(
        A=np.array([[a]]),
        B=np.zeros((1, 0)),
        Bw=np.array([[1.0]]),
        C=np.array([[1.0]]),
        Dv=np.array([[0.0]]),
    )


def misspecified_system(
    a: float, sensor_noise: float = 1.0, hidden_noise: float = 1.0
) -> LinearSystem:
    """The partially observed system of Section IV-B: same A, B = 0, C = [1, 0], D_v = 1.

    With ``sensor_noise`` and ``hidden_noise``, D_v = sensor_noise and B_w = diag(1,
    hidden_noise): how much of x_1 the measurement hides, and how much noise drives the
    unmeasured state x_2 (it must be > 0 for the pair (A, B_w) to stay controllable). Both
    small: y_t is nearly the Markov state x_1. The defaults are the paper's system.

    Parameters
    ----------
    a : float
        The entry a of A; the system is stable for -1 < a < 1.
    sensor_noise : float
        D_v, the sensor-noise standard deviation.
    hidden_noise : float
        The second diagonal entry of B_w, > 0.

    Returns
    -------
    LinearSystem
        The system with d_x = 2, d_y = 1 and d_u = 0.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.misspecified_system(0.5)
    >>> system.C.tolist(), system.Dv.tolist(), system.is_well_specified
    ([[1.0, 0.0]], [[1.0]], False)
    >>> ms.misspecified_system(0.5, sensor_noise=0.1, hidden_noise=0.2).Bw.tolist()
    [[1.0, 0.0], [0.0, 0.2]]
    """
    return LinearSystem(
        A=np.array([[a, 1.0], [0.0, 0.75]]),
        B=np.zeros((2, 0)),
        Bw=np.diag([1.0, float(hidden_noise)]),
        C=np.array([[1.0, 0.0]]),
        Dv=np.array([[float(sensor_noise)]]),
    )


def misspecified_controlled_system(a: float) -> LinearSystem:
    """The partially observed system of Section V-B: Section IV-B's system with B = [0, 1]^T.

    The paper's misspecified system has B = 0, which cannot be controlled; the control chapter
    gives it the input of the well-specified system. Note C B = 0: u_t does not reach y_{t+1}.

    Parameters
    ----------
    a : float
        The entry a of A; the system is stable for -1 < a < 1.

    Returns
    -------
    LinearSystem
        The system with d_x = 2, d_y = 1 and d_u = 1.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.misspecified_controlled_system(0.5)
    >>> system.B.tolist(), (system.C @ system.B).tolist()
    ([[0.0], [1.0]], [[0.0]])
    """
    return LinearSystem(
        A=np.array([[a, 1.0], [0.0, 0.75]]),
        B=np.array([[0.0], [1.0]]),
        Bw=np.eye(2),
        C=np.array([[1.0, 0.0]]),
        Dv=np.ones((1, 1)),
    )


def example_system() -> LinearSystem:
    """The Example of Section IV: A = [[0.9, 1], [0, 0.9]], B_w = I, C = [1, 0], D_v = 1.

    Returns
    -------
    LinearSystem
        The system with d_x = 2, d_y = 1 and d_u = 0.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.example_system()
    >>> system.A.tolist(), round(system.spectral_radius, 6)
    ([[0.9, 1.0], [0.0, 0.9]], 0.9)
    """
    return LinearSystem(
        A=np.array([[0.9, 1.0], [0.0, 0.9]]),
        B=np.zeros((2, 0)),
        Bw=np.eye(2),
        C=np.array([[1.0, 0.0]]),
        Dv=np.ones((1, 1)),
    )


def system_from_dict(data: dict[str, Any]) -> LinearSystem:
    """Build a system from ``{"A", "B", "Bw", "C", "Dv"}`` nested lists.

    ``B`` may be absent, null or empty (no inputs). ``Bw`` defaults to I, ``C`` to I and
    ``Dv`` to 0 (the well-specified case).

    Parameters
    ----------
    data : dict
        The matrices A (required), B, Bw, C and Dv as nested lists (the format of
        :meth:`LinearSystem.to_dict`).

    Returns
    -------
    LinearSystem
        The system.

    Raises
    ------
    ValueError
        Naming the key, if ``data`` is not a dict, has an unknown key or no A, or if the
        matrices do not make a :class:`LinearSystem`.
    """
    if not isinstance(data, dict):
        raise ValueError("system: expected a JSON object with keys A, B, Bw, C, Dv")
    unknown = set(data) - {"A", "B", "Bw", "C", "Dv"}
    if unknown:
        raise ValueError(f"system: unknown keys {sorted(unknown)}; expected A, B, Bw, C, Dv")
    if "A" not in data:
        raise ValueError("A: missing from the system description")
    A = _as_matrix("A", data["A"])
    d_x = A.shape[0]
    C = data.get("C", np.eye(d_x))
    d_y = np.shape(C)[0] if np.ndim(C) == 2 else d_x
    B = data.get("B")
    return LinearSystem(
        A=A,
        B=B if B is not None else np.zeros((d_x, 0)),
        Bw=data.get("Bw", np.eye(d_x)),
        C=C,
        Dv=data.get("Dv", np.zeros((d_y, d_y))),
    )


def load_system(path: str | Path) -> LinearSystem:
    """Read a system from a JSON file (see :func:`system_from_dict`).

    Parameters
    ----------
    path : str or pathlib.Path
        The JSON file, an object with the keys of :func:`system_from_dict`.

    Returns
    -------
    LinearSystem
        The system.

    Raises
    ------
    ValueError
        If the file cannot be read, is not valid JSON or does not describe a system.
    """
    try:
        text = Path(path).read_text()
    except OSError as error:
        raise ValueError(f"system file {str(path)!r} cannot be read: {error.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"system file {str(path)!r} is not valid JSON: {error}") from None
    return system_from_dict(data)


def minimum_length(system: LinearSystem, horizon: int) -> int:
    """Smallest N at which every estimator is defined: N - H >= d_y + H d_u samples + 1.

    Parameters
    ----------
    system : LinearSystem
        The system of eq. (1) (only d_y and d_u are read).
    horizon : int
        H.

    Returns
    -------
    int
        d_y + H d_u + H + 1.
    """
    return system.output_dim + horizon * system.input_dim + horizon + 1
