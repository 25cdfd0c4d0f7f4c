"""The configurations of the benchmark: ours (a preset and algorithm) and Brax's trainers with their published
settings, each optionally followed by `key=value` overrides ("sac_throughput gamma=0.99" is one configuration)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import yaml

OURS: dict[str, tuple[str, ...]] = {
    "sac_fast": ("algo=sac", "preset=fast"),
    "sac_throughput": ("algo=sac", "preset=throughput"),
    "mnse_throughput": ("algo=mnse", "preset=throughput"),
    "ppo_mjx": ("preset=ppo_mjx",),
}
"""Our configurations: `mnse_jax.train` arguments before the overrides."""

# Brax's training colab, ant (brax 0.14; `brax.training.agents.ppo.train`).
BRAX_PPO: dict[str, Any] = {
    "num_timesteps": 50_000_000,
    "reward_scaling": 10,
    "episode_length": 1000,
    "normalize_observations": True,
    "action_repeat": 1,
    "unroll_length": 5,
    "num_minibatches": 32,
    "num_updates_per_batch": 4,
    "discounting": 0.97,
    "learning_rate": 3e-4,
    "entropy_cost": 1e-2,
    "num_envs": 4096,
    "batch_size": 2048,
    "deterministic_eval": True,
}
# Brax publishes no ant SAC; these are its colab's SAC settings (hopper / walker2d), on ant.
BRAX_SAC: dict[str, Any] = {
    "num_timesteps": 20_000_000,
    "reward_scaling": 30,
    "episode_length": 1000,
    "normalize_observations": True,
    "action_repeat": 1,
    "discounting": 0.997,
    "learning_rate": 6e-4,
    "num_envs": 128,
    "batch_size": 512,
    "grad_updates_per_step": 64,
    "max_replay_size": 1_048_576,
    "min_replay_size": 8192,
    "deterministic_eval": True,
}
BRAX: dict[str, tuple[str, dict[str, Any]]] = {"brax_ppo": ("ppo", BRAX_PPO), "brax_sac": ("sac", BRAX_SAC)}
# env steps/s of the anchors on one H100 (docs/performance.md, results/ant_sac_vs_brax): their eval cadence
BRAX_SPS = {"brax_ppo": 300_000.0, "brax_sac": 4_600.0}

DEFAULT = ("sac_fast", "sac_throughput", "mnse_throughput", "ppo_mjx", "brax_ppo", "brax_sac")
ABLATIONS = (
    "sac_throughput critic_layer_norm=false",
    "sac_throughput gamma=0.99",
    "sac_throughput sac.init_alpha=1.0",
    "sac_throughput updates_per_step=0.001953125",  # 2 updates per vector step of 1024 envs
    "sac_throughput updates_per_step=0.0078125",  # 8
    "sac_throughput batch_size=2048",
)
"""The preset's choices, each undone on its own: one more configuration each (`--config`)."""


@dataclass(frozen=True)
class Spec:
    """One configuration: its base name and overrides; `label` names its runs and its row."""

    base: str
    overrides: tuple[str, ...] = ()

    @classmethod
    def parse(cls, text: str) -> Spec:
        base, *overrides = text.split()
        if base not in OURS and base not in BRAX:
            raise SystemExit(f"unknown configuration {base!r}; allowed: {', '.join([*OURS, *BRAX])}")
        for item in overrides:
            if "=" not in item:
                raise SystemExit(f"override {item!r} of {base} is not key=value")
        return cls(base, tuple(overrides))

    @property
    def label(self) -> str:
        return "+".join([self.base, *self.overrides]).replace("/", "_")

    @property
    def text(self) -> str:
        return " ".join([self.base, *self.overrides])

    @property
    def brax(self) -> bool:
        return self.base in BRAX

    def ours_args(self, env: str, common: tuple[str, ...], seed: int, chunk_steps: int) -> list[str]:
        """`mnse_jax.train` arguments of one run (the overrides last, so they win)."""
        fixed = [f"env={env}", "eap=1.0", "actuator=none", f"seed={seed}", "progress=false", "compile_cache=null"]
        fixed += ["total_steps=1000000000", f"log_every={chunk_steps}", "checkpoint_every=1000000000"]
        return [*OURS[self.base], *fixed, *common, *self.overrides]

    def brax_kwargs(self, seed: int, eval_steps: int, eval_seconds: float) -> tuple[str, dict[str, Any]]:
        """(agent, `train` keyword arguments): the published settings, the overrides, an eval cadence."""
        agent, settings = BRAX[self.base]
        kwargs = {**settings, "seed": seed}
        kwargs.update({k: yaml.safe_load(v) for k, v in (o.split("=", 1) for o in self.overrides)})
        every = min(eval_steps, max(1, int(BRAX_SPS[self.base] * eval_seconds)))
        kwargs.setdefault("num_evals", math.ceil(kwargs["num_timesteps"] / every) + 1)
        return agent, kwargs


def plan(specs: list[Spec], repeats: int, budget_s: float, gpus: int, call_s: float = 570.0) -> list[str]:
    """Which runs fit one device call (`call_s` of its 600 s left after start-up), and the command of each call:
    whole configurations per call where their repeats fit, else one configuration's seeds split over calls."""
    per_run = budget_s + 25.0  # process start, the evaluation after the budget, exit (estimate)
    per_call = int(call_s // per_run) * gpus
    head = f"{len(specs) * repeats} runs ({len(specs)} configurations x {repeats} repeats), ~{per_run:.0f} s each"
    lines = [f"{head}, {gpus} GPU(s): {per_call} runs fit one {call_s:.0f} s call"]
    if per_call == 0:
        return [*lines, f"nothing fits: lower --budget-s below {call_s - 25:.0f}"]
    calls: list[tuple[list[Spec], int, int]] = []  # (configurations, first seed, repeats)
    if repeats > per_call:
        calls = [([s], r, min(per_call, repeats - r)) for s in specs for r in range(0, repeats, per_call)]
    else:
        step = per_call // repeats
        calls = [(specs[i : i + step], 0, repeats) for i in range(0, len(specs), step)]
    gpu = f" --gpus {gpus}" if gpus > 1 else ""
    for n, (group, seed, reps) in enumerate(calls, 1):
        configs = " ".join(f'--config "{s.text}"' for s in group)
        rest = f"--repeats {reps} --seed {seed} --budget-s {budget_s:g}{gpu}"
        lines.append(f"call {n}: python -m benchmarks.time_to_return {configs} {rest}")
    lines.append("planned ablations (add each with --config): " + "; ".join(repr(a) for a in ABLATIONS))
    return lines
