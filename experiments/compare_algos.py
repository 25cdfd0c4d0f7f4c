"""Several algorithms on one environment, each with K vmapped seeds, in one process; JSON for the record.

    python -m experiments.compare_algos --out results/ant_eap0.4 --env ant --actuator saturation --eap 0.4 \
        --algos sac,mnse --seeds 3 --steps 1000000

`--eap 1.0,0.4` runs every algorithm at each value (names `<algo>_eap<eap>` then). Writes `summary.json` under
--out (provenance: command, date, device, versions, commit, XLA_FLAGS; config per run, wall time, median env
steps/s, final evaluation return / next-state entropy per seed with rliable-style aggregates, and the evaluation
curves per seed, so the JSON alone is enough to plot), and the run directories (metrics.jsonl streamed as chunks
finish) under --runs-dir (default: --out). Extra `key=value` arguments after
`--` go to every run's TrainConfig (e.g. `-- learning_starts=5000`).
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import numpy as np

from mnse_jax.analysis.stats import summarize
from mnse_jax.config import as_dict
from mnse_jax.config.cli import parse_args
from mnse_jax.runner.loop import run
from mnse_jax.runner.metrics import read_metrics
from mnse_jax.runner.provenance import provenance


def header() -> dict:
    """What every result JSON records about how and where it was made."""
    return {"provenance": provenance(), "runs": {}}


def interval_summary(returns: list[float]) -> dict | None:
    """Mean, IQM and 95 % intervals over seeds; None for one seed, or where rliable is not installed (a bare GPU
    host: the curves in the JSON are enough to compute it later on a machine with the `experiments` extra)."""
    if len(returns) < 2:
        return None
    try:
        return summarize(returns)
    except ImportError:
        return None


def train_and_summarize(args: list[str], run_dir: Path) -> dict:
    """Train the `key=value` configuration into a fresh `run_dir`; final evaluation and throughput."""
    config = parse_args(["progress=false", *args])
    shutil.rmtree(run_dir, ignore_errors=True)  # metrics.jsonl streams here, so a time-out keeps finished chunks
    start = time.perf_counter()
    run(config, run_dir=run_dir)
    wall = time.perf_counter() - start
    records = read_metrics(run_dir / "metrics.jsonl")
    curve = curves(records)
    final = {key: series[-1] if series else [] for key, series in curve.items() if key != "env_steps"}
    returns = final["eval/episode_return"]
    sps = [r["env_steps_per_s"] for r in records[1:]]  # the first chunk includes compilation
    return {
        "config": as_dict(config),
        "wall_s": wall,
        "first_chunk_s": records[0]["time_s"],
        "aggregate_env_steps_per_s_median": float(np.median(sps)) if sps else None,
        "env_steps_per_seed": records[-1]["env_steps"],
        "final_eval_return": returns,
        "final_eval_return_summary": interval_summary(returns),
        "final_next_state_entropy": final["eval/next_state_entropy"],
        "final_redundant_fraction": final["eval/redundant_fraction"],
        **({"final_success_rate": final["eval/success_rate"]} if "eval/success_rate" in final else {}),
        "curves": curve,
    }


def curves(records: list[dict]) -> dict[str, list]:
    """Per evaluation: env steps per seed and, per key, the value of each seed (success rates on tasks with one)."""
    keys = ("eval/episode_return", "eval/next_state_entropy", "eval/redundant_fraction")
    evals = [r for r in records if "eval/episode_return" in r]
    if any("eval/success_rate" in r for r in evals):
        keys = (*keys, "eval/success_rate")
    out: dict[str, list] = {"env_steps": [r["env_steps"] for r in evals]}
    for key in keys:
        out[key] = [np.atleast_1d(np.asarray(r.get(key, np.nan), dtype=float)).tolist() for r in evals]
    return out


def record(summary: dict, name: str, result: dict, out: Path) -> None:
    """Add one run to the summary, rewrite summary.json, print a one-line brief."""
    summary["runs"][name] = result
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(name, json.dumps({k: v for k, v in result.items() if k != "config"}), flush=True)


def run_arguments(parser: argparse.ArgumentParser, seeds: int, steps: int) -> argparse.Namespace:
    """`--seeds`, `--steps` and the extra `key=value` overrides added to `parser`; parsed, `--out` created."""
    parser.add_argument("--seeds", type=int, default=seeds)
    parser.add_argument("--steps", type=int, default=steps)
    parser.add_argument("overrides", nargs="*", help="extra key=value TrainConfig overrides")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    return args


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--env", default="ant")
    parser.add_argument("--actuator", default="default")
    parser.add_argument("--eap", default="1.0", help="one value or a comma list; each runs every algorithm")
    parser.add_argument("--runs-dir", type=Path, default=None, help="where the run directories go (default --out)")
    parser.add_argument("--algos", default="sac,mnse")
    args = run_arguments(parser, seeds=3, steps=1_000_000)
    runs_dir = args.runs_dir or args.out
    eaps = [float(e) for e in args.eap.split(",")]
    if len(set(eaps)) != len(eaps):
        parser.error(f"--eap {args.eap!r} repeats a value; allowed: distinct values")
    summary = header()
    for eap in eaps:
        for algo in args.algos.split(","):
            keys = [
                f"env={args.env}",
                f"actuator={args.actuator}",
                f"eap={eap}",
                f"algo={algo}",
                f"seeds={args.seeds}",
                f"total_steps={args.steps}",
                f"checkpoint_every={10 * args.steps}",
            ]
            name = algo if len(eaps) == 1 else f"{algo}_eap{eap:g}"
            record(summary, name, train_and_summarize([*keys, *args.overrides], runs_dir / name), args.out)


if __name__ == "__main__":
    main()
