"""An on-device circular replay buffer: pure `init / add / sample` functions over one packed float32 array.

Every item (a pytree, e.g. a `Transition`) is flattened into one float32 row of `width` numbers, so inserting `B`
items is one scatter at `(pos + arange(B)) % capacity` and sampling a minibatch is one gather, not one per field.
Inside a jitted program whose state is carried by `lax.scan` (and donated at the top level) XLA performs the scatter
in place, so no insert copies the whole buffer (Brax's buffer, which also packs rows, rolls the array once full).
Fields are cast to float32 when stored and back to their dtype when read: integers are exact up to 2**24.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

PyTree = Any


class Layout(NamedTuple):
    """Where each field of one item lives in a row: static (hashable), so it is not a traced leaf."""

    treedef: Any
    shapes: tuple[tuple[int, ...], ...]
    dtypes: tuple[str, ...]

    @property
    def sizes(self) -> tuple[int, ...]:
        return tuple(math.prod(s) for s in self.shapes)

    @property
    def width(self) -> int:
        return sum(self.sizes)

    def pack(self, items: PyTree) -> jax.Array:
        """Items with leading axes `lead` -> rows (*lead, width) float32."""
        leaves = jax.tree.leaves(items)
        lead = jnp.shape(leaves[0])[: jnp.ndim(leaves[0]) - len(self.shapes[0])]
        flat = [jnp.reshape(x, (*lead, size)).astype(jnp.float32) for x, size in zip(leaves, self.sizes, strict=True)]
        return jnp.concatenate(flat, axis=-1)

    def unpack(self, rows: jax.Array) -> PyTree:
        """Rows (*lead, width) -> items with those leading axes, each field in its own shape and dtype."""
        lead, leaves, start = rows.shape[:-1], [], 0
        for shape, size, dtype in zip(self.shapes, self.sizes, self.dtypes, strict=True):
            leaves.append(jnp.reshape(rows[..., start : start + size], (*lead, *shape)).astype(dtype))
            start += size
        return jax.tree.unflatten(self.treedef, leaves)


@struct.dataclass
class ReplayBuffer:
    """Packed rows with a leading `capacity` axis, the next write position and the filled size."""

    rows: jax.Array  # (capacity, width) float32: every field of one item in one row
    position: jax.Array  # () int32: next row to write
    size: jax.Array  # () int32: rows filled, <= capacity
    layout: Layout = struct.field(pytree_node=False)

    @property
    def capacity(self) -> int:
        return self.rows.shape[-2]

    @property
    def data(self) -> PyTree:
        """Every stored row unpacked into fields, each (..., capacity, *field shape): for inspection and tests."""
        return self.layout.unpack(self.rows)


def init(example: PyTree, capacity: int) -> ReplayBuffer:
    """Empty buffer shaped after one unbatched `example` item (arrays or ShapeDtypeStructs)."""
    if capacity < 1:
        raise ValueError(f"buffer capacity={capacity} is invalid; allowed: a positive integer")
    leaves, treedef = jax.tree.flatten(example)
    if not leaves:
        raise ValueError("buffer example has no array fields; allowed: a pytree with at least one array")
    layout = Layout(
        treedef=treedef,
        shapes=tuple(tuple(jnp.shape(x)) for x in leaves),
        dtypes=tuple(np.dtype(jnp.result_type(x)).name for x in leaves),
    )
    rows = jnp.zeros((capacity, layout.width), jnp.float32)
    return ReplayBuffer(rows=rows, position=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32), layout=layout)


def add(buffer: ReplayBuffer, batch: PyTree) -> ReplayBuffer:
    """Write the `B` items of `batch` (leading axis B) at the write position, wrapping around."""
    n = jax.tree.leaves(batch)[0].shape[0]
    capacity = buffer.capacity
    if n > capacity:
        raise ValueError(f"batch of {n} items does not fit a buffer of capacity {capacity}")
    chex.assert_tree_shape_prefix(batch, (n,))
    idx = (buffer.position + jnp.arange(n, dtype=jnp.int32)) % capacity  # (B,)
    rows = buffer.rows.at[idx].set(buffer.layout.pack(batch), unique_indices=True)  # one scatter of (B, width)
    return buffer.replace(
        rows=rows,
        position=(buffer.position + n) % capacity,
        size=jnp.minimum(buffer.size + n, capacity),
    )


def sample(buffer: ReplayBuffer, key: jax.Array, batch_size: int) -> PyTree:
    """`batch_size` items drawn uniformly with replacement from the filled part (call only when size > 0)."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    return buffer.layout.unpack(buffer.rows[idx])  # one gather of (batch_size, width)
