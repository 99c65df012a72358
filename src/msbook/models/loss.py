"""Population and empirical losses of a linear H-step predictor.

Well-specified setting (Section III): with z_t = [x_t; u_{t:t+H-1}] and
x_{t+1:t+H} = G* z_t + Gamma_w w_{t:t+H-1}, the noise is independent of z_t, so for any G

    L(G) = ||(G - G*) Sigma_z^{1/2}||_F^2 + ||Gamma_w||_F^2,

and the Monte Carlo needs no evaluation rollouts: the excess loss is exact.

Any setting (Section IV): L(G) depends on G only through stationary second moments of
(y, u), so it is computed exactly from them (:func:`population_loss`), and, when B = 0,
also through the paper's innovations decomposition (:func:`innovations_loss`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from msbook.models.grams import RegressionGrams
from msbook.models.kalman import innovations_form, innovations_matrices
from msbook.models.moments import population_grams
from msbook.models.systems import LinearSystem

__all__ = [
    "empirical_loss",
    "excess_loss",
    "innovations_loss",
    "loss_from_grams",
    "loss_up_to_constant",
    "population_loss",
]


@jax.jit
def excess_loss(G: jax.Array, G_star: jax.Array, regressor_covariance: jax.Array) -> jax.Array:
    """L(G) - L(G*) = tr((G - G*) Sigma_z (G - G*)^T), batched over leading axes of ``G``.

    Parameters
    ----------
    G : array, shape (..., H d_x, d_z)
        Predictors.
    G_star : array, shape (H d_x, d_z)
        The optimal predictor G*.
    regressor_covariance : array, shape (d_z, d_z)
        Sigma_z.

    Returns
    -------
    jax.Array, shape (...)
        L(G) - L(G*) of each predictor.

    Examples
    --------
    >>> import msbook as ms
    >>> sigma_z = ms.regressor_covariance(ms.scalar_system(0.5), 1)  # [[4/3]]
    >>> round(float(ms.excess_loss(np.array([[0.6]]), np.array([[0.5]]), sigma_z)), 6)
    0.013333
    """
    difference = G - G_star
    return jnp.einsum("...ij,jk,...ik->...", difference, regressor_covariance, difference)


@jax.jit
def empirical_loss(G: jax.Array, grams: RegressionGrams) -> jax.Array:
    """(1/n) sum_t ||Y_t - G z_t||^2 from Gram matrices, batched over their leading axes.

    The mean H-step squared error of a fixed predictor G on data summarised by ``grams``
    (e.g. long evaluation rollouts), without forming any residual.

    Parameters
    ----------
    G : jax.Array, shape (..., H d_y, d_z)
        Predictors, batched over leading axes that broadcast against those of ``grams``.
    grams : RegressionGrams
        Gram blocks S_zz, S_Yz, S_YY and the count n, with S_YY accumulated
        (``output_gram=True``).

    Returns
    -------
    jax.Array, shape (...)
        The mean squared H-step error of each predictor.

    Raises
    ------
    ValueError
        If ``grams`` carries no S_YY.

    Examples
    --------
    The loss of y_{t+1} ≈ 0.5 y_t on two simulated datasets of x_{t+1} = 0.5 x_t + w_t, at
    N = 25 and N = 50 (one loss per dataset and length):

    >>> import msbook as ms
    >>> data = ms.simulate(ms.scalar_system(0.5), ms.random_key(0), 2, 50)
    >>> grams = ms.regression_grams(data.outputs, data.inputs, 1, [25, 50])
    >>> ms.empirical_loss(np.array([[0.5]]), grams).shape
    (2, 2)

    On population Grams it is the population loss L(G), here the noise variance:

    >>> population = ms.population_grams(ms.scalar_system(0.5), 1)
    >>> round(float(ms.empirical_loss(np.array([[0.5]]), population)), 6)
    1.0
    """
    if grams.YY.shape[-1] == 0:
        raise ValueError("these Grams carry no S_YY (regression_grams(..., output_gram=False))")
    constant = jnp.trace(grams.YY, axis1=-2, axis2=-1) / grams.count
    return constant + loss_up_to_constant(G, grams)


def loss_up_to_constant(G: jax.Array, grams: RegressionGrams) -> jax.Array:
    """(tr(G S_zz G^T) - 2 tr(G S_zY)) / n: the empirical loss less tr(S_YY) / n.

    Everything of the loss that depends on G (its gradient, its minimiser); needs no S_YY.

    Parameters
    ----------
    G : jax.Array, shape (..., H d_y, d_z)
        Predictors, batched over leading axes that broadcast against those of ``grams``.
    grams : RegressionGrams
        Gram blocks S_zz, S_Yz and the count n (S_YY is not read).

    Returns
    -------
    jax.Array, shape (...)
        The empirical loss of each predictor less tr(S_YY) / n.
    """
    cross = jnp.einsum("...ij,...ij->...", G, grams.Yz)
    quadratic = jnp.einsum("...ij,...jk,...ik->...", G, grams.zz, G)
    return (quadratic - 2 * cross) / grams.count


def population_loss(G: np.ndarray, system: LinearSystem, horizon: int) -> np.ndarray:
    """L(G) = E||y_{t+1:t+H} - G z_t||^2 from stationary second moments (the direct route).

    L(G) = tr(S_YY) - 2 tr(G S_zY) + tr(G Sigma_z G^T). Valid in every setting (partially
    observed, with or without inputs); batched over leading axes of ``G``.

    Parameters
    ----------
    G : numpy.ndarray, shape (..., H d_y, d_z)
        Predictors, with z_t = [y_t; u_t; ...; u_{t+H-1}].
    system : LinearSystem
        The system of eq. (1).
    horizon : int
        H.

    Returns
    -------
    numpy.ndarray, shape (...)
        L(G) of each predictor.

    Examples
    --------
    For x_{t+1} = 0.5 x_t + w_t at H = 2, G* leaves the noise: 1 + (0.5^2 + 1).

    >>> import msbook as ms
    >>> G_star = np.array([[0.5], [0.25]])
    >>> round(float(ms.population_loss(G_star, ms.scalar_system(0.5), 2)), 6)
    2.25
    """
    return loss_from_grams(G, population_grams(system, horizon))


def loss_from_grams(G: np.ndarray, grams: RegressionGrams) -> np.ndarray:
    """(tr S_YY - 2 tr(G S_zY) + tr(G S_zz G^T)) / count: :func:`empirical_loss` in NumPy.

    For one set of Grams (population ones, count = 1, give L(G)); batched over the leading
    axes of ``G``. NumPy, so that closed forms need no JAX compilation.

    Parameters
    ----------
    G : numpy.ndarray, shape (..., H d_y, d_z)
        Predictors.
    grams : RegressionGrams
        One set of Gram blocks S_zz, S_Yz, S_YY (unbatched) and their count.

    Returns
    -------
    numpy.ndarray, shape (...)
        The mean squared H-step error of each predictor.
    """
    G = np.asarray(G, dtype=float)
    zz, Yz, YY = (np.asarray(g) for g in grams[:3])
    cross = np.einsum("...ij,ij->...", G, Yz)
    quadratic = np.einsum("...ij,jk,...ik->...", G, zz, G)
    return (np.trace(YY) - 2 * cross + quadratic) / float(np.asarray(grams.count))


def innovations_loss(G: np.ndarray, system: LinearSystem, horizon: int) -> float:
    """L(G) by the paper's innovations decomposition (Section IV, B = 0).

    L(G) = ||(Phi + (G* - G) C) Sigma_x̂^{1/2}||_F^2 + ||(G* - G) D_e||_F^2 + ||Gamma_e||_F^2.

    Parameters
    ----------
    G : numpy.ndarray, shape (H d_y, d_y)
        A predictor of y_{t+1:t+H} from y_t.
    system : LinearSystem
        The system of eq. (1), with B = 0 and D_v D_v^T positive definite.
    horizon : int
        H.

    Returns
    -------
    float
        L(G).

    Examples
    --------
    It agrees with the direct route of :func:`population_loss`:

    >>> import msbook as ms
    >>> system, G = ms.misspecified_system(0.5), np.array([[0.5], [0.25]])
    >>> round(ms.innovations_loss(G, system, 2), 6)
    11.419643
    >>> bool(np.isclose(ms.innovations_loss(G, system, 2), ms.population_loss(G, system, 2)))
    True
    """
    phi, g_star, gamma_e = innovations_matrices(system, horizon)
    form = innovations_form(system)
    gap = g_star - np.asarray(G)
    state_part = phi + gap @ system.C
    return float(
        np.trace(state_part @ form.predictor_covariance @ state_part.T)
        + np.sum((gap @ form.innovation_factor) ** 2)
        + np.sum(gamma_e**2)
    )
