"""Invertible per-dimension piecewise-linear action map a = f_theta(e) (paper Sec. 5.1 / 5.3).

On [0, 1] the map has N equal-width segments with slopes
``k_i = k_min + (1 - k_min) * N * softmax(theta)_i`` (``k_min = slope_floor``; 0 is the paper's
``k_i = N softmax(theta)_i``). The slopes average to 1 for any theta, so f(0) = 0, f(1) = 1, every slope is
>= k_min, and the knots (i/N, sum_{j<=i} k_j / N) are fixed in x and move in y with theta. The policy range
[-1, 1] is mapped affinely, ``x = (e + 1) / 2``, ``a = 2 f(x) - 1``; the two affine maps cancel in the
Jacobian, so ``da/de = k_bin(e)``.

All functions are pure and jit / vmap / grad friendly (w.r.t. theta and e). ``theta`` has shape
(act_dim, N); actions have shape (..., act_dim) and are clipped to [-1, 1]. ``slope_floor`` is a static
Python float in [0, 1).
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


def check_slope_floor(slope_floor: float) -> None:
    """Raise ValueError unless 0 <= slope_floor < 1 (slope 1 everywhere would leave nothing to learn)."""
    if isinstance(slope_floor, bool) or not 0.0 <= float(slope_floor) < 1.0:
        raise ValueError(f"slope_floor={slope_floor!r} is outside [0, 1)")


def _mass(theta: jax.Array, slope_floor: float) -> jax.Array:
    """Share k_i / N of [0, 1]'s image per segment: k_min / N + (1 - k_min) softmax(theta). (act_dim, N)."""
    check_slope_floor(slope_floor)
    n = theta.shape[-1]
    return slope_floor / n + (1.0 - slope_floor) * jax.nn.softmax(theta, axis=-1)


def slopes(theta: jax.Array, slope_floor: float = 0.0) -> jax.Array:
    """Segment slopes k = k_min + (1 - k_min) N softmax(theta) of f on [0, 1] (= da/de on [-1, 1]). (act_dim, N)."""
    return theta.shape[-1] * _mass(theta, slope_floor)


def log_slopes(theta: jax.Array, slope_floor: float = 0.0) -> jax.Array:
    """log k, computed stably (log N + log_softmax(theta) without a floor). (act_dim, N)."""
    check_slope_floor(slope_floor)
    n = theta.shape[-1]
    log_k = jnp.log(n) + jax.nn.log_softmax(theta, axis=-1)
    if slope_floor == 0.0:
        return log_k
    return jnp.logaddexp(jnp.log(slope_floor), jnp.log1p(-slope_floor) + log_k)


def knot_values(theta: jax.Array, slope_floor: float = 0.0) -> jax.Array:
    """Values f(i/N) = sum_{j<=i} k_j / N for i = 0..N on [0, 1], with exact 0 and 1 ends. (act_dim, N+1)."""
    p = _mass(theta, slope_floor)  # (act_dim, N)
    inner = jnp.cumsum(p, axis=-1)[:, :-1]  # (act_dim, N-1)
    zeros = jnp.zeros_like(p[:, :1])
    return jnp.concatenate([zeros, inner, zeros + 1.0], axis=-1)


def _gather(table: jax.Array, idx: jax.Array) -> jax.Array:
    """table (act_dim, K), idx (..., act_dim) int -> table[d, idx[..., d]] with shape (..., act_dim).

    Written as a masked sum over K, not an indexed gather, for its gradient w.r.t. `table`: a gather's is a
    scatter-add of every batch row into act_dim * K cells, whose atomic adds serialize on a GPU when many rows
    fall in the same segment (saturated actions do: 72-79 us per MNSE update on an H100, a quarter of the update;
    docs/performance.md) and sum in no fixed order. The masked sum's gradient is a dense reduction.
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


def forward(theta: jax.Array, e: jax.Array, slope_floor: float = 0.0) -> jax.Array:
    """a = f_theta(e) for inner actions e (..., act_dim) in [-1, 1]; exact at knots and at +-1."""
    _check(theta, e, "e")
    n = theta.shape[-1]
    y = knot_values(theta, slope_floor)  # (act_dim, N+1)
    x, i = _x_bin(e, n)
    t = x * n - i  # (..., act_dim), position within the segment in [0, 1]
    # Convex combination of the two knot values: exact at t = 0 and t = 1, so f(0) = 0 and f(1) = 1.
    f = (1.0 - t) * _gather(y, i) + t * _gather(y, i + 1)
    return 2.0 * f - 1.0


def _y_bin(theta: jax.Array, a: jax.Array, slope_floor: float) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Clipped y = (a + 1)/2, knot values (act_dim, N+1) and segment index of y in [0, N-1]."""
    y = (jnp.clip(a, -1.0, 1.0) + 1.0) / 2.0
    knots = knot_values(theta, slope_floor)  # (act_dim, N+1)
    # Segment i is the number of interior knots <= y (equivalent to searchsorted(..., side="right") - 1).
    i = jnp.sum(y[..., None] >= knots[:, 1:-1], axis=-1).astype(jnp.int32)  # (..., act_dim)
    return y, knots, i


def inverse(theta: jax.Array, a: jax.Array, slope_floor: float = 0.0) -> jax.Array:
    """e = f_theta^{-1}(a) for env actions a (..., act_dim) in [-1, 1]; exact at knots and at +-1."""
    _check(theta, a, "a")
    n = theta.shape[-1]
    y, knots, i = _y_bin(theta, a, slope_floor)
    lo, hi = _gather(knots, i), _gather(knots, i + 1)
    width = hi - lo
    safe = jnp.where(width > 0, width, 1.0)
    t = jnp.clip(jnp.where(width > 0, (y - lo) / safe, 0.0), 0.0, 1.0)
    x = (i + t) / n
    return 2.0 * x - 1.0


def log_det_jacobian(theta: jax.Array, e: jax.Array, slope_floor: float = 0.0) -> jax.Array:
    """log |da/de| = sum_d log k_{d, bin(e_d)} at inner actions e (..., act_dim). Shape (...,).

    Piecewise constant in e (zero derivative w.r.t. e almost everywhere); smooth in theta.
    """
    i = segment_index(theta, e)
    return jnp.sum(_gather(log_slopes(theta, slope_floor), i), axis=-1)


def inverse_log_det_jacobian(theta: jax.Array, a: jax.Array, slope_floor: float = 0.0) -> jax.Array:
    """log |de/da| = -log_det_jacobian(theta, f^{-1}(a)) at env actions a (..., act_dim). Shape (...,)."""
    _check(theta, a, "a")
    i = _y_bin(theta, a, slope_floor)[2]
    return -jnp.sum(_gather(log_slopes(theta, slope_floor), i), axis=-1)


def log_prob_env_action(theta: jax.Array, log_pi_inner: jax.Array, e: jax.Array, slope_floor: float = 0.0) -> jax.Array:
    """Eq. 8: log pi(a|s) = log pi_i(e|s) - log |da/de|, with a = f_theta(e). (...,)."""
    return log_pi_inner - log_det_jacobian(theta, e, slope_floor)


@flax.struct.dataclass
class PiecewiseLinearMap:
    """Bijector-style wrapper holding theta (act_dim, N) and the static slope floor; a pytree."""

    theta: jax.Array
    slope_floor: float = flax.struct.field(pytree_node=False, default=0.0)

    @classmethod
    def identity(cls, act_dim: int, n_bins: int = 20, slope_floor: float = 0.0) -> PiecewiseLinearMap:
        """The identity map (theta = 0)."""
        return cls(theta=init_theta(act_dim, n_bins), slope_floor=slope_floor)

    def forward(self, e: jax.Array) -> jax.Array:
        """a = f(e). (..., act_dim)."""
        return forward(self.theta, e, self.slope_floor)

    def inverse(self, a: jax.Array) -> jax.Array:
        """e = f^{-1}(a). (..., act_dim)."""
        return inverse(self.theta, a, self.slope_floor)

    def log_det_jacobian(self, e: jax.Array) -> jax.Array:
        """log |df/de| at e. (...,)."""
        return log_det_jacobian(self.theta, e, self.slope_floor)

    def inverse_log_det_jacobian(self, a: jax.Array) -> jax.Array:
        """log |df^{-1}/da| at a. (...,)."""
        return inverse_log_det_jacobian(self.theta, a, self.slope_floor)

    def slopes(self) -> jax.Array:
        """Segment slopes (act_dim, N)."""
        return slopes(self.theta, self.slope_floor)
