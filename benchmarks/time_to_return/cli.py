"""Command line: run every configuration's repeats as separate processes, then summarize and plot."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from benchmarks.time_to_return import report
from benchmarks.time_to_return.configs import ABLATIONS, DEFAULT, Spec, plan


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m benchmarks.time_to_return", description=__doc__)
    p.add_argument("--out", type=Path, default=Path("results/time_to_return"))
    p.add_argument("--config", action="append", help=f"NAME [key=value ...], repeatable; default: {DEFAULT}")
    p.add_argument("--ablations", action="store_true", help="also run the planned ablations (configs.ABLATIONS)")
    p.add_argument("--repeats", type=int, default=3, help="single-seed runs per configuration (seeds seed..)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threshold", type=float, default=3000.0)
    p.add_argument("--budget-s", type=float, default=300.0, help="wall-clock seconds per run, from process start")
    p.add_argument("--eval-steps", type=int, default=250_000, help="evaluate at least every this many env steps")
    p.add_argument("--eval-seconds", type=float, default=15.0, help="... or every this many seconds of training")
    p.add_argument("--chunk-steps", type=int, default=25_000, help="env steps per compiled chunk (ours: log_every)")
    p.add_argument("--env", default="ant", help="our env (pointmass for a CPU smoke run)")
    p.add_argument("--brax-env", default="ant")
    p.add_argument("--brax-backend", default="mjx")
    p.add_argument("--set", nargs="*", default=[], help="key=value for every one of our configurations")
    p.add_argument("--gpus", type=int, default=1, help="run this many processes at once, one per GPU")
    p.add_argument("--plan", action="store_true", help="print which runs fit one 10-minute device call and exit")
    p.add_argument("--worker", help=argparse.SUPPRESS)
    p.add_argument("--stream", help=argparse.SUPPRESS)
    p.add_argument("--t0", type=float, help=argparse.SUPPRESS)
    return p


def _worker_argv(args: argparse.Namespace, spec: Spec, seed: int, stream: Path, t0: float) -> list[str]:
    argv = [sys.executable, "-m", "benchmarks.time_to_return", "--worker", spec.text, "--seed", str(seed)]
    argv += ["--stream", str(stream), "--t0", repr(t0), "--budget-s", repr(args.budget_s)]
    argv += ["--eval-steps", str(args.eval_steps), "--eval-seconds", repr(args.eval_seconds)]
    argv += ["--chunk-steps", str(args.chunk_steps), "--env", args.env, "--brax-env", args.brax_env]
    argv += ["--brax-backend", args.brax_backend, "--set", *args.set]
    return argv


def run_one(args: argparse.Namespace, spec: Spec, seed: int, gpu: int | None) -> dict:
    """One process; killed `grace` seconds after its budget if it has not stopped itself."""
    stream = args.out / "runs" / f"{spec.label}-seed{seed}.jsonl"
    stream.parent.mkdir(parents=True, exist_ok=True)
    stream.unlink(missing_ok=True)
    env = dict(os.environ) if gpu is None else {**os.environ, "CUDA_VISIBLE_DEVICES": str(gpu)}
    t0 = time.time()
    log = stream.with_suffix(".log").open("w")
    proc = subprocess.Popen(_worker_argv(args, spec, seed, stream, t0), env=env, stdout=log, stderr=log)
    try:
        rc = proc.wait(timeout=args.budget_s + 90.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        rc = proc.wait()
    run = report.summarize_run(report.read_stream(stream), args.threshold)
    run.update(config=spec.text, seed=seed, returncode=rc, gpu=gpu, stream=str(stream))
    print(json.dumps({k: v for k, v in run.items() if k != "evals"}), flush=True)
    return run


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    if args.worker:
        from benchmarks.time_to_return.worker import work

        return work(args)
    specs = [Spec.parse(c) for c in (args.config or DEFAULT)]
    specs += [Spec.parse(a) for a in ABLATIONS] if args.ablations else []
    if args.plan:
        print("\n".join(plan(specs, args.repeats, args.budget_s, args.gpus)))
        return None
    from mnse_jax.runner.provenance import provenance

    args.out.mkdir(parents=True, exist_ok=True)
    jobs = [(s, args.seed + r) for r in range(args.repeats) for s in specs]  # a repeat of every config, then the next
    runs: list[dict] = []
    summary = {"provenance": provenance(), "settings": {k: str(v) for k, v in vars(args).items()}, "runs": runs}
    path = args.out / "summary.json"

    def write() -> None:
        summary["configs"] = report.summarize_configs(runs, [s.text for s in specs])
        path.write_text(json.dumps(summary, indent=2))

    if args.gpus <= 1:
        for spec, seed in jobs:
            runs.append(run_one(args, spec, seed, None))
            write()
    else:
        free = list(range(args.gpus))

        def on_gpu(job: tuple[Spec, int]) -> dict:
            gpu = free.pop()
            try:
                return run_one(args, *job, gpu)
            finally:
                free.append(gpu)

        with ThreadPoolExecutor(args.gpus) as pool:
            for run in pool.map(on_gpu, jobs):
                runs.append(run)
                write()
    write()
    report.plot(runs, args.out / "return_vs_wallclock.png", args.threshold)
    print(json.dumps(summary["configs"], indent=2))
    return None
