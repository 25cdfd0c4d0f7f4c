"""The host loop's small helpers: metrics to Python numbers, the progress bar, the learning curve, the file names."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import jax
import numpy as np

from mnse_jax.config import TrainConfig
from mnse_jax.host.metrics import read_metrics

METRICS_FILE = "metrics.jsonl"
CURVE_FILE = "learning_curve.png"


def host_values(metrics: dict[str, jax.Array], runs: int) -> dict[str, Any]:
    """Per-run values as a float (one run) or a list of floats, one per run (seeds, times the values of a sweep)."""
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        arr = np.asarray(v, dtype=np.float64).reshape(runs)
        out[k] = float(arr[0]) if runs == 1 else arr.tolist()
    return out


def progress_bar(config: TrainConfig, initial: int) -> Any:
    """A tqdm bar over the run's env steps, or None with `progress=false`."""
    if not config.progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=config.total_env_steps, initial=initial, unit="step", unit_scale=True, dynamic_ncols=True)


class NoWriter(contextlib.nullcontext):
    """The metrics writer of a process other than 0: every process computes the rows, process 0 writes them."""

    def write(self, record: dict[str, Any]) -> None:
        pass


def short_return(record: dict[str, Any]) -> str:
    """The mean return of a metrics row for the progress bar (evaluation first), or "-"."""
    value = record.get("eval/episode_return", record.get("train/episode_return"))
    if value is None:
        return "-"
    return f"{float(np.nanmean(np.asarray(value, dtype=float))):.1f}"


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
