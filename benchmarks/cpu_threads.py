"""What one XLA:CPU thread (`PJRT_NPROC=1`, host/cpu_threads.py) costs, and whether the CPU deadlock comes back.

    nice python -m benchmarks.cpu_threads --out results/cpu_threads --arms 2,1 --arm-s 600

Each arm is one command-line run (`python -m mnse_jax.train`) of SAC on halfcheetah (saturation, eap 0.4: the
issue's job) that evaluates after every chunk: many batched-LAPACK calls (the evaluation's 2048 next-state-entropy
copies step MJX's Newton solver at once, the batch jaxlib 0.10 splits over its thread pool) in a bounded time. An arm
is the `PJRT_NPROC` it runs with: 1 is the fix (mnse_jax's default on a CPU host), 2 the pool a 2-core host gets
without it. An arm ends by itself (all chunks), by the stall watchdog (exit 5: `--stall-s` without progress, the
deadlock), or by the benchmark's SIGTERM after `--arm-s`. Its metrics give the training env steps/s of every chunk
after the first (compiling) and the evaluation seconds (time between rows, less the chunk). The JSON (provenance,
arms, per-chunk rows, summary) and the table come at the end.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from mnse_jax.runner.metrics import read_metrics
from mnse_jax.runner.provenance import provenance

KEYS = [
    "env=halfcheetah",
    "actuator=saturation",
    "eap=0.4",
    "algo=sac",
    "seeds=1",
    "progress=false",
]


def run_keys(args: argparse.Namespace, runs: Path) -> list[str]:
    """The arm's command-line keys: an evaluation after every chunk, checkpoints rarely, one compile cache."""
    return [
        *KEYS,
        f"compile_cache={runs / 'xla_cache'}",
        f"num_envs={args.num_envs}",
        f"log_every={args.log_every}",
        f"eval_every={args.log_every}",
        f"learning_starts={args.log_every}",
        f"episode_length={args.episode_length}",
        f"total_steps={args.log_every * (args.chunks + 1)}",
        f"checkpoint_every={args.log_every * 1000}",
        f"stall_timeout_s={args.stall_s}",
    ]


def run_arm(nproc: str, args: argparse.Namespace, run_dir: Path) -> dict[str, Any]:
    """One bounded command-line run with PJRT_NPROC=nproc; what it did and how it ended."""
    env = {**os.environ, "PJRT_NPROC": nproc, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
    command = [sys.executable, "-m", "mnse_jax.train", *run_keys(args, run_dir.parent), f"run_dir={run_dir}"]
    start = time.perf_counter()
    child = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = child.communicate(timeout=args.arm_s)
        ended = "finished" if child.returncode == 0 else f"exit {child.returncode}"
    except subprocess.TimeoutExpired:
        child.send_signal(signal.SIGTERM)  # the run checkpoints its chunk and exits 143 (or exits at once if stuck)
        out, err = child.communicate(timeout=300)
        ended = f"stopped by the benchmark after {args.arm_s} s (exit {child.returncode})"
    wall = time.perf_counter() - start
    rows = read_metrics(run_dir / "metrics.jsonl") if (run_dir / "metrics.jsonl").exists() else []
    if child.returncode == 5:
        ended = "stalled: the watchdog ended it (exit 5)"
    return {
        "pjrt_nproc": nproc,
        "command": " ".join(command),
        "ended": ended,
        "exit_status": child.returncode,
        "wall_s": wall,
        "stderr_tail": [line for line in err.splitlines() if line.strip()][-3:],
        "stdout_tail": out.splitlines()[-2:],
        "rows": [_row(r, args.log_every) for r in rows],
    }


def _row(record: dict[str, Any], chunk_steps: int) -> dict[str, Any]:
    return {k: record.get(k) for k in ("chunk", "env_steps", "env_steps_per_s", "time_s", "eval/episode_return")}


def summarize(arm: dict[str, Any]) -> dict[str, Any]:
    """Median training env steps/s (chunks after the first) and evaluation seconds (after the first) of an arm."""
    rows = arm["rows"]
    sps = [r["env_steps_per_s"] for r in rows[1:]]
    evals = []
    for before, row in itertools.pairwise(rows[1:]):  # an evaluation (its host work), a chunk; not the compiling 1st
        steps = row["env_steps"] - before["env_steps"]
        evals.append(row["time_s"] - before["time_s"] - steps / row["env_steps_per_s"])
    return {
        "pjrt_nproc": arm["pjrt_nproc"],
        "evaluations": len(rows),
        "ended": arm["ended"],
        "train_env_steps_per_s": float(np.median(sps)) if sps else None,
        "eval_s": float(np.median(evals)) if evals else None,
    }


def table(summary: list[dict[str, Any]]) -> str:
    lines = [
        "| PJRT_NPROC | evaluations | train env steps/s (median) | evaluation s (median) | ended |",
        "|---|---|---|---|---|",
    ]
    for s in summary:
        sps = f"{s['train_env_steps_per_s']:.0f}" if s["train_env_steps_per_s"] else "-"
        ev = f"{s['eval_s']:.1f}" if s["eval_s"] is not None else "-"
        lines.append(f"| {s['pjrt_nproc']} | {s['evaluations']} | {sps} | {ev} | {s['ended']} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--arms", default="1,2", help="PJRT_NPROC of each arm, in order (1: the fix)")
    parser.add_argument("--arm-s", type=int, default=600, help="wall seconds an arm may run")
    parser.add_argument("--stall-s", type=float, default=300.0, help="the runs' stall_timeout_s (compiling included)")
    parser.add_argument("--chunks", type=int, default=200, help="training chunks (each followed by an evaluation)")
    parser.add_argument("--num-envs", type=int, default=128)
    parser.add_argument("--log-every", type=int, default=2048)
    parser.add_argument("--episode-length", type=int, default=50)
    parser.add_argument("--device", default="2-core CPU", help="what the results were measured on, in words")
    parser.add_argument("--runs", type=Path, default=None, help="where the arms' run directories go (a temp dir)")
    parser.add_argument("--parallel", action="store_true", help="run the arms at the same time")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    runs = args.runs or Path(tempfile.mkdtemp(prefix="cpu_threads_"))
    record = provenance()
    record["jax_device"], record["device"] = record.get("device"), args.device
    results: dict[str, Any] = {"provenance": record, "args": {k: str(v) for k, v in vars(args).items()}}
    results["arms"], results["summary"] = [], []
    arms = [(nproc.strip(), runs / f"run{i}_nproc{nproc.strip()}") for i, nproc in enumerate(args.arms.split(","))]
    if args.parallel:  # every arm in the same window: the same background load (a 2-thread arm gets more CPU share)
        with ThreadPoolExecutor(len(arms)) as pool:
            done = list(pool.map(lambda arm: run_arm(arm[0], args, arm[1]), arms))
    else:
        done = [run_arm(nproc, args, run_dir) for nproc, run_dir in arms]
    for arm in done:
        results["arms"].append(arm)
        results["summary"].append(summarize(arm))
    (args.out / "cpu_threads.json").write_text(json.dumps(results, indent=1, default=str) + "\n")
    print(table(results["summary"]))


if __name__ == "__main__":
    main()
