"""Stress the call that hung on a 2-core CPU: the issue's evaluation, again and again, one process per PJRT_NPROC.

    nice python -m benchmarks.cpu_deadlock_stress --out results/cpu_threads --arms 2,1 --arm-s 540 --parallel

An arm is a child process with `PJRT_NPROC=N` (1: mnse_jax's default on a CPU host, the fix; 2: XLA's pool on a
2-core host without it) that builds the issue's trainer (halfcheetah, saturation, eap 0.4, SAC; the key list of
benchmarks/cpu_threads.py, so a warm compile cache serves both), runs init and prefill, then calls the compiled
evaluation (`fns.evaluate`: 16 episodes and the 8 x 256 next-state-entropy copies, whose batched Cholesky jaxlib
0.10 splits over the pool) in a loop. Each evaluation runs under the stall watchdog (`--stall-s`: one line and exit
5, the deadlock); the benchmark ends an arm that is still going after `--arm-s`. One JSON line per evaluation comes
back on stdout; the summary (evaluations done, their median seconds, how the arm ended) goes to
`<out>/cpu_deadlock_stress.json` with the provenance.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.cpu_threads import run_keys

CHILD = "--child"


def child(keys: list[str], stall_s: float) -> None:
    """The arm's process: build, init and prefill once, then evaluate until killed (or stalled: exit 5)."""
    import jax

    from mnse_jax.config.cli import parse_args
    from mnse_jax.runner.loop import enable_compile_cache
    from mnse_jax.runner.sharding import Layout
    from mnse_jax.runner.watchdog import Watchdog
    from mnse_jax.training import make_trainer

    config = parse_args(keys)
    enable_compile_cache(config.compile_cache)
    start = time.perf_counter()
    trainer, layout = make_trainer(config), Layout.of(config)
    fns = layout.compile(trainer)
    state = jax.block_until_ready(fns.prefill(layout.commit(fns.init(layout.keys(config)))))
    print(json.dumps({"start_s": time.perf_counter() - start}), flush=True)
    dog = Watchdog()
    for i in range(1_000_000):
        t = time.perf_counter()
        line = f"error: stalled: evaluation {i} made no progress for {stall_s:g} s"
        with dog.deadline(stall_s, lambda line=line: line, 5):
            jax.block_until_ready(fns.evaluate(state))
        print(json.dumps({"evaluation": i, "s": time.perf_counter() - t}), flush=True)


def arm_result(nproc: str, proc: subprocess.Popen, out_path: Path, err_path: Path, wall: float) -> dict[str, Any]:
    rows = [json.loads(x) for x in out_path.read_text().splitlines() if x.startswith("{")]
    evals = [r["s"] for r in rows if "evaluation" in r]
    start = next((r["start_s"] for r in rows if "start_s" in r), None)
    status = proc.returncode
    ended = {5: "stalled: the watchdog ended it (exit 5)", -9: "still evaluating when the arm's time ran out"}
    err = [x for x in err_path.read_text().splitlines() if x.strip()]
    return {
        "pjrt_nproc": nproc,
        "evaluations": len(evals),
        "eval_s_median": float(np.median(evals)) if evals else None,
        "eval_s": evals,
        "start_s": start,
        "wall_s": wall,
        "exit_status": status,
        "ended": ended.get(status, f"exit {status}"),
        "stderr_tail": err[-2:],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--runs", type=Path, required=True, help="the compile cache's parent (the same as cpu_threads)")
    parser.add_argument("--arms", default="2,1")
    parser.add_argument("--arm-s", type=int, default=540)
    parser.add_argument("--stall-s", type=float, default=120.0, help="seconds one evaluation may take")
    parser.add_argument("--parallel", action="store_true", help="run the arms at the same time")
    parser.add_argument("--num-envs", type=int, default=128)
    parser.add_argument("--log-every", type=int, default=2048)
    parser.add_argument("--chunks", type=int, default=200)
    parser.add_argument("--episode-length", type=int, default=50)
    parser.add_argument("--device", default="2-core CPU")
    args = parser.parse_args()
    keys = run_keys(args, args.runs)  # the child builds the trainer from them (its stall_timeout_s is not used)
    from mnse_jax.runner.provenance import provenance

    record = provenance()
    record["jax_device"], record["device"] = record.get("device"), args.device
    args.out.mkdir(parents=True, exist_ok=True)
    arms = [a.strip() for a in args.arms.split(",")]
    groups = [arms] if args.parallel else [[a] for a in arms]
    results: dict[str, Any] = {"provenance": record, "keys": keys, "args": {k: str(v) for k, v in vars(args).items()}}
    results["arms"] = []
    for group in groups:
        procs = {}
        for nproc in group:
            out_path, err_path = args.out / f"stress_nproc{nproc}.out", args.out / f"stress_nproc{nproc}.err"
            env = {**os.environ, "PJRT_NPROC": nproc, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
            command = [sys.executable, "-m", "benchmarks.cpu_deadlock_stress", CHILD, str(args.stall_s), *keys]
            with out_path.open("w") as out, err_path.open("w") as err:
                procs[nproc] = (subprocess.Popen(command, env=env, stdout=out, stderr=err), out_path, err_path)
        start = time.perf_counter()
        while time.perf_counter() - start < args.arm_s and any(p.poll() is None for p, _, _ in procs.values()):
            time.sleep(1)
        for nproc, (proc, out_path, err_path) in procs.items():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            results["arms"].append(arm_result(nproc, proc, out_path, err_path, time.perf_counter() - start))
        (args.out / "cpu_deadlock_stress.json").write_text(json.dumps(results, indent=1) + "\n")
    for arm in results["arms"]:
        median = f"{arm['eval_s_median']:.1f} s" if arm["eval_s_median"] else "-"
        print(f"PJRT_NPROC={arm['pjrt_nproc']}: {arm['evaluations']} evaluations (median {median}); {arm['ended']}")


if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[1] == CHILD:
        child(sys.argv[3:], float(sys.argv[2]))
    else:
        main()
