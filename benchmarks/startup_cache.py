"""Startup time with the persistent compilation cache: the same short CLI run twice, cold then warm.

    python -m benchmarks.startup_cache --out results/startup_cache --env pointmass --json pointmass.json \\
        -- preset=smoke num_envs=8 hidden=[32,32] learning_starts=400 log_every=400
    python -m benchmarks.startup_cache --out results/startup_cache --env ant --json ant.json \\
        -- learning_starts=10000 log_every=10000 eval_every=10000

Each run is a fresh `python -m mnse_jax.train` process with its own run directory and the same, initially empty,
`compile_cache=` directory, so the first run compiles everything and the second loads what the first wrote.
`total_steps` is learning_starts + one log chunk (unless given), so a run is mostly startup. `--off` adds a first
run with `compile_cache=null` (the time without any cache). Per run it records the process wall time, the wall
time from the process start until metrics.jsonl has its first line, that line's `time_s` (from the start of the
training loop, i.e. after init and prefill, to the end of the first chunk: its compilation and its execution),
the files and bytes in the cache afterwards, and, from JAX's compile log (JAX_LOG_COMPILES=1 in the runs), the
seconds spent tracing, lowering to MLIR and in XLA compilation, and the persistent-cache hits: the cache saves only
the XLA compilation. Last, whether the metrics of every run agree (apart from timings).
Writes `--out/--json` (with its provenance, taken after the runs so that this process holds no accelerator
during them: command, date, device, versions, commit) and prints a table. JAX_COMPILATION_CACHE_*
variables are removed from the runs' environment, so the `compile_cache=` key is what decides; JAX's own
`jax_persistent_cache_min_compile_time_secs` (1 s) stays, as a user has it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

# These import jax but start no backend, so the runs get the device to themselves.
from mnse_jax.config.cli import parse_args
from mnse_jax.runner.metrics import read_metrics
from mnse_jax.runner.provenance import ROOT, provenance

TIMING_KEYS = ("time_s", "env_steps_per_s")
PHASES = {"tracing": "trace_s", "jaxpr to MLIR module conversion": "lower_s", "XLA compilation": "xla_compile_s"}
PHASE_LINE = re.compile(r"Finished (tracing|jaxpr to MLIR module conversion|XLA compilation) .*? in ([0-9.]+) sec")


def cache_size(directory: Path) -> dict[str, int]:
    entries = [p for p in directory.rglob("*") if p.is_file()] if directory.exists() else []
    return {"files": len(entries), "bytes": sum(p.stat().st_size for p in entries)}


def compile_phases(log: str) -> dict[str, float | int]:
    """Seconds per phase summed over every jit of the run, and the persistent-cache hits, from JAX's compile log."""
    totals: dict[str, float | int] = {key: 0.0 for key in PHASES.values()}
    for phase, seconds in PHASE_LINE.findall(log):
        totals[PHASES[phase]] += float(seconds)
    totals = {k: round(v, 2) for k, v in totals.items()}
    totals["cache_hits"] = log.count("Persistent compilation cache hit")
    return totals


def one_run(name: str, keys: list[str], run_dir: Path, cache: Path, env: dict[str, str], timeout: float) -> dict:
    """Train `keys` in a fresh process; wall times, first record and the cache size afterwards."""
    command = [sys.executable, "-m", "mnse_jax.train", *keys, f"run_dir={run_dir}"]
    metrics = run_dir / "metrics.jsonl"
    start = time.perf_counter()
    first_record_wall = None
    with open(run_dir.parent / f"{name}.log", "w") as log:
        proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
        while proc.poll() is None:
            if first_record_wall is None and metrics.exists() and metrics.stat().st_size > 0:
                first_record_wall = time.perf_counter() - start
            if time.perf_counter() - start > timeout:
                proc.kill()
                break
            time.sleep(0.05)
        proc.wait()
    wall = time.perf_counter() - start
    records = read_metrics(metrics) if metrics.exists() else []  # a killed run may leave none
    log_text = (run_dir.parent / f"{name}.log").read_text()
    result = {
        "returncode": proc.returncode,
        "wall_s": round(wall, 2),
        "first_record_wall_s": None if first_record_wall is None else round(first_record_wall, 2),
        "first_chunk_time_s": round(records[0]["time_s"], 2) if records else None,
        "cache": cache_size(cache),
        "compile_log": compile_phases(log_text),
        "records": [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in records],
    }
    if proc.returncode != 0:
        result["log_tail"] = log_text[-2000:]
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--json", default="startup_cache.json", help="file name under --out")
    parser.add_argument("--env", default="pointmass")
    parser.add_argument("--off", action="store_true", help="also a first run with compile_cache=null")
    parser.add_argument("--keep", action="store_true", help="keep the run and cache directories (under --out)")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per run before it is killed")
    parser.add_argument("overrides", nargs="*", help="extra key=value TrainConfig overrides (after --)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    base = ["progress=false", f"env={args.env}", *args.overrides]
    config = parse_args(base)
    if not any(k.startswith("total_steps=") for k in args.overrides):
        base.append(f"total_steps={config.learning_starts + config.log_every}")  # prefill and one chunk
    keys = base
    work = Path(tempfile.mkdtemp(prefix="startup_cache-", dir=args.out if args.keep else None))
    cache = work / "xla_cache"
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    env.update(PYTHONUNBUFFERED="1", JAX_LOG_COMPILES="1")
    plan = [("off", "compile_cache=null")] if args.off else []
    plan += [("cold", f"compile_cache={cache}"), ("warm", f"compile_cache={cache}")]
    summary: dict[str, Any] = {
        "provenance": None,  # filled in after the runs (it starts a JAX backend in this process)
        "host": {"cpus": os.cpu_count(), "machine": platform.machine()},
        "train_keys": keys,
        "runs": {},
    }
    try:
        for name, cache_key in plan:
            run_dir = work / name
            run_dir.mkdir()
            result = one_run(name, [*keys, cache_key], run_dir, cache, env, args.timeout)
            summary["runs"][name] = result
            brief = {k: v for k, v in result.items() if k != "records"}
            print(name, json.dumps(brief), flush=True)
    finally:
        summary["provenance"] = provenance()
        records = [r.pop("records") for r in summary["runs"].values()]
        summary["same_metrics"] = bool(records) and all(r == records[0] and r for r in records)
        (args.out / args.json).write_text(json.dumps(summary, indent=2) + "\n")
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    prov = summary["provenance"]
    print(f"\n{prov['device']['kind']}, jax {prov['versions']['jax']}, {args.env}: {' '.join(args.overrides)}")
    head = ("run", "wall s", "to 1st record s", "1st chunk time_s", "trace s", "lower s", "XLA s", "hits", "cache MB")
    widths = (6, 8, 17, 18, 9, 9, 8, 6, 10)
    print("".join(f"{h:>{w}}" if i else f"{h:<{w}}" for i, (h, w) in enumerate(zip(head, widths, strict=True))))
    for name, r in summary["runs"].items():
        c = r["compile_log"]
        row = (r["wall_s"], r["first_record_wall_s"], r["first_chunk_time_s"], c["trace_s"], c["lower_s"])
        cells = [name, *("-" if v is None else f"{v:.1f}" for v in row), f"{c['xla_compile_s']:.1f}"]
        cells += [str(c["cache_hits"]), f"{r['cache']['bytes'] / 1e6:.1f}"]
        print("".join(f"{x:>{w}}" if i else f"{x:<{w}}" for i, (x, w) in enumerate(zip(cells, widths, strict=True))))
    print(f"same metrics in every run: {summary['same_metrics']}")


if __name__ == "__main__":
    main()
