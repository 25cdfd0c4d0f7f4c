"""Algorithms as `Agent`s, selected by `config.algo`."""

from __future__ import annotations

from mnse_jax.config import TrainConfig
from mnse_jax.types import Agent


def make_agent(config: TrainConfig, obs_size: int, act_size: int) -> Agent:
    """The agent named by `config.algo`, sized for the environment."""
    if config.algo == "sac":
        from mnse_jax.agents.sac import make_sac

        return make_sac(config, obs_size, act_size)
    if config.algo == "mnse":
        from mnse_jax.agents.mnse import make_mnse

        return make_mnse(config, obs_size, act_size)
    raise ValueError(f"algo={config.algo!r} is not allowed; allowed: sac, mnse")
