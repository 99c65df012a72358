"""Population loss of a linear H-step predictor in the well-specified setting (Section III).

With z_t = [x_t; u_{t:t+H-1}] and x_{t+1:t+H} = G* z_t + Gamma_w w_{t:t+H-1}, the noise is
independent of z_t, so for any G

    L(G) = ||(G - G*) Sigma_z^{1/2}||_F^2 + ||Gamma_w||_F^2,

and the Monte Carlo needs no evaluation rollouts: the excess loss is exact.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from msbook.statistics import RegressionGrams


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
    """
    difference = G - G_star
    return jnp.einsum("...ij,jk,...ik->...", difference, regressor_covariance, difference)


@jax.jit
def empirical_loss(G: jax.Array, grams: RegressionGrams) -> jax.Array:
    """(1/n) sum_t ||Y_t - G z_t||^2 from Gram matrices, batched over their leading axes.

    The mean H-step squared error of a fixed predictor G on data summarised by ``grams``
    (e.g. long evaluation rollouts), without forming any residual.
    """
    cross = jnp.einsum("...ij,...ij->...", G, grams.Yz)
    quadratic = jnp.einsum("...ij,...jk,...ik->...", G, grams.zz, G)
    return (jnp.trace(grams.YY, axis1=-2, axis2=-1) - 2 * cross + quadratic) / grams.count


def population_loss(
    G: np.ndarray, G_star: np.ndarray, regressor_covariance: np.ndarray, noise_response: np.ndarray
) -> np.ndarray:
    """L(G) = excess loss + ||Gamma_w||_F^2 (eq. (loss expanded))."""
    excess = excess_loss(jnp.asarray(G), jnp.asarray(G_star), jnp.asarray(regressor_covariance))
    return np.asarray(excess) + float(np.sum(np.asarray(noise_response) ** 2))
