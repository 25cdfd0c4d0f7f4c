"""Running a figure's jobs within a time budget: each job trains (or resumes) its run directory, streaming
metrics.jsonl per chunk; at the budget the current run stops as on Ctrl-C (its chunk finishes, it checkpoints),
so a re-run on the same host resumes it. Checkpoints of finished runs are deleted unless asked to keep them (they
hold the replay buffers: gigabytes that the figures never read).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
import time
from pathlib import Path

from experiments.paper.grid import Job
from mnse_jax.config.cli import parse_args
from mnse_jax.config.files import CONFIG_FILE
from mnse_jax.runner.host_io import METRICS_FILE
from mnse_jax.runner.loop import run
from mnse_jax.runner.metrics import read_metrics

JOB_FILE = "job.json"
MIN_START_S = 60.0  # a job is not started with less budget left than this


def chunks(run_dir: Path) -> int:
    """Chunks already in the run's metrics.jsonl (0 if none)."""
    path = run_dir / METRICS_FILE
    records = read_metrics(path) if path.is_file() else []
    return int(records[-1]["chunk"]) if records else 0


def finished(job: Job, out: Path) -> bool:
    """Whether the job's run has all its chunks."""
    return chunks(job.run_dir(out)) >= parse_args(list(job.keys)).num_chunks


def _alarm(budget_s: float | None) -> threading.Timer | None:
    """At `budget_s`, send this process SIGINT: the host loop finishes its chunk, checkpoints and returns."""
    if budget_s is None:
        return None
    timer = threading.Timer(budget_s, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.daemon = True
    timer.start()
    return timer


def run_jobs(jobs: list[Job], out: Path, *, budget_s: float | None = None, keep_checkpoints: bool = False) -> dict:
    """Train every unfinished job in order until the budget; {job: "done" | "stopped" | "skipped" | "not started"}."""
    start = time.perf_counter()
    status: dict[str, str] = {}
    timer = _alarm(budget_s)
    try:
        for job in jobs:
            key = f"{job.env}/{job.name}"
            run_dir = job.run_dir(out)
            if finished(job, out):
                status[key] = "done"
                continue
            left = None if budget_s is None else budget_s - (time.perf_counter() - start)
            if left is not None and left < MIN_START_S:
                status[key] = "not started"
                continue
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / JOB_FILE).write_text(json.dumps({**job.__dict__, "keys": list(job.keys)}, indent=2))
            resume = [f"resume={run_dir}"] if (run_dir / CONFIG_FILE).exists() else [f"run_dir={run_dir}"]
            print(f"[paper] {job.figure} {key}: {' '.join(job.keys)}", flush=True)
            try:
                result = run(parse_args([*job.keys, *resume]))
            except KeyboardInterrupt:  # the budget ran out outside the chunk loop (compiling): resumable
                status[key] = "stopped"
                break
            status[key] = "stopped" if result.interrupted else "done"
            if result.interrupted:
                break
            if not keep_checkpoints:
                shutil.rmtree(run_dir / "checkpoints", ignore_errors=True)
    finally:
        if timer is not None:
            timer.cancel()
    for job in jobs:
        status.setdefault(f"{job.env}/{job.name}", "not started")
    return status
