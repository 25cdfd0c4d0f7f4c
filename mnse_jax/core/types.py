"""Shared data types: the stored transition and the agent interface every algorithm implements.

`make_agent` of every algorithm returns an `Agent`; an on-policy algorithm's is an `OnPolicyAgent`, an `Agent` plus
what the rollout trainer (`training.on_policy`) reads: its schedule, its value head and its advantage estimate.
"""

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
    """An algorithm as pure functions; the trainer owns environments, buffer or rollouts, and normalization.

    Observations given to `act`, `mode` and `update` are already normalized (any clip of them is the networks').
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
    cycle: tuple[Callable[[PyTree, Transition, jax.Array], tuple[PyTree, Metrics]], ...] = ()
    """updates applied in turn, each on its own minibatch; empty: `update` every time (the off-policy trainer)."""

    @property
    def update_cycle(self) -> tuple[Callable[[PyTree, Transition, jax.Array], tuple[PyTree, Metrics]], ...]:
        """The updates applied in turn: `cycle`, or `update` alone."""
        return self.cycle or (self.update,)


Advantages = Callable[[Transition, jax.Array, jax.Array], tuple[jax.Array, jax.Array]]
"""(rollout (T, E), V(obs) (T, E), V(next_obs) (T, E)) -> (advantage (T, E), value target (T, E)).

The rollout's `extras["done"]` (T, E) is 1 where an episode ended (termination or time limit) and `discount` 0 only
at a termination, so the estimate can bootstrap a truncated step from V(next_obs)."""


@dataclass(frozen=True, kw_only=True)
class OnPolicyAgent(Agent):
    """An on-policy algorithm: an `Agent` whose `update` is one minibatch step on a rollout, plus what the rollout
    trainer needs to collect and prepare that rollout (`training.on_policy` reads nothing of the algorithm's config).

    The minibatches that `update` gets carry in `extras` the action's own extras, `done`, `value`, `next_value`,
    `advantage` and `return` (all (B,)).
    """

    unroll_length: int
    """Vector steps per rollout; the same value as the registry line's `unroll` (the schedule's rollout)."""
    epochs: int
    """Passes of `update` over each rollout."""
    minibatches: int
    """Minibatches per pass (they must divide num_envs * unroll_length)."""
    value: Callable[[PyTree, jax.Array], jax.Array]
    """(state, obs (..., obs_dim)) -> state value (...,), for the advantage estimate at collection time."""
    advantages: Advantages
    """The advantage estimate and value target of a rollout (GAE for PPO)."""
    normalize_reward: bool = False
    """Divide rewards by the running std of the per-env discounted return (VecNormalize's reward scaling)."""
