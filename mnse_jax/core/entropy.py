"""Kozachenko-Leonenko k-nearest-neighbour estimator of differential entropy (nats), pure JAX.

    H_hat = psi(n) - psi(k) + log V_d + (d / n) sum_i log eps_i,

with ``eps_i`` the Euclidean distance from x_i to its k-th nearest *other* sample (the **radius** of the
ball, not its diameter) and ``V_d = pi^(d/2) / Gamma(d/2 + 1)`` the volume of the unit-**radius** d-ball.
(Kraskov et al. 2004 write the same estimator with the diameter 2 eps_i and the unit-diameter volume
c_d = V_d / 2^d; the d log 2 terms cancel.)

Bias: consistent and asymptotically unbiased for densities with mild regularity; the variance is O(1/n).
The finite-n bias is small for smooth full-support densities (Gaussians: a few 1e-2 nats at n ~ 2000,
d <= 3), positive and larger with bounded support (boundary effect, ~0.1 nats for a uniform cube at
n = 2000, d = 3), and it grows with d (~ +0.7 nats for a standard Gaussian at d = 17, n = 4096). Larger k
lowers variance but raises bias; differences between estimates at equal (n, d, k) are far more reliable
than absolute values.

Duplicates: distance 0 would give log 0 = -inf, so k-NN radii are floored at ``min_dist``. For
distributions with atoms (e.g. the rectified Gaussian's point mass at 0) the differential entropy is -inf
and the estimate is then dominated by ``d log(min_dist)``: only compare such estimates at a fixed
``min_dist``. The floor also breaks scale equivariance ``H(c x) = H(x) + d log|c|`` below it.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jax.scipy.special import digamma

Array = jax.Array

__all__ = ["knn_entropy", "log_unit_ball_volume", "pairwise_sq_dists"]


def log_unit_ball_volume(d: int) -> float:
    """log V_d, V_d = pi^(d/2) / Gamma(d/2 + 1): volume of the Euclidean unit-radius ball in R^d."""
    if not isinstance(d, int) or d < 1:
        raise ValueError(f"d must be a positive int, got {d!r}")
    return 0.5 * d * math.log(math.pi) - math.lgamma(0.5 * d + 1.0)


def pairwise_sq_dists(x: Array) -> Array:
    """Exact squared Euclidean distances (n, n) of x (n, d), accumulated one coordinate at a time.

    Avoids the cancellation of |x|^2 + |y|^2 - 2 x.y and never materialises an (n, n, d) tensor.
    """

    def add_coord(acc: Array, col: Array) -> tuple[Array, None]:
        diff = col[:, None] - col[None, :]  # (n, n)
        return acc + diff * diff, None

    n = x.shape[0]
    d2, _ = jax.lax.scan(add_coord, jnp.zeros((n, n), x.dtype), x.T)  # x.T: (d, n)
    return d2


def _knn_entropy(x: Array, k: int, min_dist: Array) -> Array:
    n, d = x.shape
    d2 = pairwise_sq_dists(x)  # (n, n)
    d2 = jnp.where(jnp.eye(n, dtype=bool), jnp.inf, d2)  # exclude self
    neg_smallest, _ = jax.lax.top_k(-d2, k)  # (n, k), k smallest distances in increasing order
    kth_sq = -neg_smallest[:, -1]  # (n,)
    log_eps = 0.5 * jnp.log(jnp.maximum(kth_sq, min_dist * min_dist))  # (n,)
    return digamma(float(n)) - digamma(float(k)) + log_unit_ball_volume(d) + d * jnp.mean(log_eps)


def knn_entropy(x: jax.typing.ArrayLike, k: int = 3, min_dist: float = 1e-10) -> Array:
    """Kozachenko-Leonenko entropy estimate (nats, scalar) of samples x (n, d); k is static under jit.

    Cost O(n^2 d) time and O(n^2) memory (fine for n <= 4096). Differentiable in x almost everywhere.
    ``min_dist`` floors the k-NN radius so duplicate points give a finite value (see module docstring).
    """
    x = jnp.asarray(x)
    if x.ndim != 2:
        raise ValueError(f"x must have shape (n, d), got shape {x.shape}")
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    if not isinstance(k, int) or isinstance(k, bool) or k < 1:
        raise ValueError(f"k must be a positive int, got {k!r}")
    if x.shape[0] <= k:
        raise ValueError(f"need more than k={k} samples, got n={x.shape[0]}")
    if not (isinstance(min_dist, int | float) and min_dist > 0):
        raise ValueError(f"min_dist must be a positive float, got {min_dist!r}")
    return _knn_entropy(x, k, jnp.asarray(min_dist, x.dtype))
