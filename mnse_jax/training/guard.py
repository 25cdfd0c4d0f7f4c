"""The finite check: which quantities of a chunk are NaN or infinite, computed inside the compiled chunk program.

In the program, `finite_report(summary, state)` adds one boolean flag `nonfinite/<name>` per checked quantity to a
chunk's summary (the chunk's `summarize_chunk` calls it): every floating metric of the chunk (losses, alpha,
entropy, ...), the return and success rate over the episodes that finished in it (not flagged when no episode
finished), the return of each environment's running episode, and every floating leaf of the agent's state
(parameters, target networks, optimizer states), grouped by the agent state's top-level field as `params/<field>`.
The flags travel with the metrics the host already fetches, so the check costs no extra transfer and no host
round trip per update.

On the host, `mnse_jax.runner.diverged` reads the flags back out of the metrics row.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp

from mnse_jax.core.types import Metrics

FLAG = "nonfinite/"
RETURN, EPISODES = "train/episode_return", "train/episodes"
PER_EPISODE = (RETURN, "train/success_rate")
"""Means over the episodes that finished in a chunk: NaN (shown as null) when none finished, not a divergence."""


def _all_finite(leaves: list[jax.Array]) -> jax.Array:
    floats = [x for x in leaves if jnp.issubdtype(x.dtype, jnp.inexact)]
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in floats])) if floats else jnp.array(True)


def finite_report(summary: Metrics, state: Any) -> Metrics:
    """`{"nonfinite/<name>": () bool}` for the chunk's metrics, returns and agent-state fields (True: diverged).

    `state` needs `agent` (a pytree) and `episode_return` (num_envs,), as every trainer's state has.
    """
    flags: Metrics = {}
    for name, value in summary.items():
        if name not in PER_EPISODE and jnp.issubdtype(value.dtype, jnp.inexact):
            flags[FLAG + name] = ~_all_finite([value])
    for name in PER_EPISODE:  # NaN without a finished episode is "no episode", not divergence
        if name in summary:
            flags[FLAG + name] = (summary[EPISODES] > 0) & ~jnp.isfinite(summary[name])
    flags[FLAG + "train/running_return"] = ~_all_finite([state.episode_return])
    agent = state.agent
    if dataclasses.is_dataclass(agent):
        fields = {f.name: getattr(agent, f.name) for f in dataclasses.fields(agent)}
    else:
        fields = dict(agent) if isinstance(agent, Mapping) else {"agent": agent}
    for field, subtree in fields.items():
        leaves = jax.tree.leaves(subtree)
        if leaves:
            flags[FLAG + "params/" + field] = ~_all_finite(leaves)
    return flags
