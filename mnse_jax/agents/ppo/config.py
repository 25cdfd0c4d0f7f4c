"""PPO's configuration section (`ppo.*` keys)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mnse_jax.config.checks import ConfigError, Section, field_help


@dataclass(frozen=True)
class PPOConfig(Section):
    """PPO (algo=ppo; docs/ppo.md). PPO also uses gamma, hidden, activation, normalize_obs and reward_scale."""

    name = "ppo"
    unroll_length: int = field_help(32, "rollout steps per environment between updates (SB3 n_steps)")
    minibatches: int = field_help(8, "minibatches per epoch; num_envs * ppo.unroll_length must divide evenly")
    epochs: int = field_help(4, "passes over each rollout (SB3 n_epochs)")
    lr: float = field_help(3e-4, "learning rate of the policy and value networks (one Adam)")
    clip: float = field_help(0.2, "clip range epsilon of the probability ratio")
    value_clip: float | None = field_help(None, "clip of the value change per update (PPO2); null = unclipped")
    gae_lambda: float = field_help(0.95, "lambda of the generalized advantage estimate")
    entropy_coef: float = field_help(0.0, "coefficient of the entropy bonus")
    value_coef: float = field_help(0.5, "coefficient of the value loss")
    max_grad_norm: float = field_help(0.5, "global gradient-norm clip")
    log_std_init: float = field_help(0.0, "initial log standard deviation of the Gaussian policy")
    normalize_reward: bool = field_help(True, "divide rewards by the running std of the discounted return")
    normalize_advantage: bool = field_help(True, "standardize advantages within each minibatch")

    def validate(self) -> None:
        self._positive("unroll_length", "minibatches", "epochs", "lr", "clip", "max_grad_norm")
        self._positive("entropy_coef", "value_coef", zero_ok=True)
        if self.value_clip is not None:
            self._positive("value_clip")
        if not 0.0 <= self.gae_lambda <= 1.0:
            raise ConfigError(f"ppo.gae_lambda={self.gae_lambda!r} is out of range; allowed: 0 <= gae_lambda <= 1")

    def fit(self, config: Any) -> None:
        rollout = config.num_envs * self.unroll_length
        if rollout % self.minibatches:
            raise ConfigError(
                f"ppo.minibatches={self.minibatches!r} does not divide num_envs * ppo.unroll_length = {rollout}; "
                "allowed: a divisor"
            )


def unroll_length(config: Any) -> int:
    """Vector steps per rollout of `config` (its `ppo.unroll_length`): PPO's registry line and its agent read it."""
    return config.ppo.unroll_length
