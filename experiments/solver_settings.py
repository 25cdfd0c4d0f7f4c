"""Effect of MuJoCo's solver settings on returns and speed: Brax's per-env default vs a cheaper setting.

    python experiments/solver_settings.py --out results/solver_settings --envs halfcheetah,hopper,walker2d \
        --settings default,1x4 --seeds 2 --steps 300000

Brax leaves halfcheetah/hopper/walker2d on MuJoCo's default solver (4 iterations, 50 line-search iterations)
while ant and humanoid use 1 and 4. Each (env, setting) pair trains SAC with `seeds` vmapped seeds; the summary
records final eval returns and training env steps/s, so the default documented in docs/environments.md can be
chosen on evidence. A setting is `default` or `<iterations>x<ls_iterations>`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_algos import final_values

from mnse_jax.cli import parse_args
from mnse_jax.metrics import read_metrics
from mnse_jax.run import run


def solver_overrides(setting: str) -> list[str]:
    if setting == "default":
        return []
    iterations, _, ls = setting.partition("x")
    return [f"solver_iterations={int(iterations)}", f"ls_iterations={int(ls)}"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--envs", default="halfcheetah,hopper,walker2d")
    parser.add_argument("--settings", default="default,1x4")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("overrides", nargs="*", help="extra key=value TrainConfig overrides")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    summary: dict = {
        "command": " ".join(sys.argv),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "device": str(jax.devices()[0].device_kind),
        "jax": jax.__version__,
        "runs": {},
    }
    for env in args.envs.split(","):
        for setting in args.settings.split(","):
            name = f"{env}_{setting}"
            config = parse_args(
                [
                    f"env={env}",
                    "actuator=none",
                    f"seeds={args.seeds}",
                    f"total_steps={args.steps}",
                    "progress=false",
                    f"checkpoint_every={10 * args.steps}",
                    *solver_overrides(setting),
                    *args.overrides,
                ]
            )
            start = time.perf_counter()
            run(config, run_dir=args.out / name)
            records = read_metrics(args.out / name / "metrics.jsonl")
            sps = [r["env_steps_per_s"] for r in records[1:]]
            summary["runs"][name] = {
                "env": env,
                "setting": setting,
                "wall_s": time.perf_counter() - start,
                "aggregate_env_steps_per_s_median": float(np.median(sps)) if sps else None,
                "final_eval_return": final_values(records, "eval/episode_return"),
            }
            (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
            print(name, json.dumps(summary["runs"][name]), flush=True)


if __name__ == "__main__":
    main()
