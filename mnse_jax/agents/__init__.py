"""Algorithms as `Agent`s, selected by `config.algo` through the registry (`mnse_jax.algorithms`)."""

from __future__ import annotations

from mnse_jax import algorithms
from mnse_jax.config import TrainConfig
from mnse_jax.types import Agent


def make_agent(config: TrainConfig, obs_size: int, act_size: int) -> Agent:
    """The agent named by `config.algo`, sized for the environment (imported only when used)."""
    algorithm = algorithms.get(config.algo)
    if algorithm.trainer != "off_policy":
        raise ValueError(f"algo={config.algo!r} has no off-policy agent; allowed: {', '.join(_off_policy())}")
    return algorithm.load("agent")(config, obs_size, act_size)


def _off_policy() -> list[str]:
    return [a.name for a in algorithms.ALGORITHMS.values() if a.trainer == "off_policy"]
