"""Scaling of a sweep over several devices: aggregate env steps/s and wall-clock on 1, 2, 4, ... devices.

    python -m benchmarks.sharding --out results/sharding                     # 20-run SAC ant sweep, 1/2/4 GPUs
    python -m benchmarks.sharding --out /tmp/sh --fake-cpu-devices 4 --devices 1,2,4 \\
        -- env=pointmass preset=smoke num_envs=8 hidden=[32,32] total_steps=1200 learning_starts=400 log_every=400

Each device count is a fresh `python -m mnse_jax.train devices=N` process (same keys, `seeds=--runs`), so every one
compiles for itself and gets the devices to itself. Per count: the process wall time, the steady aggregate env
steps/s (the median of metrics.jsonl's `env_steps_per_s` after the first chunk, which includes its compilation;
it counts the real runs only, not padding) and the scaling efficiency sps(N) / (N * sps(1)); the issue's target is
>= 0.9. Device counts above what the machine has are skipped. Writes `--out/sharding.json` with its provenance.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from mnse_jax.runner.metrics import read_metrics
from mnse_jax.runner.provenance import ROOT, provenance

ANT = ["env=ant", "algo=sac", "total_steps=60000", "learning_starts=10000", "log_every=10000", "eval_every=60000"]


def _device_count(env: dict[str, str]) -> int:
    code = "import jax; print(len(jax.local_devices()))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return int(out.stdout.strip().splitlines()[-1])


def measure(devices: int, runs: int, keys: list[str], out: Path, env: dict[str, str]) -> dict[str, Any]:
    run_dir = out / f"devices{devices}"
    cmd = [sys.executable, "-m", "mnse_jax.train", *keys, f"seeds={runs}", f"devices={devices}"]
    cmd += ["progress=false", f"run_dir={run_dir}"]
    start = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        return {"devices": devices, "error": proc.stderr.strip().splitlines()[-1:], "wall_s": wall}
    rows = read_metrics(run_dir / "metrics.jsonl")
    steady = [r["env_steps_per_s"] for r in rows[1:]] or [rows[-1]["env_steps_per_s"]]
    layout = json.loads((run_dir / "layout.json").read_text()) if (run_dir / "layout.json").exists() else None
    return {"devices": devices, "wall_s": wall, "env_steps_per_s": statistics.median(steady), "layout": layout}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--runs", type=int, default=20, help="runs of the sweep (seeds)")
    parser.add_argument("--devices", default="1,2,4", help="device counts, comma-separated")
    parser.add_argument("--fake-cpu-devices", type=int, default=0, help="test on N fake CPU devices")
    parser.add_argument("keys", nargs="*", help="training keys after --, replacing the ant sweep's")
    args = parser.parse_args()
    env = dict(os.environ)
    if args.fake_cpu_devices:
        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={args.fake_cpu_devices}"
        env["JAX_PLATFORMS"] = "cpu"
    args.out.mkdir(parents=True, exist_ok=True)
    available = _device_count(env)
    counts = [n for n in map(int, args.devices.split(",")) if n <= available]
    results = [measure(n, args.runs, args.keys or ANT, args.out, env) for n in counts]
    base = next((r["env_steps_per_s"] for r in results if r["devices"] == 1 and "error" not in r), None)
    for r in results:
        if base and "error" not in r:
            r["efficiency"] = r["env_steps_per_s"] / (r["devices"] * base)
    summary = {"provenance": provenance(), "runs": args.runs, "keys": args.keys or ANT, "available": available}
    summary["results"] = results
    (args.out / "sharding.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"{'devices':>8} {'env steps/s':>12} {'wall s':>8} {'efficiency':>10}")
    for r in results:
        sps, eff = r.get("env_steps_per_s", float("nan")), r.get("efficiency", float("nan"))
        print(f"{r['devices']:>8} {sps:>12.0f} {r['wall_s']:>8.1f} {eff:>10.2f}")


if __name__ == "__main__":
    main()
