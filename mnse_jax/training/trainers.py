"""`make_trainer(config)`: the trainer that the algorithm registry names for `config.algo`, built."""

from __future__ import annotations

from mnse_jax.agents import registry as algorithms
from mnse_jax.config import TrainConfig
from mnse_jax.envs.brax_base import Env
from mnse_jax.training.base import Trainer
from mnse_jax.training.off_policy import make_off_policy_trainer
from mnse_jax.training.on_policy import make_on_policy_trainer

_FACTORIES = {"off_policy": make_off_policy_trainer, "on_policy": make_on_policy_trainer}


def make_trainer(config: TrainConfig, *, env: Env | None = None, eval_env: Env | None = None) -> Trainer:
    """The environments, the agent and the pure training functions of `config`, by its algorithm's trainer.

    `env` / `eval_env` replace the environments built from `config` (e.g. one auto-resetting env for both).
    """
    return _FACTORIES[algorithms.get(config.algo).trainer](config, env=env, eval_env=eval_env)
