"""A model of eq. (1) from a recorded series: subspace identification with a stated order rule.

The user holds a series {y_t, u_t}, not a system. :func:`identify` fits, for each candidate
order n, the innovations form

    x̂_{t+1} = A x̂_t + B u_t + K e_t,    y_t = C x̂_t + e_t,    e_t ~ N(0, Sigma_e) i.i.d.,

by N4SID (the ``nfoursid`` package), and keeps the order with the smallest Bayesian
information criterion of its one-step prediction errors,

    BIC(n) = T log det Sigmâ_e(n) + k(n) log T,    k(n) = n (2 d_y + d_u) + d_y (d_y + 1) / 2,

(T samples; k counts the free parameters of an order-n innovations model up to a change of
state basis). The data are centred by their own means, and the inputs scaled to unit variance,
since eq. (1) draws u_t ~ N(0, I).

The innovations form has one noise e_t in both equations; eq. (1) has independent process and
sensor noises. :meth:`InnovationsModel.to_system` maps it in by carrying the innovation in the
state, z_t = [x̂_t; e_t]:

    z_{t+1} = [[A, K], [0, 0]] z_t + [B; 0] u_t + [0; Sigma_e^{1/2}] w_t,    y_t = [C, I] z_t,

with D_v = 0, and keeps the observable part (a state that y never reveals changes no
prediction). The mapped system has the output spectrum of the model, so every population
quantity of the book (B(X), v_X) is the model's.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from msbook.models.kalman import symmetric_sqrt
from msbook.models.systems import SPECTRAL_RADIUS_MARGIN, LinearSystem, spectral_radius

__all__ = [
    "CRITERION",
    "Identification",
    "InnovationsModel",
    "identify",
    "observable_basis",
    "parameter_count",
    "prediction_errors",
]

CRITERION = "BIC"
"""The order rule of :func:`identify` (see the module docstring)."""


@dataclass(frozen=True, eq=False)
class InnovationsModel:
    """x̂_{t+1} = A x̂_t + B u_t + K e_t, y_t = C x̂_t + e_t, e_t ~ N(0, Sigma_e) i.i.d.

    Each parameter is an attribute of the same name.

    Parameters
    ----------
    A : numpy.ndarray, shape (n, n)
        The state transition matrix.
    B : numpy.ndarray, shape (n, d_u)
        The input matrix.
    C : numpy.ndarray, shape (d_y, n)
        The observation matrix.
    K : numpy.ndarray, shape (n, d_y)
        The Kalman gain.
    innovation_covariance : numpy.ndarray, shape (d_y, d_y)
        Sigma_e.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K: np.ndarray
    innovation_covariance: np.ndarray

    @property
    def order(self) -> int:
        """n, the state dimension."""
        return self.A.shape[0]

    def to_system(self) -> LinearSystem:
        """The model as a system of eq. (1), with independent noises (module docstring).

        Raises
        ------
        ValueError
            If A or the predictor's A - K C is not stable.
        """
        for name, matrix in (("A", self.A), ("A - K C", self.A - self.K @ self.C)):
            rho = spectral_radius(matrix)
            if rho > 1 - SPECTRAL_RADIUS_MARGIN:
                raise ValueError(f"the identified model is unstable: rho({name}) = {rho:.4g}")
        n, d_y, d_u = self.order, self.C.shape[0], self.B.shape[1]
        A = np.block([[self.A, self.K], [np.zeros((d_y, n)), np.zeros((d_y, d_y))]])
        B = np.vstack([self.B, np.zeros((d_y, d_u))])
        Bw = np.vstack([np.zeros((n, d_y)), symmetric_sqrt(self.innovation_covariance)])
        C = np.hstack([self.C, np.eye(d_y)])
        basis = observable_basis(A, C)
        A, B, Bw, C = basis.T @ A @ basis, basis.T @ B, basis.T @ Bw, C @ basis
        if C.shape[0] == C.shape[1]:
            # y_t is the whole state: in the coordinates x = y the system is well specified
            A, B, Bw = C @ A @ np.linalg.inv(C), C @ B, C @ Bw
            C = np.eye(d_y)
        return LinearSystem(A=A, B=B, Bw=Bw, C=C, Dv=np.zeros((d_y, d_y)))

    def to_dict(self) -> dict[str, list]:
        """The matrices as nested lists (JSON)."""
        return {
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "K": self.K.tolist(),
            "innovation_covariance": self.innovation_covariance.tolist(),
        }


def observable_basis(A: np.ndarray, C: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    """Orthonormal columns spanning the complement of the unobservable subspace of (A, C).

    The unobservable subspace (the kernel of [C; C A; ...; C A^{n-1}]) is A-invariant, so with
    these columns T, (T^T A T, T^T B, C T) is the observable part of the system.

    Parameters
    ----------
    A : numpy.ndarray, shape (n, n)
        The state transition matrix.
    C : numpy.ndarray, shape (d_y, n)
        The observation matrix.
    rtol : float
        Singular values of the observability matrix below ``rtol`` times the largest count as
        zero.

    Returns
    -------
    numpy.ndarray, shape (n, r)
        T, with r the rank of the observability matrix.
    """
    blocks = [C]
    for _ in range(A.shape[0] - 1):
        blocks.append(blocks[-1] @ A)
    _, singular, right = np.linalg.svd(np.vstack(blocks))
    rank = int(np.sum(singular > rtol * singular[0]))
    return right[:rank].T


@dataclass(frozen=True, eq=False)
class Identification:
    """What :func:`identify` found.

    Each parameter is an attribute of the same name.

    Parameters
    ----------
    model : InnovationsModel
        The model at the chosen order, in the units of the centred outputs and the scaled
        inputs.
    order : int
        The chosen n.
    criterion : dict of int to float
        BIC(n) for every order tried (None where the fit at that order is unstable).
    candidates : dict of int to InnovationsModel
        The model at every order tried (None where unstable).
    output_mean, input_mean, input_scale : numpy.ndarray
        The centring of y and u, and the standard deviations that scale u to unit variance.
    samples : int
        T, the series length.
    explained : numpy.ndarray, shape (d_y,)
        1 - var(e_t) / var(y_t) of the one-step predictor, per output.
    """

    model: InnovationsModel
    order: int
    criterion: dict[int, float | None]
    candidates: dict[int, InnovationsModel | None]
    output_mean: np.ndarray
    input_mean: np.ndarray
    input_scale: np.ndarray
    samples: int
    explained: np.ndarray

    def report(self) -> dict:
        """JSON-ready: the order, the rule, the criterion per order, eq. (1) form and the fit."""
        return {
            "order": self.order,
            "criterion": CRITERION,
            "criterion_by_order": {str(n): value for n, value in self.criterion.items()},
            "samples": self.samples,
            "innovations_form": self.model.to_dict(),
            "system": self.model.to_system().to_dict(),
            "one_step_explained_variance": self.explained.tolist(),
            "output_mean": self.output_mean.tolist(),
            "input_mean": self.input_mean.tolist(),
            "input_scale": self.input_scale.tolist(),
        }


def prediction_errors(model: InnovationsModel, outputs: np.ndarray, inputs: np.ndarray):
    """e_t = y_t - C x̂_t of the model's one-step predictor from x̂_1 = 0, shape (T, d_y).

    x̂_{t+1} = (A - K C) x̂_t + B u_t + K y_t, run as the recursion itself (its state has the
    model's order n; a transfer-function filter of the same map is ill-conditioned at larger n
    and needs scipy.signal, slow to import).

    Parameters
    ----------
    model : InnovationsModel
        The model whose one-step predictor runs.
    outputs : numpy.ndarray, shape (T, d_y)
        y_1, ..., y_T.
    inputs : numpy.ndarray, shape (T, d_u)
        u_1, ..., u_T (d_u may be 0).

    Returns
    -------
    numpy.ndarray, shape (T, d_y)
        e_1, ..., e_T.
    """
    closed = model.A - model.K @ model.C
    drives = np.hstack([inputs, outputs]) @ np.hstack([model.B, model.K]).T  # B u_t + K y_t
    return outputs - _filtered_states(closed, drives) @ model.C.T


_FILTER_BLOCK = 64
"""Rows per block of :func:`_filtered_states`."""


def _filtered_states(closed: np.ndarray, drives: np.ndarray) -> np.ndarray:
    """x̂_t of x̂_{t+1} = F x̂_t + d_t from x̂_0 = 0, shape (T, n), in blocks of b rows.

    Within a block starting at s, x̂_{s+j} = F^j x̂_s + sum_{i<j} F^{j-1-i} d_{s+i} (one
    product with the block-Toeplitz kernel of F's powers, for every block at once); only the
    block starts recur, T / b steps.
    """
    rows, order = drives.shape
    block = _FILTER_BLOCK
    blocks = -(-rows // block)
    padded = np.zeros((blocks * block, order))
    padded[:rows] = drives
    powers = np.empty((block + 1, order, order))
    powers[0] = np.eye(order)
    for k in range(1, block + 1):
        powers[k] = closed @ powers[k - 1]
    lag = np.arange(block)[:, None] - np.arange(block)[None, :] - 1  # j - 1 - i
    kernel = np.where((lag >= 0)[..., None, None], powers[np.maximum(lag, 0)], 0.0)
    kernel = kernel.transpose(0, 2, 1, 3).reshape(block * order, block * order)  # (j a), (i b)
    stacked = padded.reshape(blocks, block * order)  # one row per block: (i b)
    within = (stacked @ kernel.T).reshape(blocks, block, order)
    # the drives' part of the next block's start: sum_i F^{b-1-i} d_{s+i}
    tail = powers[block - 1 :: -1][:block].transpose(0, 2, 1).reshape(block * order, order)
    ends = stacked @ tail
    starts = np.zeros((blocks, order))
    for k in range(1, blocks):
        starts[k] = powers[block] @ starts[k - 1] + ends[k - 1]
    from_starts = starts @ powers[:block].transpose(2, 0, 1).reshape(order, block * order)
    states = from_starts.reshape(blocks, block, order) + within
    return states.reshape(blocks * block, order)[:rows]


def parameter_count(order: int, output_dim: int, input_dim: int) -> int:
    """k(n) = n (2 d_y + d_u) + d_y (d_y + 1) / 2, the free parameters of an order-n model.

    Parameters
    ----------
    order : int
        n.
    output_dim : int
        d_y.
    input_dim : int
        d_u.

    Returns
    -------
    int
        k(n).
    """
    return order * (2 * output_dim + input_dim) + output_dim * (output_dim + 1) // 2


def _block_hankel(series: np.ndarray, block_rows: int) -> np.ndarray:
    """The block Hankel matrix of ``nfoursid.utils.Utils.block_hankel_matrix``, by strides.

    Column j stacks the rows j, ..., j + i - 1 of ``series`` (i = ``block_rows``); the entries
    are copies of the series, so the matrix equals ``nfoursid``'s bit for bit.
    """
    windows = np.lib.stride_tricks.sliding_window_view(series, block_rows, axis=0)
    return np.ascontiguousarray(windows.transpose(0, 2, 1).reshape(windows.shape[0], -1).T)


def _thin_n4sid(frame, output_columns: list[str], input_columns: list[str], block_rows: int):
    """``nfoursid``'s N4SID with the same numbers, factored once for every order.

    ``nfoursid`` builds its block Hankel matrices row by row in Python, once for the QR step and
    again for each order, and factors the (i d_y) x T observability estimate at each order with
    NumPy's full SVD, whose T x T right factor costs seconds at T = 5,000. This subclass builds
    the Hankel matrices once, by strides, and keeps one thin SVD, of which each order takes its
    leading n singular triples.
    """
    from nfoursid.nfoursid import NFourSID
    from nfoursid.utils import Decomposition, Utils

    class ThinNFourSID(NFourSID):
        def subspace_identification(self) -> None:
            # nfoursid's PO-MOESP step (its lines, with the Hankel matrices of `_hankels`)
            i = self.num_block_rows
            u_hankel, y_hankel = self._hankels()
            u_past, u_future = u_hankel[:, :-i], u_hankel[:, i:]
            y_past, y_future = y_hankel[:, :-i], y_hankel[:, i:]
            u_instrumental_y = np.concatenate([u_future, u_past, y_past, y_future])
            r = np.asarray(np.linalg.qr(u_instrumental_y.T, mode="r")).T  # R alone: no Q formed
            y_rows, u_rows = self.y_dim * i, self.u_dim * i
            self.R32 = r[-y_rows:, u_rows:-y_rows]
            self.R22 = r[u_rows:-y_rows, u_rows:-y_rows]
            self.R32_decomposition = Utils.eigenvalue_decomposition(self.R32)

        def _hankels(self) -> tuple[np.ndarray, np.ndarray]:
            if not hasattr(self, "_hankel_pair"):
                self._hankel_pair = (
                    _block_hankel(self.u_array, self.num_block_rows),
                    _block_hankel(self.y_array, self.num_block_rows),
                )
            return self._hankel_pair

        def _get_observability_matrix_decomposition(self) -> Decomposition:
            if not hasattr(self, "_observability_svd"):
                observability = (
                    self.R32 @ np.linalg.pinv(self.R22) @ np.concatenate(self._hankels())
                )
                left, singular, right = np.linalg.svd(observability, full_matrices=False)
                self._observability_svd = Decomposition(left, np.diag(singular), right)
            return Utils.reduce_decomposition(self._observability_svd, self.x_dim)

    return ThinNFourSID(
        frame,
        output_columns=output_columns,
        input_columns=input_columns,
        num_block_rows=block_rows,
    )


def _subspace_models(
    outputs: np.ndarray, inputs: np.ndarray, orders: list[int], block_rows: int
) -> dict[int, InnovationsModel | None]:
    """N4SID (``nfoursid``) at each order n, as innovations models without feedthrough.

    Eq. (1) has no direct term (u_t reaches y only through x_{t+1}), so the fitted D is
    dropped; the Kalman gain and Sigma_e solve the filter Riccati equation of the estimated
    noise covariances (with their cross term). None at an order whose Riccati equation has no
    stabilising solution.
    """
    import pandas as pd

    d_y, d_u = outputs.shape[1], inputs.shape[1]
    output_names = [f"y{i}" for i in range(d_y)]
    input_names = [f"u{i}" for i in range(d_u)]
    frame = pd.DataFrame(np.hstack([outputs, inputs]), columns=output_names + input_names)
    n4sid = _thin_n4sid(frame, output_names, input_names, block_rows)
    n4sid.subspace_identification()
    models: dict[int, InnovationsModel | None] = {}
    for order in orders:
        fitted, covariance = n4sid.system_identification(rank=order)
        sensor, cross = covariance[:d_y, :d_y], covariance[d_y:, :d_y]
        A, B, C = fitted.a, fitted.b.reshape(order, d_u), fitted.c
        try:
            error = scipy.linalg.solve_discrete_are(
                A.T, C.T, covariance[d_y:, d_y:], sensor, s=cross
            )
        except (np.linalg.LinAlgError, ValueError):
            models[order] = None
            continue
        innovation = C @ error @ C.T + sensor
        gain = (A @ error @ C.T + cross) @ np.linalg.inv(innovation)
        models[order] = InnovationsModel(A, B, C, gain, (innovation + innovation.T) / 2)
    return models


def _scored(model: InnovationsModel | None, outputs, inputs, settle: int):
    """The model with Sigma_e from its one-step errors, its BIC and the errors.

    (None, None, None) for a missing or unstable model.
    """
    if model is None:
        return None, None, None
    stable = max(spectral_radius(model.A), spectral_radius(model.A - model.K @ model.C))
    if not np.isfinite(stable) or stable > 1 - SPECTRAL_RADIUS_MARGIN:
        return None, None, None
    errors = prediction_errors(model, outputs, inputs)
    samples, d_y = outputs.shape
    settled = errors[settle:]  # the predictor's start-up transient is left out
    covariance = settled.T @ settled / settled.shape[0]
    sign, log_det = np.linalg.slogdet(covariance)
    if sign <= 0:
        return None, None, None
    count = parameter_count(model.order, d_y, inputs.shape[1])
    model = InnovationsModel(model.A, model.B, model.C, model.K, covariance)
    return model, float(samples * log_det + count * math.log(samples)), errors


def _as_columns(name: str, values, rows: int | None = None) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim == 1:
        array = array[:, None]
    if array.ndim != 2:
        raise ValueError(f"{name} must be a (T, d) array, got shape {array.shape}")
    if rows is not None and array.shape[0] != rows:
        raise ValueError(f"{name} must have T = {rows} rows, got {array.shape[0]}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} has missing or non-finite values")
    return array


def identify(
    outputs,
    inputs=None,
    order: int | None = None,
    max_order: int = 6,
    block_rows: int | None = None,
) -> Identification:
    """Identify a model of eq. (1) from one series, choosing its order by BIC.

    Parameters
    ----------
    outputs : array_like, shape (T,) or (T, d_y)
        y_1, ..., y_T.
    inputs : array_like, shape (T,) or (T, d_u), optional
        u_1, ..., u_T (none by default).
    order : int, optional
        Fit this n only; by default every n = 1..``max_order`` and keep the smallest BIC.
    max_order : int
        The largest order tried.
    block_rows : int, optional
        The block rows of N4SID's Hankel matrices (default max(n_max + 1, 2n_max / d_y)).

    Returns
    -------
    Identification
        The model at the chosen order, BIC at every order tried, the model at each of them
        (``candidates``) and the centring and scaling of the data.

    Raises
    ------
    ValueError
        On non-finite values, a constant column, too few samples for the orders, or when no
        order gives a stable model.
    """
    outputs = _as_columns("outputs", outputs)
    samples, d_y = outputs.shape
    inputs = (
        np.zeros((samples, 0)) if inputs is None else _as_columns("inputs", inputs, rows=samples)
    )
    orders = [int(order)] if order is not None else list(range(1, int(max_order) + 1))
    if min(orders) < 1:
        raise ValueError(f"the order must be >= 1, got {min(orders)}")
    largest = max(orders)
    if block_rows is None:
        block_rows = max(largest + 1, math.ceil(2 * largest / d_y))
    # the Hankel matrices of N4SID need more columns than their 2 i (d_y + d_u) rows
    needed = 4 * block_rows * (d_y + inputs.shape[1]) + 2 * block_rows
    if samples < needed:
        raise ValueError(f"the series has {samples} rows; order {largest} needs at least {needed}")
    for name, values in (("output", outputs), ("input", inputs)):
        constant = np.flatnonzero(np.std(values, axis=0) == 0)
        if constant.size:
            raise ValueError(f"{name} column {int(constant[0])} is constant")
    output_mean, input_mean = outputs.mean(axis=0), inputs.mean(axis=0)
    input_scale = inputs.std(axis=0)
    centred = outputs - output_mean
    scaled = (inputs - input_mean) / input_scale
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        models = _subspace_models(centred, scaled, orders, block_rows)
    settle = min(samples // 10, 10 * block_rows)
    fits = {n: _scored(models[n], centred, scaled, settle) for n in orders}
    criterion = {n: fit[1] for n, fit in fits.items()}
    usable = [n for n in orders if criterion[n] is not None]
    if not usable:
        raise ValueError("no order gives a stable identified model")
    chosen = min(usable, key=lambda n: criterion[n])
    model, _, errors = fits[chosen]
    explained = 1 - np.var(errors, axis=0) / np.var(centred, axis=0)
    return Identification(
        model=model,
        order=chosen,
        criterion=criterion,
        candidates={n: fit[0] for n, fit in fits.items()},
        output_mean=output_mean,
        input_mean=input_mean,
        input_scale=input_scale,
        samples=samples,
        explained=explained,
    )
