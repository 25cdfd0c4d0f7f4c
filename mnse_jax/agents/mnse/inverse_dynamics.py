"""Binned inverse dynamics model p_inv(e | s, s') (paper Sec. 5.3, App. E; trained with Eq. 11).

Each inner-action dimension is discretised into M equal bins of [-1, 1] (the paper's bins [(j-1)/M, j/M]
of [0, 1], mapped affinely) and predicted by an independent categorical distribution, so

    log p_inv(e | s, s') = sum_d log softmax(logits_d)[bin_d(e_d)]  <= 0.

This is a log probability MASS of the bin, not a log density: a density of the bin-uniform model would be
larger by -log(2 / M) per dimension. The paper's argument that the gap term is <= 0 (Sec. 5.2) needs the
mass version; see docs/mnse.md.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np


def bin_edges(n_bins: int) -> jax.Array:
    """The M + 1 bin edges -1 + 2 j / M, each the float32 nearest the exact value. (M + 1,)."""
    if n_bins < 1:
        raise ValueError(f"n_bins must be >= 1, got {n_bins}")
    return jnp.asarray((2.0 * np.arange(n_bins + 1) / n_bins - 1.0).astype(np.float32))


def bin_index(e: jax.Array, n_bins: int) -> jax.Array:
    """Bin of each e (..., act_dim) among M equal bins of [-1, 1]. int32 (..., act_dim) in [0, M-1].

    Bins are half-open [c_j, c_{j+1}) except the last, which includes 1; e is clipped to [-1, 1].
    An exact interior edge c_j belongs to bin j (the upper one).
    """
    edges = bin_edges(n_bins)
    e = jnp.clip(e, -1.0, 1.0)
    # Count the interior edges <= e: exact at edges, unlike floor((e + 1) M / 2) in float32.
    return jnp.sum(e[..., None] >= edges[1:-1], axis=-1).astype(jnp.int32)


def _check_logits(logits: jax.Array, e: jax.Array) -> None:
    """Raise ValueError unless logits are (..., act_dim, M) and e is (..., act_dim)."""
    if logits.ndim < 2 or logits.shape[:-1] != e.shape:
        raise ValueError(f"logits must have shape e.shape + (n_bins,) = {e.shape} + (M,), got {logits.shape}")


def log_prob_per_dim(logits: jax.Array, e: jax.Array) -> jax.Array:
    """log softmax(logits_d)[bin_d(e_d)] for each dimension. (..., act_dim), all <= 0."""
    _check_logits(logits, e)
    n_bins = logits.shape[-1]
    hit = bin_index(e, n_bins)[..., None] == jnp.arange(n_bins)  # (..., act_dim, M) one-hot of e's bin
    # A masked sum, not take_along_axis: its gradient is dense and fuses with the softmax's, no scatter kernel.
    return jnp.sum(jnp.where(hit, jax.nn.log_softmax(logits, axis=-1), 0.0), axis=-1)


def log_prob(logits: jax.Array, e: jax.Array) -> jax.Array:
    """log p_inv(e | s, s') as the log mass of e's bins, summed over dimensions. (...,), <= 0."""
    return jnp.sum(log_prob_per_dim(logits, e), axis=-1)


def nll_loss(logits: jax.Array, e: jax.Array) -> jax.Array:
    """Eq. 11: mean of -log p_inv(e | s, s') over the batch. logits (B, act_dim, M), e (B, act_dim)."""
    return -jnp.mean(log_prob(logits, e))


def accuracy(logits: jax.Array, e: jax.Array) -> jax.Array:
    """Share of (row, dimension) pairs whose most likely bin is e's bin. Scalar in [0, 1]."""
    _check_logits(logits, e)
    hit = (jnp.argmax(logits, axis=-1) == bin_index(e, logits.shape[-1])).astype(jnp.float32)
    return jnp.mean(hit)


class InverseDynamics(nn.Module):
    """MLP (s, s') -> per-dimension categorical logits over M bins of the inner action. (..., act_dim, M).

    Attributes: act_dim, n_bins (M), hidden layer sizes, activation, use_diff (also feed s' - s, which makes the
    action signal easy to read off for nearly-identical consecutive states) and dtype, the layers' compute dtype
    (parameters stay float32; the logits are returned in float32, so the log-softmax is float32's).
    """

    act_dim: int
    n_bins: int = 20
    hidden: Sequence[int] = (256, 256)
    activation: Callable[[jax.Array], jax.Array] = nn.relu
    use_diff: bool = True
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, obs: jax.Array, next_obs: jax.Array) -> jax.Array:
        if obs.shape != next_obs.shape:
            raise ValueError(f"obs and next_obs must have equal shapes, got {obs.shape} and {next_obs.shape}")
        parts = [obs, next_obs, next_obs - obs] if self.use_diff else [obs, next_obs]
        h = jnp.concatenate(parts, axis=-1)  # (..., 2 or 3 * obs_dim)
        for width in self.hidden:
            h = self.activation(nn.Dense(width, dtype=self.dtype, param_dtype=jnp.float32)(h))
        out = nn.Dense(self.act_dim * self.n_bins, dtype=self.dtype, param_dtype=jnp.float32)(h)
        out = out.astype(jnp.float32)  # (..., act_dim * M)
        return out.reshape(*out.shape[:-1], self.act_dim, self.n_bins)
