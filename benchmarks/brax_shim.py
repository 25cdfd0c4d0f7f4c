"""SHIM — only for running *Brax's own* SAC trainer as a baseline on jax >= 0.11.

Brax 0.14.2's `brax.training` calls `jax.device_put_replicated`, which jax 0.11 removed. `install()` puts back a
minimal equivalent (stack the value once per device and shard the stack over the devices). mnse_jax itself never
calls this or any other removed API; only the Brax baselines in `benchmarks/` import this module.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np


def _device_put_replicated(value: Any, devices: list[Any]) -> Any:
    mesh = jax.sharding.Mesh(np.asarray(devices), ("replica",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("replica"))
    return jax.tree.map(lambda x: jax.device_put(jnp.stack([jnp.asarray(x)] * len(devices)), sharding), value)


def install() -> bool:
    """Add `jax.device_put_replicated` if this jax lacks it; returns whether the shim was needed."""
    if hasattr(jax, "device_put_replicated"):
        return False
    jax.device_put_replicated = _device_put_replicated  # type: ignore[attr-defined]
    return True
