"""Hyper-parameter presets: named sets of `TrainConfig` overrides, applied before the user's `key=value`s.

A preset that names an `algo` belongs to that algorithm; `config.validate` rejects it with another one.
"""

from __future__ import annotations

from typing import Any

PRESETS: dict[str, dict[str, Any]] = {
    # Vectorized default: many environments, few updates per environment step.
    "fast": {},
    # Appendix E of the paper (RL Baselines3 Zoo SAC): one environment, one update per step.
    "paper": {
        "num_envs": 1,
        "batch_size": 64,
        "buffer_size": 1_000_000,
        "learning_starts": 100_000,
        "updates_per_step": 1.0,
        "actor_lr": 3e-4,
        "critic_lr": 3e-4,
        "alpha_lr": 3e-4,
        "tau": 0.005,
        "gamma": 0.99,
        "activation": "relu",
        "hidden": (256, 256),
        "normalize_obs": False,
        "log_every": 5_000,
    },
    # Seconds on a CPU: for tests and first trials on the tiny environments.
    "smoke": {
        "num_envs": 16,
        "batch_size": 128,
        "buffer_size": 100_000,
        "learning_starts": 1_000,
        "updates_per_step": 0.5,
        "actor_lr": 1e-3,
        "critic_lr": 1e-3,
        "alpha_lr": 1e-3,
        "hidden": (64, 64),
        "inverse_hidden": (64, 64),
        "total_steps": 12_000,
        "log_every": 2_000,
        "eval_every": 4_000,
        "checkpoint_every": 4_000,
        "episode_length": 100,
    },
    # RL Baselines3 Zoo's TD3 for MuJoCo (SB3 defaults, learning starts 1e4, noise 0.1); it sets algo=td3.
    "td3_paper": {
        "algo": "td3",
        "num_envs": 1,
        "batch_size": 256,
        "buffer_size": 1_000_000,
        "learning_starts": 10_000,
        "updates_per_step": 1.0,
        "actor_lr": 1e-3,
        "critic_lr": 1e-3,
        "tau": 0.005,
        "gamma": 0.99,
        "activation": "relu",
        "hidden": (400, 300),
        "normalize_obs": False,
        "exploration_noise": 0.1,
        "target_noise": 0.2,
        "target_noise_clip": 0.5,
        "policy_delay": 2,
        "log_every": 5_000,
    },
    # --- PPO. RL Baselines3 Zoo's Ant-v3 PPO (SB3 defaults + VecNormalize; docs/ppo.md); it sets algo=ppo.
    "ppo_paper": {
        "algo": "ppo",
        "num_envs": 1,
        "ppo_unroll_length": 2048,
        "ppo_minibatches": 32,
        "ppo_epochs": 10,
        "ppo_lr": 3e-4,
        "ppo_clip": 0.2,
        "ppo_value_clip": None,
        "ppo_gae_lambda": 0.95,
        "ppo_entropy_coef": 0.0,
        "ppo_value_coef": 0.5,
        "ppo_max_grad_norm": 0.5,
        "ppo_log_std_init": 0.0,
        "ppo_normalize_reward": True,
        "gamma": 0.99,
        "hidden": (64, 64),
        "activation": "tanh",
        "normalize_obs": True,
        "log_every": 10_240,
        "eval_every": 51_200,
        "checkpoint_every": 102_400,
    },
    # Massively parallel MJX PPO in the spirit of Brax's Ant settings: thousands of envs, short rollouts, with
    # VecNormalize-style reward scaling (Brax's reward_scaling=10 unnormalized starved the policy; docs/ppo.md).
    "ppo_mjx": {
        "algo": "ppo",
        "num_envs": 4096,
        "ppo_unroll_length": 16,
        "ppo_minibatches": 8,
        "ppo_epochs": 4,
        "ppo_lr": 3e-4,
        "ppo_clip": 0.3,
        "ppo_gae_lambda": 0.95,
        "ppo_entropy_coef": 1e-2,
        "ppo_max_grad_norm": 0.5,
        "ppo_log_std_init": -0.5,
        "ppo_normalize_reward": True,
        "reward_scale": 1.0,
        "gamma": 0.97,
        "hidden": (256, 256, 256),
        "activation": "silu",
        "normalize_obs": True,
        "total_steps": 50_000_000,
        "log_every": 655_360,
        "eval_every": 3_276_800,
        "checkpoint_every": 6_553_600,
    },
}
