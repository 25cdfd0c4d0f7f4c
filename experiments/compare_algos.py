"""Several algorithms on one environment, each with K vmapped seeds, in one process; JSON for the record.

    python experiments/compare_algos.py --out results/ant_eap0.4 --env ant --actuator saturation --eap 0.4 \
        --algos sac,mnse --seeds 3 --steps 1000000

Writes under --out: `<algo>/` run directories (metrics.jsonl streamed as chunks finish) and
`summary.json` (command, date, device, versions, config per algorithm, wall time, median env steps/s, and final
evaluation return / next-state entropy per seed with rliable-style aggregates). Extra `key=value` arguments after
`--` go to every run's TrainConfig (e.g. `-- learning_starts=5000`).
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import sys
import time
from pathlib import Path

import jax
import numpy as np

from mnse_jax.cli import parse_args
from mnse_jax.metrics import read_metrics
from mnse_jax.run import run
from mnse_jax.stats import summarize


def final_values(records: list[dict], key: str) -> list[float]:
    evals = [r for r in records if key in r]
    if not evals:
        return []
    return np.atleast_1d(np.asarray(evals[-1][key], dtype=float)).tolist()


def header() -> dict:
    """What every result JSON records about how and where it was made."""
    return {
        "command": " ".join(sys.argv),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "device": str(jax.devices()[0].device_kind),
        "versions": {"jax": jax.__version__, "python": platform.python_version()},
        "runs": {},
    }


def train_and_summarize(args: list[str], run_dir: Path) -> dict:
    """Train the `key=value` configuration into a fresh `run_dir`; final evaluation and throughput."""
    config = parse_args(["progress=false", *args])
    shutil.rmtree(run_dir, ignore_errors=True)  # metrics.jsonl streams here, so a time-out keeps finished chunks
    start = time.perf_counter()
    run(config, run_dir=run_dir)
    wall = time.perf_counter() - start
    records = read_metrics(run_dir / "metrics.jsonl")
    returns = final_values(records, "eval/episode_return")
    sps = [r["env_steps_per_s"] for r in records[1:]]  # the first chunk includes compilation
    return {
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(config).items()},
        "wall_s": wall,
        "first_chunk_s": records[0]["time_s"],
        "aggregate_env_steps_per_s_median": float(np.median(sps)) if sps else None,
        "env_steps_per_seed": records[-1]["env_steps"],
        "final_eval_return": returns,
        "final_eval_return_summary": summarize(returns) if len(returns) > 1 else None,
        "final_next_state_entropy": final_values(records, "eval/next_state_entropy"),
        "final_redundant_fraction": final_values(records, "eval/redundant_fraction"),
    }


def record(summary: dict, name: str, result: dict, out: Path) -> None:
    """Add one run to the summary, rewrite summary.json, print a one-line brief."""
    summary["runs"][name] = result
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(name, json.dumps({k: v for k, v in result.items() if k != "config"}), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--env", default="ant")
    parser.add_argument("--actuator", default="default")
    parser.add_argument("--eap", type=float, default=1.0)
    parser.add_argument("--algos", default="sac,mnse")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("overrides", nargs="*", help="extra key=value TrainConfig overrides")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    summary = header()
    for algo in args.algos.split(","):
        keys = [
            f"env={args.env}",
            f"actuator={args.actuator}",
            f"eap={args.eap}",
            f"algo={algo}",
            f"seeds={args.seeds}",
            f"total_steps={args.steps}",
            f"checkpoint_every={10 * args.steps}",
        ]
        record(summary, algo, train_and_summarize([*keys, *args.overrides], args.out / algo), args.out)


if __name__ == "__main__":
    main()
