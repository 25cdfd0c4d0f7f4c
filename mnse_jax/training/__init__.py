"""Training: the pure per-seed trainers, their compiled programs and the host loop.

Layers, each importing only those below it: `base` (the `Trainer` interface, the env loop's state and episode
bookkeeping, the chunk scan) and `evaluate`; the trainers `off_policy` (SAC, MNSE, TD3, NovelD, MinRed) and
`on_policy` (PPO); `programs` (vmapped over runs, jitted, compiled ahead); `loop` (the host loop `run`).

`make_trainer(config)` picks the trainer that the algorithm registry names for `config.algo`. Everything here is
imported lazily, so importing this package loads no jax.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from mnse_jax import algorithms

if TYPE_CHECKING:
    from brax.envs.base import Env

    from mnse_jax.config import TrainConfig
    from mnse_jax.training.base import Trainer

_TRAINERS = {
    "off_policy": ("mnse_jax.training.off_policy", "make_off_policy_trainer"),
    "on_policy": ("mnse_jax.training.on_policy", "make_ppo_trainer"),
}
_LAZY = {
    "Trainer": ("mnse_jax.training.base", "Trainer"),
    "TrainState": ("mnse_jax.training.off_policy", "TrainState"),
    "run": ("mnse_jax.training.loop", "run"),
    "RunResult": ("mnse_jax.training.loop", "RunResult"),
}

__all__ = ["make_trainer", *_LAZY]


def make_trainer(config: TrainConfig, *, env: Env | None = None, eval_env: Env | None = None) -> Trainer:
    """The environments, the agent and the pure training functions of `config`, by its algorithm's trainer.

    `env` / `eval_env` replace the environments built from `config` (e.g. one auto-resetting env for both).
    """
    module, factory = _TRAINERS[algorithms.get(config.algo).trainer]
    return getattr(importlib.import_module(module), factory)(config, env=env, eval_env=eval_env)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'mnse_jax.training' has no attribute {name!r}")
