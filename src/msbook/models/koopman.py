"""The nonlinear system of Section VI, its finite Koopman lifting, its moments, its simulation.

The state x_t = [p_t, q_t] evolves from x_0 = 0 as, eq. (nonlinear),

    p_{t+1} = mu p_t + w^p_t,    q_{t+1} = lambda (q_t - p_t^2) + w^q_t,

with w^p_t, w^q_t i.i.d. N(0, s_w). The observables x̃_t = [p_t, q_t, p_t^2, 1] evolve
linearly up to noise, eq. (koopman): x̃_{t+1} = A(w_t) x̃_t with the random matrix

    A(w) = [[mu,      0,   0,        w^p  ],
            [0,       lam, -lam,     w^q  ],
            [2 mu w^p, 0,   mu^2,    (w^p)^2],
            [0,       0,   0,        1    ]],

and the observations are y_t = C x̃_t + v_t, v_t ~ N(0, s_v I), eq. (koopman observations).

Because w_t is independent of x̃_t, A(w_t) = Ā + (A(w_t) - Ā) with Ā = E A(w) gives
x̃_{t+1} = Ā x̃_t + e_t, where e_t = [w^p, w^q, 2 mu p_t w^p + (w^p)^2 - s_w, 0] has
E[e_t | x̃_t] = 0 but a variance that grows with p_t^2: the lifted system is linear with
heteroscedastic, non-Gaussian noise. Its exact stationary moments follow from the same
independence: M = E[x̃ x̃^T] solves M = E[A(w) M A(w)^T] (a 16-dimensional linear system) and
E[x̃_{t+k} x̃_t^T] = Ā^k M. These give the stationary Gram matrices, so
:func:`msbook.models.moments.population_grams` serves this system too (the exact population
loss of any linear H-step predictor: the Monte Carlo of Fig. 6 needs no evaluation rollouts).
The population limits of SS, I and MS on it are :mod:`msbook.theory.koopman`.

The paper writes N(0, sigma_w) and N(0, sigma_v I). Whether sigma is a variance or a standard
deviation is the ``noise_parameter`` of :class:`KoopmanSystem`; the book's chapter explains its
default (``"standard deviation"``, the reading that reproduces the paper's orderings).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

from msbook.models.compile_options import streaming_jit
from msbook.models.grams import RegressionGrams
from msbook.models.moments import population_grams, window_grams
from msbook.models.simulation import Trajectories, standard_normals
from msbook.models.systems import SPECTRAL_RADIUS_MARGIN, check_horizon, spectral_radius

__all__ = [
    "KoopmanSystem",
    "LIFTED_DIM",
    "NOISE_PARAMETERS",
    "NoiseParameter",
    "lagged_output_moments",
    "mean_dynamics",
    "misspecified_koopman",
    "second_moment_operator",
    "simulate_koopman",
    "stationary_second_moment",
    "well_specified_koopman",
]

LIFTED_DIM = 4
"""Dimension of the observables x̃ = [p, q, p^2, 1]."""
NoiseParameter = Literal["standard deviation", "variance"]
NOISE_PARAMETERS = ("standard deviation", "variance")


@dataclass(frozen=True, eq=False)
class KoopmanSystem:
    """The system of eq. (nonlinear) observed through y_t = C x̃_t + v_t.

    Parameters
    ----------
    mu, lam : float
        mu and lambda of eq. (nonlinear); abs(mu) < 1 and abs(lambda) < 1.
    sigma_w : float
        The paper's sigma_w (process noise of both p and q), >= 0.
    sigma_v : float
        The paper's sigma_v (sensor noise), >= 0.
    C : array_like, shape (d_y, 4)
        Observation matrix acting on x̃ = [p, q, p^2, 1]; default I (well-specified).
    noise_parameter : {"standard deviation", "variance"}
        How to read sigma_w and sigma_v in N(0, sigma).

    Raises
    ------
    ValueError
        Naming the argument, if abs(mu) or abs(lambda) is not below 1, a sigma is negative or
        not finite, ``noise_parameter`` is neither reading, or C is not a finite (d_y, 4)
        matrix.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.KoopmanSystem(mu=0.5, lam=0.8, sigma_w=0.1)
    >>> round(system.process_variance, 6), system.output_dim, system.is_well_specified
    (0.01, 4, True)
    >>> round(ms.KoopmanSystem(sigma_w=0.1, noise_parameter="variance").process_variance, 6)
    0.1
    """

    mu: float = 0.9
    lam: float = 0.9
    sigma_w: float = 0.1
    sigma_v: float = 0.0
    C: np.ndarray = field(default_factory=lambda: np.eye(LIFTED_DIM))
    noise_parameter: NoiseParameter = "standard deviation"

    def __post_init__(self) -> None:
        for name in ("mu", "lam"):
            value = getattr(self, name)
            if not np.isfinite(value) or abs(value) >= 1 - SPECTRAL_RADIUS_MARGIN:
                raise ValueError(f"{name} must satisfy |{name}| < 1 (stability), got {value}")
        for name in ("sigma_w", "sigma_v"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")
        if self.noise_parameter not in NOISE_PARAMETERS:
            raise ValueError(
                f"noise_parameter must be one of {NOISE_PARAMETERS}, got {self.noise_parameter!r}"
            )
        C = np.atleast_2d(np.asarray(self.C, dtype=float))
        if C.ndim != 2 or C.shape[1] != LIFTED_DIM or not np.all(np.isfinite(C)):
            raise ValueError(f"C must be a finite (d_y, 4) matrix, got shape {C.shape}")
        object.__setattr__(self, "C", C)

    @property
    def process_variance(self) -> float:
        """s_w = Var(w^p) = Var(w^q)."""
        return self._variance(self.sigma_w)

    @property
    def sensor_variance(self) -> float:
        """s_v = Var of each entry of v_t."""
        return self._variance(self.sigma_v)

    def _variance(self, sigma: float) -> float:
        return sigma**2 if self.noise_parameter == "standard deviation" else sigma

    @property
    def output_dim(self) -> int:
        """d_y."""
        return self.C.shape[0]

    @property
    def is_well_specified(self) -> bool:
        """C = I and no sensor noise: the lifted state is observed exactly."""
        return self.C.shape == (LIFTED_DIM, LIFTED_DIM) and bool(
            np.allclose(self.C, np.eye(LIFTED_DIM)) and self.sigma_v == 0
        )


def well_specified_koopman(mu: float = 0.9, sigma_w: float = 0.1, **kwargs) -> KoopmanSystem:
    """Fig. 6(a): mu = lambda, C = I, sigma_v = 0.

    Parameters
    ----------
    mu : float
        mu = lambda of eq. (nonlinear), abs(mu) < 1.
    sigma_w : float
        The paper's sigma_w, >= 0.
    **kwargs
        Further arguments of :class:`KoopmanSystem`, such as ``noise_parameter``.

    Returns
    -------
    KoopmanSystem
        The system with d_y = 4.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.well_specified_koopman(mu=0.5)
    >>> system.mu, system.lam, system.output_dim, system.is_well_specified
    (0.5, 0.5, 4, True)
    """
    return KoopmanSystem(mu=mu, lam=mu, sigma_w=sigma_w, sigma_v=0.0, **kwargs)


def misspecified_koopman(
    mu: float = 0.9, sigma_w: float = 0.1, sigma_v: float = 0.4, **kwargs
) -> KoopmanSystem:
    """Fig. 6(b): mu = lambda, C = [0, 1, 0, 0] (only q is seen), sigma_v = 0.4.

    Parameters
    ----------
    mu : float
        mu = lambda of eq. (nonlinear), abs(mu) < 1.
    sigma_w : float
        The paper's sigma_w, >= 0.
    sigma_v : float
        The paper's sigma_v, >= 0.
    **kwargs
        Further arguments of :class:`KoopmanSystem`, such as ``noise_parameter`` (not ``C``).

    Returns
    -------
    KoopmanSystem
        The system with d_y = 1.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.misspecified_koopman()
    >>> system.C.tolist(), system.sigma_v, system.is_well_specified
    ([[0.0, 1.0, 0.0, 0.0]], 0.4, False)
    """
    C = np.array([[0.0, 1.0, 0.0, 0.0]])
    return KoopmanSystem(mu=mu, lam=mu, sigma_w=sigma_w, sigma_v=sigma_v, C=C, **kwargs)


def _lifted_terms(system: KoopmanSystem) -> tuple[np.ndarray, np.ndarray]:
    """A(w) = sum_i c_i(w) A_i with c = (1, w^p, w^q, (w^p)^2), and E[c c^T].

    Returns
    -------
    (terms, moments)
        ``terms`` has shape (4, 4, 4) (the A_i), ``moments`` shape (4, 4) (E[c_i c_j]).
    """
    mu, lam, s = system.mu, system.lam, system.process_variance
    terms = np.zeros((4, LIFTED_DIM, LIFTED_DIM))
    A_0: list[list[float]] = [[mu, 0, 0, 0], [0, lam, -lam, 0], [0, 0, mu**2, 0], [0, 0, 0, 1]]
    terms[0] = A_0
    terms[1][0, 3], terms[1][2, 0] = 1.0, 2 * mu  # w^p
    terms[2][1, 3] = 1.0  # w^q
    terms[3][2, 3] = 1.0  # (w^p)^2
    moments = np.array(
        [[1, 0, 0, s], [0, s, 0, 0], [0, 0, s, 0], [s, 0, 0, 3 * s**2]], dtype=float
    )  # E (w^p)^4 = 3 s^2
    return terms, moments


def mean_dynamics(system: KoopmanSystem) -> np.ndarray:
    """Ā = E A(w): E[x̃_{t+1} | x̃_t] = Ā x̃_t, so the Bayes H-step forecast is Ā^h x̃_t.

    Parameters
    ----------
    system : KoopmanSystem
        The system of eq. (nonlinear).

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        Ā.

    Examples
    --------
    With mu = lambda = 0.5 and s_w = 0.1^2, the rows of Ā act on x̃ = [p, q, p^2, 1]:

    >>> import msbook as ms
    >>> np.round(ms.mean_dynamics(ms.well_specified_koopman(mu=0.5, sigma_w=0.1)), 6).tolist()
    [[0.5, 0.0, 0.0, 0.0], [0.0, 0.5, -0.5, 0.0], [0.0, 0.0, 0.25, 0.01], [0.0, 0.0, 0.0, 1.0]]
    """
    terms, moments = _lifted_terms(system)
    return np.einsum("i,ijk->jk", moments[0], terms)


def second_moment_operator(system: KoopmanSystem) -> np.ndarray:
    """K = E[A(w) ⊗ A(w)], so that vec E[x̃_{t+1} x̃_{t+1}^T] = K vec E[x̃_t x̃_t^T] (row-major).

    Parameters
    ----------
    system : KoopmanSystem
        The system of eq. (nonlinear).

    Returns
    -------
    numpy.ndarray, shape (16, 16)
        K.
    """
    terms, moments = _lifted_terms(system)
    return np.einsum("ij,iab,jcd->acbd", moments, terms, terms).reshape(16, 16)


def stationary_second_moment(system: KoopmanSystem) -> np.ndarray:
    """M = E[x̃ x̃^T] under the stationary distribution: M = E[A(w) M A(w)^T], M_44 = 1.

    Parameters
    ----------
    system : KoopmanSystem
        The system of eq. (nonlinear).

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        M, symmetrised.

    Raises
    ------
    ValueError
        If the second moments do not converge (the non-constant part of K has rho >= 1).

    Examples
    --------
    E[p^2] = s_w / (1 - mu^2), and the constant observable has E[1] = 1:

    >>> import msbook as ms
    >>> M = ms.stationary_second_moment(ms.well_specified_koopman(mu=0.5, sigma_w=0.1))
    >>> round(float(M[0, 0]), 6), round(0.1**2 / (1 - 0.5**2), 6), float(M[3, 3])
    (0.013333, 0.013333, 1.0)
    """
    K = second_moment_operator(system)
    constant = LIFTED_DIM**2 - 1  # index of M_44 in vec M
    others = np.arange(constant)
    restricted = K[np.ix_(others, others)]
    if spectral_radius(restricted) >= 1 - SPECTRAL_RADIUS_MARGIN:
        raise ValueError("the lifted process has no stationary second moments")
    rest = np.linalg.solve(np.eye(constant) - restricted, K[others, constant])
    moment = np.append(rest, 1.0).reshape(LIFTED_DIM, LIFTED_DIM)
    return (moment + moment.T) / 2


def lagged_output_moments(system: KoopmanSystem, max_lag: int) -> np.ndarray:
    """R_k = E[y_{t+k} y_t^T] for k = 0..max_lag, shape (max_lag + 1, d_y, d_y).

    R_k = C Ā^k M C^T + s_v I [k = 0].

    Parameters
    ----------
    system : KoopmanSystem
        The system of eq. (nonlinear) and its observation model.
    max_lag : int
        The largest lag k.

    Returns
    -------
    numpy.ndarray, shape (max_lag + 1, d_y, d_y)
        R_0, ..., R_{max_lag}.
    """
    M = stationary_second_moment(system)
    A_bar = mean_dynamics(system)
    C = system.C
    blocks, power = [], np.eye(LIFTED_DIM)
    for _ in range(max_lag + 1):
        blocks.append(C @ power @ M @ C.T)
        power = A_bar @ power
    lagged = np.stack(blocks)
    lagged[0] += system.sensor_variance * np.eye(system.output_dim)
    return lagged


def _output_window_moments(system: KoopmanSystem, horizon: int) -> np.ndarray:
    """Stationary E[w w^T] of the window w_t = [y_t; y_{t+1}; ...; y_{t+H}] (no inputs).

    Block (i, j) is R_{i-j} for i >= j and R_{j-i}^T otherwise, with R_k from
    :func:`lagged_output_moments`.

    Parameters
    ----------
    system : KoopmanSystem
        The system of eq. (nonlinear) and its observation model.
    horizon : int
        H >= 1.

    Returns
    -------
    numpy.ndarray, shape ((H + 1) d_y, (H + 1) d_y)
    """
    lagged = lagged_output_moments(system, horizon)
    d_y = system.output_dim
    window = np.zeros(((horizon + 1) * d_y, (horizon + 1) * d_y))
    for i in range(horizon + 1):
        for j in range(horizon + 1):
            block = lagged[i - j] if i >= j else lagged[j - i].T
            window[i * d_y : (i + 1) * d_y, j * d_y : (j + 1) * d_y] = block
    return window


@population_grams.register(KoopmanSystem)
def _koopman_population_grams(system: KoopmanSystem, horizon: int) -> RegressionGrams:
    """:func:`msbook.models.moments.population_grams` of the lifted system (z_t = y_t, d_u = 0).

    zz = R_0, block h of Yz = R_h, block (j, k) of YY = R_{j-k} (R_{k-j}^T if j < k).
    """
    check_horizon(horizon)
    window = _output_window_moments(system, horizon)
    return window_grams(window, system.output_dim, 0, horizon)


def simulate_koopman(
    system: KoopmanSystem, keys: jax.Array, length: int, burn_in: int = 0
) -> Trajectories:
    """One rollout of eq. (nonlinear) from x_0 = 0 per key, recorded at t = 1..N.

    Parameters
    ----------
    system : KoopmanSystem
        The system and its observation model.
    keys : jax.Array, shape (n_datasets,)
        One PRNG key per dataset (see :func:`msbook.models.simulation.dataset_keys`).
    length : int
        N.
    burn_in : int
        Steps simulated and discarded before t = 1 (0 for the paper's datasets; use a
        positive value for near-stationary evaluation data).

    Returns
    -------
    Trajectories
        ``states`` holds x̃_t (shape (n, N, 4)), ``inputs`` is empty (d_u = 0) and
        ``outputs`` holds y_t.

    Raises
    ------
    ValueError
        If ``length`` < 1 or ``burn_in`` < 0.

    Examples
    --------
    >>> import msbook as ms
    >>> system = ms.well_specified_koopman()
    >>> data = ms.simulate_koopman(system, ms.dataset_keys(ms.random_key(0), 2), 50)
    >>> data.states.shape, data.inputs.shape, data.outputs.shape
    ((2, 50, 4), (2, 50, 0), (2, 50, 4))
    >>> bool(np.all(data.states[..., 3] == 1)), bool(np.allclose(data.outputs, data.states))
    (True, True)
    """
    if length < 1 or burn_in < 0:
        raise ValueError(f"need length >= 1 and burn_in >= 0, got {length}, {burn_in}")
    parameters = jnp.asarray(
        [system.mu, system.lam, np.sqrt(system.process_variance), np.sqrt(system.sensor_variance)]
    )
    return _simulate_batch(parameters, jnp.asarray(system.C), keys, length, burn_in)


def _simulation_bytes(parameters, C, keys, length, burn_in) -> float:
    """Bytes of a batch's states, noises and outputs."""
    return 8.0 * keys.shape[0] * (length + burn_in) * (2 + C.shape[0])


@streaming_jit(_simulation_bytes, static_argnames=("length", "burn_in"))
def _simulate_batch(parameters, C, keys, length, burn_in) -> Trajectories:
    simulate_one = lambda key: _simulate_one(parameters, C, key, length, burn_in)  # noqa: E731
    return jax.vmap(simulate_one)(keys)


def _simulate_one(parameters, C, key, length, burn_in) -> Trajectories:
    mu, lam, w_scale, v_scale = parameters
    shapes = ((burn_in + length, 2), (length, C.shape[0]))
    noise, sensor = standard_normals(jax.random.split(key), shapes)
    noise = w_scale * noise

    def step(state, w):
        p, q = state
        next_state = jnp.stack([mu * p + w[0], lam * (q - p**2) + w[1]])
        return next_state, next_state

    _, states = jax.lax.scan(step, jnp.zeros(2), noise)
    p, q = states[burn_in:, 0], states[burn_in:, 1]
    lifted = jnp.stack([p, q, p**2, jnp.ones_like(p)], axis=-1)
    outputs = lifted @ C.T + v_scale * sensor
    return Trajectories(states=lifted, inputs=jnp.zeros((length, 0)), outputs=outputs)
