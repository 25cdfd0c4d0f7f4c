"""An on-device circular replay buffer: pure `init / add / sample` functions over a pytree of arrays.

Inserting writes `B` rows with one scatter at `(pos + arange(B)) % capacity`; inside a jitted program whose state
is carried by `lax.scan` (and donated at the top level) XLA performs the scatter in place, so no insert copies the
whole buffer (Brax's buffer rolls the array once full).
"""

from __future__ import annotations

from typing import Any

import chex
import jax
import jax.numpy as jnp
from flax import struct

PyTree = Any


@struct.dataclass
class ReplayBuffer:
    """Storage with a leading `capacity` axis on every leaf, the next write position and the filled size."""

    data: PyTree
    position: jax.Array  # () int32: next row to write
    size: jax.Array  # () int32: rows filled, <= capacity

    @property
    def capacity(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[0]


def init(example: PyTree, capacity: int) -> ReplayBuffer:
    """Empty buffer shaped after one unbatched `example` item (arrays or ShapeDtypeStructs)."""
    if capacity < 1:
        raise ValueError(f"buffer capacity={capacity} is invalid; allowed: a positive integer")
    data = jax.tree.map(lambda x: jnp.zeros((capacity, *jnp.shape(x)), jnp.result_type(x)), example)
    return ReplayBuffer(data=data, position=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


def add(buffer: ReplayBuffer, batch: PyTree) -> ReplayBuffer:
    """Write the `B` items of `batch` (leading axis B) at the write position, wrapping around."""
    n = jax.tree.leaves(batch)[0].shape[0]
    capacity = buffer.capacity
    if n > capacity:
        raise ValueError(f"batch of {n} items does not fit a buffer of capacity {capacity}")
    chex.assert_tree_shape_prefix(batch, (n,))
    idx = (buffer.position + jnp.arange(n, dtype=jnp.int32)) % capacity  # (B,)
    data = jax.tree.map(lambda d, x: d.at[idx].set(x.astype(d.dtype), unique_indices=True), buffer.data, batch)
    return ReplayBuffer(
        data=data,
        position=(buffer.position + n) % capacity,
        size=jnp.minimum(buffer.size + n, capacity),
    )


def sample(buffer: ReplayBuffer, key: jax.Array, batch_size: int) -> PyTree:
    """`batch_size` items drawn uniformly with replacement from the filled part (call only when size > 0)."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    return jax.tree.map(lambda d: d[idx], buffer.data)
