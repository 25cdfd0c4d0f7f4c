"""Shared data types: the stored transition and the agent interface every algorithm implements."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
from flax import struct

PyTree = Any
Metrics = dict[str, jax.Array]


@struct.dataclass
class Transition:
    """One environment step as stored in the replay buffer (leading batch axes on every field)."""

    obs: jax.Array  # (..., obs_dim) raw observation s_t
    action: jax.Array  # (..., act_dim) environment action a_t in [-1, 1], before the actuator nonlinearity
    reward: jax.Array  # (...,)
    discount: jax.Array  # (...,) 0 where s_{t+1} is terminal, 1 otherwise (a time-limit truncation keeps 1)
    next_obs: jax.Array  # (..., obs_dim) the true s_{t+1}, never the auto-reset observation
    extras: dict[str, jax.Array]  # algorithm-specific per-step data, e.g. MNSE's inner action e_t


@dataclass(frozen=True)
class Agent:
    """An off-policy algorithm as pure functions; the trainer owns environments, buffer and normalization.

    Observations given to `act`, `mode` and `update` are already normalized.
    """

    init: Callable[[jax.Array], PyTree]
    """key -> agent state (parameters and optimizer states)."""
    act: Callable[[PyTree, jax.Array, jax.Array], tuple[jax.Array, dict[str, jax.Array]]]
    """(state, obs (B, obs_dim), key) -> (stochastic environment action (B, act_dim), extras to store)."""
    mode: Callable[[PyTree, jax.Array], jax.Array]
    """(state, obs (B, obs_dim)) -> deterministic environment action (B, act_dim), for evaluation."""
    random_act: Callable[[PyTree, jax.Array, int], tuple[jax.Array, dict[str, jax.Array]]]
    """(state, key, B) -> uniform random environment action and its extras, used before learning starts."""
    update: Callable[[PyTree, Transition, jax.Array], tuple[PyTree, Metrics]]
    """(state, normalized batch, key) -> (new state, scalar metrics): one gradient step of every part."""
