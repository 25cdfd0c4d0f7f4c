"""The host loop's small helpers: metrics to Python numbers, the learning curve, the file names (the progress bar:
`runner.progress`)."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import jax
import numpy as np

from mnse_jax.runner.metrics import read_metrics

METRICS_FILE = "metrics.jsonl"
CURVE_FILE = "learning_curve.png"


def host_values(metrics: dict[str, jax.Array], runs: int) -> dict[str, Any]:
    """Per-run values as a float (one run) or a list of floats, one per run (seeds, times the values of a sweep)."""
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        arr = np.asarray(v, dtype=np.float64).reshape(runs)
        out[k] = float(arr[0]) if runs == 1 else arr.tolist()
    return out


class NoWriter(contextlib.nullcontext):
    """The metrics writer of a process other than 0: every process computes the rows, process 0 writes them."""

    def write(self, record: dict[str, Any]) -> None:
        pass


def plot_curve(run_dir: Path) -> None:
    """`learning_curve.png` of the run directory's metrics, training and evaluation returns (a note instead without
    matplotlib)."""
    try:
        from mnse_jax.analysis.plotting import plot_run_curves
    except ImportError as err:  # matplotlib is optional on headless compute hosts
        print(f"note: no {CURVE_FILE} ({err})")
        return

    if read_metrics(run_dir / METRICS_FILE):
        plot_run_curves(run_dir / METRICS_FILE, run_dir / CURVE_FILE, title=run_dir.name)
