"""Our SAC against Brax's `brax.training.agents.sac.train` on MJX ant, matched settings, one process, one device.

    python -m experiments.sac_vs_brax --out results/ant_sac_vs_brax --steps 1000000

Writes, under --out: `ours_metrics.jsonl` (our run's metrics), `brax_metrics.jsonl` (Brax's progress_fn records,
appended as they arrive), and `summary.json` (provenance, settings, env steps/s, final returns). Run
`python -m experiments.plot_results` on the folder for the comparison figure. Brax's trainer needs
`benchmarks/brax_shim.py` on jax >= 0.11.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import numpy as np

from benchmarks import brax_shim
from mnse_jax.config import TrainConfig
from mnse_jax.runner.loop import run
from mnse_jax.runner.metrics import MetricsWriter, read_metrics
from mnse_jax.runner.provenance import provenance

# Matched settings (Brax's names on the right). Brax's SAC fixes the target entropy at -0.5 |A|: we match it.
MATCHED = {
    "num_envs": 128,  # num_envs
    "batch_size": 256,  # batch_size
    "updates_per_step": 0.25,  # grad_updates_per_step = 32 per vector step of 128 envs
    "learning_starts": 10_000,  # min_replay_size
    "buffer_size": 1_000_000,  # max_replay_size
    "actor_lr": 3e-4,  # learning_rate (Brax uses one rate for all three)
    "critic_lr": 3e-4,
    "sac.alpha_lr": 3e-4,
    "gamma": 0.99,  # discounting
    "tau": 0.005,  # tau
    "reward_scale": 1.0,  # reward_scaling
    "normalize_obs": True,  # normalize_observations
    "hidden": (256, 256),  # hidden_layer_sizes (Brax's default)
    "episode_length": 1000,  # episode_length, action_repeat = 1
    "eval_episodes": 128,  # num_eval_envs, deterministic_eval = True
    "sac.target_entropy": -4.0,  # -0.5 * |A| for ant (|A| = 8), Brax's hard-coded value
}


def run_ours(out: Path, steps: int, eval_every: int, seed: int) -> dict:
    config = TrainConfig.from_preset(
        "fast",
        env="ant",
        eap=1.0,
        total_steps=steps,
        eval_every=eval_every,
        log_every=10_000,
        checkpoint_every=10 * steps,
        seed=seed,
        progress=False,
        **MATCHED,
    )
    run_dir = out / "ours"  # metrics.jsonl streams here, so a time-out keeps the finished chunks
    shutil.rmtree(run_dir, ignore_errors=True)
    start = time.perf_counter()
    run(config, run_dir=run_dir)
    wall = time.perf_counter() - start
    shutil.copy(run_dir / "metrics.jsonl", out / "ours_metrics.jsonl")
    records = read_metrics(run_dir / "metrics.jsonl")
    evals = [r for r in records if "eval/episode_return" in r]
    sps = [r["env_steps_per_s"] for r in records[1:]]  # the first chunk includes compilation
    return {
        "wall_s": wall,
        "first_chunk_s": records[0]["time_s"],
        "env_steps_per_s_median": float(np.median(sps)) if sps else None,
        "final_eval_return": evals[-1]["eval/episode_return"],
        "env_steps": records[-1]["env_steps"],
        "eval_curve": [[r["env_steps"], r["eval/episode_return"]] for r in evals],
    }


def run_brax(out: Path, steps: int, num_evals: int, seed: int) -> dict:
    shim_needed = brax_shim.install()
    from brax import envs
    from brax.training.agents.sac import train as brax_sac

    env = envs.get_environment("ant", backend="mjx")
    start = time.perf_counter()
    records: list[dict] = []
    with MetricsWriter(out / "brax_metrics.jsonl") as writer:

        def progress(num_steps: int, metrics: dict) -> None:
            record = {
                "env_steps": int(num_steps),
                "time_s": time.perf_counter() - start,
                **{k: float(v) for k, v in metrics.items() if np.ndim(v) == 0},
            }
            records.append(record)
            writer.write(record)
            print(
                f"brax {num_steps:>9d} steps  eval {record.get('eval/episode_reward', float('nan')):8.1f}  "
                f"{record['time_s']:6.0f}s",
                flush=True,
            )

        brax_sac.train(
            environment=env,
            num_timesteps=steps,
            episode_length=MATCHED["episode_length"],
            action_repeat=1,
            num_envs=MATCHED["num_envs"],
            num_eval_envs=MATCHED["eval_episodes"],
            learning_rate=MATCHED["actor_lr"],
            discounting=MATCHED["gamma"],
            seed=seed,
            batch_size=MATCHED["batch_size"],
            num_evals=num_evals,
            normalize_observations=MATCHED["normalize_obs"],
            reward_scaling=MATCHED["reward_scale"],
            tau=MATCHED["tau"],
            min_replay_size=MATCHED["learning_starts"],
            max_replay_size=MATCHED["buffer_size"],
            grad_updates_per_step=int(MATCHED["num_envs"] * MATCHED["updates_per_step"]),
            deterministic_eval=True,
            progress_fn=progress,
        )
    wall = time.perf_counter() - start
    sps = [r["training/sps"] for r in records if "training/sps" in r]
    return {
        "shim_used": shim_needed,
        "wall_s": wall,
        "first_eval_s": records[0]["time_s"] if records else None,
        "env_steps_per_s_median": float(np.median(sps)) if sps else None,
        "final_eval_return": records[-1].get("eval/episode_reward") if records else None,
        "env_steps": records[-1]["env_steps"] if records else None,
        "eval_curve": [[r["env_steps"], r.get("eval/episode_reward")] for r in records],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--eval-every", type=int, default=50_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip-brax", action="store_true")
    parser.add_argument("--skip-ours", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {
        "provenance": provenance(),
        "matched_settings": MATCHED,
        "steps": args.steps,
    }
    path = args.out / "summary.json"
    if not args.skip_ours:
        summary["ours"] = run_ours(args.out, args.steps, args.eval_every, args.seed)
        path.write_text(json.dumps(summary, indent=2))
        print("ours:", {k: v for k, v in summary["ours"].items() if k != "eval_curve"}, flush=True)
    if not args.skip_brax:
        summary["brax"] = run_brax(args.out, args.steps, args.steps // args.eval_every + 1, args.seed)
        print("brax:", {k: v for k, v in summary["brax"].items() if k != "eval_curve"}, flush=True)
    ours, brax = summary.get("ours", {}), summary.get("brax", {})
    if ours.get("env_steps_per_s_median") and brax.get("env_steps_per_s_median"):
        summary["speed_ratio_ours_over_brax"] = ours["env_steps_per_s_median"] / brax["env_steps_per_s_median"]
    path.write_text(json.dumps(summary, indent=2))
    print(json.dumps({k: v for k, v in summary.items() if k not in ("ours", "brax")}, indent=2))


if __name__ == "__main__":
    main()
