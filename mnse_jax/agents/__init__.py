"""Algorithms as `Agent`s, selected by `config.algo`."""

from __future__ import annotations

import importlib

from mnse_jax.config import TrainConfig
from mnse_jax.types import Agent

# algo -> (module, factory); imported lazily so one algorithm's dependencies never load for another.
FACTORIES: dict[str, tuple[str, str]] = {
    "sac": ("mnse_jax.agents.sac", "make_sac"),
    "mnse": ("mnse_jax.agents.mnse", "make_mnse"),
    "td3": ("mnse_jax.agents.td3", "make_td3"),
    "noveld": ("mnse_jax.agents.noveld", "make_noveld"),
    "minred": ("mnse_jax.agents.minred", "make_minred"),
}


def make_agent(config: TrainConfig, obs_size: int, act_size: int) -> Agent:
    """The agent named by `config.algo`, sized for the environment."""
    if config.algo not in FACTORIES:
        raise ValueError(f"algo={config.algo!r} is not allowed; allowed: {', '.join(FACTORIES)}")
    module, factory = FACTORIES[config.algo]
    return getattr(importlib.import_module(module), factory)(config, obs_size, act_size)
