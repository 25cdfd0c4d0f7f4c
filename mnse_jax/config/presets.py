"""Hyper-parameter presets: named sets of `TrainConfig` overrides, applied before the user's `key=value`s.

Top-level keys are flat; a section's keys sit in a dict under the section's name (`"ppo": {"clip": 0.3}`). A preset
applies only the sections that the chosen algorithm reads (`preset_values`), so `smoke`'s MNSE widths do not touch
SAC. A preset that fits only some algorithms lists them in `FITS`; `config.validate` rejects it with another.
"""

from __future__ import annotations

from typing import Any

from mnse_jax.agents.registry import ALGO_NAMES, get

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
        "tau": 0.005,
        "gamma": 0.99,
        "activation": "relu",
        "hidden": (256, 256),
        "normalize_obs": False,
        "log_every": 5_000,
        "sac": {"alpha_lr": 3e-4},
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
        "hidden": (64, 64),
        "total_steps": 12_000,
        "log_every": 2_000,
        "eval_every": 4_000,
        "checkpoint_every": 4_000,
        "episode_length": 100,
        "sac": {"alpha_lr": 1e-3},
        "mnse": {"inverse_hidden": (64, 64)},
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
        "log_every": 5_000,
        "td3": {
            "exploration_noise": 0.1,
            "target_noise": 0.2,
            "target_noise_clip": 0.5,
            "policy_delay": 2,
        },
    },
    # --- PPO. RL Baselines3 Zoo's Ant-v3 PPO (SB3 defaults + VecNormalize; docs/ppo.md); it sets algo=ppo.
    "ppo_paper": {
        "algo": "ppo",
        "num_envs": 1,
        "gamma": 0.99,
        "hidden": (64, 64),
        "activation": "tanh",
        "normalize_obs": True,
        "log_every": 10_240,
        "eval_every": 51_200,
        "checkpoint_every": 102_400,
        "ppo": {
            "unroll_length": 2048,
            "minibatches": 32,
            "epochs": 10,
            "lr": 3e-4,
            "clip": 0.2,
            "value_clip": None,
            "gae_lambda": 0.95,
            "entropy_coef": 0.0,
            "value_coef": 0.5,
            "max_grad_norm": 0.5,
            "log_std_init": 0.0,
            "normalize_reward": True,
        },
    },
    # Massively parallel MJX PPO in the spirit of Brax's Ant settings: thousands of envs, short rollouts, with
    # VecNormalize-style reward scaling (Brax's reward_scaling=10 unnormalized starved the policy; docs/ppo.md).
    "ppo_mjx": {
        "algo": "ppo",
        "num_envs": 4096,
        "reward_scale": 1.0,
        "gamma": 0.97,
        "hidden": (256, 256, 256),
        "activation": "silu",
        "normalize_obs": True,
        "total_steps": 50_000_000,
        "log_every": 655_360,
        "eval_every": 3_276_800,
        "checkpoint_every": 6_553_600,
        "ppo": {
            "unroll_length": 16,
            "minibatches": 8,
            "epochs": 4,
            "lr": 3e-4,
            "clip": 0.3,
            "gae_lambda": 0.95,
            "entropy_coef": 1e-2,
            "max_grad_norm": 0.5,
            "log_std_init": -0.5,
            "normalize_reward": True,
        },
    },
    # High-throughput SAC/MNSE on MJX (the FastSAC / FastTD3 regime): many envs, large batches, a few updates
    # per vector step (4 x 8192 per 1024 env steps), gamma 0.97, a small initial temperature and LayerNorm in the
    # critics. Each choice is an ablation of `python -m benchmarks.time_to_return --plan`; none is measured yet.
    "throughput": {
        "num_envs": 1024,
        "batch_size": 8192,
        "updates_per_step": 4 / 1024,  # 4 updates per vector step of 1024 envs (set it with num_envs)
        "learning_starts": 32_768,
        "buffer_size": 1_000_000,
        "gamma": 0.97,
        "critic_layer_norm": True,
        "total_steps": 20_000_000,
        "log_every": 102_400,
        "eval_every": 1_024_000,
        "checkpoint_every": 2_048_000,
        "sac": {"init_alpha": 0.001},
    },
}

FITS: dict[str, tuple[str, ...]] = {
    "paper": tuple(a for a in ALGO_NAMES if a != "td3"),  # SAC's Appendix E; TD3 has td3_paper
    "td3_paper": ("td3",),
    "ppo_paper": ("ppo",),
    "ppo_mjx": ("ppo",),
    "throughput": ("sac", "mnse"),  # SAC and SAC + map + inverse dynamics; the others are not tuned for it
}
"""Preset -> the algorithms it fits (a preset not listed fits every algorithm)."""


def preset_algos(name: str) -> tuple[str, ...]:
    """The algorithms that preset `name` fits."""
    return FITS.get(name, ALGO_NAMES)


def preset_values(name: str, algo: str) -> dict[str, Any]:
    """Preset `name`'s top-level keys and the sections that `algo` reads (the others do not apply to it)."""
    used = get(algo).sections if algo in ALGO_NAMES else ()
    return {k: v for k, v in PRESETS[name].items() if not isinstance(v, dict) or k in used}
