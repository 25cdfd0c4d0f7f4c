"""Invertible per-dimension piecewise-linear action map a = f_theta(e) (paper Sec. 5.1 / 5.3).

On [0, 1] the paper's map has N equal-width segments with slopes ``k_i = N * softmax(theta)_i``, so
f(0) = 0, f(1) = 1 and the knots (i/N, sum_{j<=i} k_j / N) are fixed in x and move in y with theta. The
policy range [-1, 1] is mapped affinely, ``x = (e + 1) / 2``, ``a = 2 f(x) - 1``; the two affine maps
cancel in the Jacobian, so ``da/de = k_bin(e)``.

All functions are pure and jit / vmap / grad friendly (w.r.t. theta and e). ``theta`` has shape
(act_dim, N); actions have shape (..., act_dim) and are clipped to [-1, 1].
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp


def _check(theta: jax.Array, x: jax.Array, name: str) -> None:
    """Raise ValueError on shape mismatch between theta (act_dim, N) and x (..., act_dim)."""
    if theta.ndim != 2 or theta.shape[-1] < 1:
        raise ValueError(f"theta must have shape (act_dim, n_bins) with n_bins >= 1, got {theta.shape}")
    if x.ndim < 1 or x.shape[-1] != theta.shape[0]:
        raise ValueError(f"{name} must have shape (..., act_dim={theta.shape[0]}), got {x.shape}")


def init_theta(act_dim: int, n_bins: int = 20) -> jax.Array:
    """Zero parameters (act_dim, n_bins): all slopes equal 1, i.e. the identity map."""
    if act_dim < 1 or n_bins < 1:
        raise ValueError(f"act_dim and n_bins must be >= 1, got act_dim={act_dim}, n_bins={n_bins}")
    return jnp.zeros((act_dim, n_bins), jnp.float32)


def slopes(theta: jax.Array) -> jax.Array:
    """Segment slopes k = N * softmax(theta) of f on [0, 1] (equal to da/de on [-1, 1]). (act_dim, N)."""
    n = theta.shape[-1]
    return n * jax.nn.softmax(theta, axis=-1)


def log_slopes(theta: jax.Array) -> jax.Array:
    """log k = log N + log_softmax(theta), computed stably. (act_dim, N)."""
    n = theta.shape[-1]
    return jnp.log(n) + jax.nn.log_softmax(theta, axis=-1)


def knot_values(theta: jax.Array) -> jax.Array:
    """Values f(i/N) = sum_{j<=i} k_j / N for i = 0..N on [0, 1], with exact 0 and 1 ends. (act_dim, N+1)."""
    p = jax.nn.softmax(theta, axis=-1)  # (act_dim, N)
    inner = jnp.cumsum(p, axis=-1)[:, :-1]  # (act_dim, N-1)
    zeros = jnp.zeros_like(p[:, :1])
    return jnp.concatenate([zeros, inner, zeros + 1.0], axis=-1)


def _gather(table: jax.Array, idx: jax.Array) -> jax.Array:
    """table (act_dim, K), idx (..., act_dim) int -> table[d, idx[..., d]] with shape (..., act_dim).

    Written as a masked sum over K, not an indexed gather, for its gradient w.r.t. `table`: a gather's is a
    scatter-add of every batch row into act_dim * K cells, whose atomic adds serialize on a GPU when many rows
    fall in the same segment (saturated actions do: 72-79 us per MNSE update on an H100, a quarter of the update;
    docs/performance.md, attempt 11) and sum in no fixed order. The masked sum's gradient is a dense reduction.
    The value is exact: one selected entry plus zeros.
    """
    hit = idx[..., None] == jnp.arange(table.shape[-1])  # (..., act_dim, K)
    return jnp.sum(jnp.where(hit, table, 0.0), axis=-1)


def _x_bin(e: jax.Array, n: int) -> tuple[jax.Array, jax.Array]:
    """Clipped x = (e + 1)/2 in [0, 1] and its segment index floor(x N) in [0, N-1]."""
    x = (jnp.clip(e, -1.0, 1.0) + 1.0) / 2.0
    i = jnp.clip(jnp.floor(x * n), 0, n - 1).astype(jnp.int32)
    return x, i


def segment_index(theta: jax.Array, e: jax.Array) -> jax.Array:
    """Index of the linear segment of f containing e. int (..., act_dim)."""
    _check(theta, e, "e")
    return _x_bin(e, theta.shape[-1])[1]


def forward(theta: jax.Array, e: jax.Array) -> jax.Array:
    """a = f_theta(e) for inner actions e (..., act_dim) in [-1, 1]; exact at knots and at +-1."""
    _check(theta, e, "e")
    n = theta.shape[-1]
    y = knot_values(theta)  # (act_dim, N+1)
    x, i = _x_bin(e, n)
    t = x * n - i  # (..., act_dim), position within the segment in [0, 1]
    # Convex combination of the two knot values: exact at t = 0 and t = 1, so f(0) = 0 and f(1) = 1.
    f = (1.0 - t) * _gather(y, i) + t * _gather(y, i + 1)
    return 2.0 * f - 1.0


def _y_bin(theta: jax.Array, a: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Clipped y = (a + 1)/2, knot values (act_dim, N+1) and segment index of y in [0, N-1]."""
    y = (jnp.clip(a, -1.0, 1.0) + 1.0) / 2.0
    knots = knot_values(theta)  # (act_dim, N+1)
    # Segment i is the number of interior knots <= y (equivalent to searchsorted(..., side="right") - 1).
    i = jnp.sum(y[..., None] >= knots[:, 1:-1], axis=-1).astype(jnp.int32)  # (..., act_dim)
    return y, knots, i


def inverse(theta: jax.Array, a: jax.Array) -> jax.Array:
    """e = f_theta^{-1}(a) for env actions a (..., act_dim) in [-1, 1]; exact at knots and at +-1."""
    _check(theta, a, "a")
    n = theta.shape[-1]
    y, knots, i = _y_bin(theta, a)
    lo, hi = _gather(knots, i), _gather(knots, i + 1)
    width = hi - lo
    safe = jnp.where(width > 0, width, 1.0)
    t = jnp.clip(jnp.where(width > 0, (y - lo) / safe, 0.0), 0.0, 1.0)
    x = (i + t) / n
    return 2.0 * x - 1.0


def log_det_jacobian(theta: jax.Array, e: jax.Array) -> jax.Array:
    """log |da/de| = sum_d log k_{d, bin(e_d)} at inner actions e (..., act_dim). Shape (...,).

    Piecewise constant in e (zero derivative w.r.t. e almost everywhere); smooth in theta.
    """
    _check(theta, e, "e")
    i = _x_bin(e, theta.shape[-1])[1]
    return jnp.sum(_gather(log_slopes(theta), i), axis=-1)


def inverse_log_det_jacobian(theta: jax.Array, a: jax.Array) -> jax.Array:
    """log |de/da| = -log_det_jacobian(theta, f^{-1}(a)) at env actions a (..., act_dim). Shape (...,)."""
    _check(theta, a, "a")
    i = _y_bin(theta, a)[2]
    return -jnp.sum(_gather(log_slopes(theta), i), axis=-1)


def log_prob_env_action(theta: jax.Array, log_pi_inner: jax.Array, e: jax.Array) -> jax.Array:
    """Eq. 8: log pi(a|s) = log pi_i(e|s) - log |da/de|, with a = f_theta(e). (...,)."""
    return log_pi_inner - log_det_jacobian(theta, e)


@flax.struct.dataclass
class PiecewiseLinearMap:
    """Bijector-style wrapper holding theta (act_dim, N); a pytree, so it can live in a train state."""

    theta: jax.Array

    @classmethod
    def identity(cls, act_dim: int, n_bins: int = 20) -> PiecewiseLinearMap:
        """The identity map (theta = 0)."""
        return cls(theta=init_theta(act_dim, n_bins))

    def forward(self, e: jax.Array) -> jax.Array:
        """a = f(e). (..., act_dim)."""
        return forward(self.theta, e)

    def inverse(self, a: jax.Array) -> jax.Array:
        """e = f^{-1}(a). (..., act_dim)."""
        return inverse(self.theta, a)

    def log_det_jacobian(self, e: jax.Array) -> jax.Array:
        """log |df/de| at e. (...,)."""
        return log_det_jacobian(self.theta, e)

    def inverse_log_det_jacobian(self, a: jax.Array) -> jax.Array:
        """log |df^{-1}/da| at a. (...,)."""
        return inverse_log_det_jacobian(self.theta, a)

    def slopes(self) -> jax.Array:
        """Segment slopes (act_dim, N)."""
        return slopes(self.theta)
