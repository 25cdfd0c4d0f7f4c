"""Running mean / variance of observations (parallel Welford update), applied when acting and when learning."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

STD_EPS = 1e-6


@struct.dataclass
class RunningStats:
    """Count, mean and sum of squared deviations of everything seen so far."""

    count: jax.Array  # () float32
    mean: jax.Array  # (obs_dim,)
    m2: jax.Array  # (obs_dim,)

    @property
    def std(self) -> jax.Array:
        return jnp.sqrt(self.m2 / jnp.maximum(self.count, 1.0)) + STD_EPS


def init(obs_dim: int) -> RunningStats:
    """Statistics of nothing: normalizing with them is the identity."""
    return RunningStats(jnp.zeros(()), jnp.zeros((obs_dim,)), jnp.zeros((obs_dim,)))


def update(stats: RunningStats, batch: jax.Array) -> RunningStats:
    """Merge a batch (B, obs_dim) into the statistics (Chan et al.'s parallel algorithm)."""
    n = jnp.asarray(batch.shape[0], jnp.float32)
    b_mean = jnp.mean(batch, axis=0)
    b_m2 = jnp.sum((batch - b_mean) ** 2, axis=0)
    total = stats.count + n
    delta = b_mean - stats.mean
    mean = stats.mean + delta * n / total
    m2 = stats.m2 + b_m2 + delta**2 * stats.count * n / total
    return RunningStats(total, mean, m2)


def normalize(stats: RunningStats, obs: jax.Array, enabled: bool = True) -> jax.Array:
    """(obs - mean) / std; the identity until the first update, or when `enabled` is False."""
    if not enabled:
        return obs
    std = jnp.where(stats.count > 0, stats.std, 1.0)
    return (obs - stats.mean) / std
