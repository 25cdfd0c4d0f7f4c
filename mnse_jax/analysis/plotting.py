"""Learning-curve and diagnostics plots from metrics.jsonl records (matplotlib Agg, no display, no pyplot).

A metric value in a record is a scalar (one seed) or a list (K vmapped seeds, possibly nested); null entries
(NaN / inf written by `MetricsWriter`) are ignored. Curves show the mean over seeds; the shaded band is either
a 95% percentile-bootstrap CI of that mean (`band="ci"`, default) or the min-max range over seeds
(`band="minmax"`); the title says which. PNGs are written to a temporary file and renamed, so a killed run
never leaves a half image.
"""

from __future__ import annotations

import importlib.util
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mnse_jax.analysis.stats import bootstrap_ci
from mnse_jax.runner.metrics import read_metrics

__all__ = ["curve", "plot_learning_curves", "plot_metric_grid", "plot_run_curves", "run_curves_figure", "seed_curves"]

RunSource = str | Path | Sequence[Mapping[str, Any]]
_BANDS = ("ci", "minmax", "none")
_BAND_TEXT = {
    "ci": "mean ± 95% bootstrap CI over seeds",
    "minmax": "mean, min-max over seeds",
    "none": "mean over seeds",
}


def _band(band: str) -> str:
    """`band`, except "ci" without rliable (the `experiments` extra, which computes the interval): "minmax"."""
    return "minmax" if band == "ci" and importlib.util.find_spec("rliable") is None else band


def _records(source: RunSource) -> list[Mapping[str, Any]]:
    """Records of a run given as a metrics.jsonl path or as a list of dicts."""
    if isinstance(source, (str, Path)):
        return list(read_metrics(source))
    if isinstance(source, Sequence) and all(isinstance(r, Mapping) for r in source):
        return list(source)
    raise ValueError(f"a run must be a metrics.jsonl path or a list of dicts, got {type(source).__name__}")


def _values(v: Any) -> np.ndarray:
    """Finite float values of a scalar / (nested) list metric entry, flattened over seeds."""
    if v is None:
        return np.zeros((0,))
    flat = np.asarray(
        [np.nan if e is None else e for e in np.asarray(v, dtype=object).ravel().tolist()], dtype=np.float64
    )
    return flat[np.isfinite(flat)]


def curve(
    records: Sequence[Mapping[str, Any]], *, x: str, y: str, band: str = "ci"
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """(xs, mean, low, high, max_seeds) of metric `y` against `x`, over records holding both; sorted by x.

    low/high: the band (see module docstring); equal to the mean where only one seed is finite.
    """
    if band not in _BANDS:
        raise ValueError(f"band must be one of {_BANDS}, got {band!r}")
    band = _band(band)
    rows: list[tuple[float, float, float, float]] = []
    max_seeds = 0
    for rec in records:
        if y not in rec or x not in rec:
            continue
        xv, yv = _values(rec[x]), _values(rec[y])
        if xv.size == 0 or yv.size == 0:
            continue
        max_seeds = max(max_seeds, yv.size)
        mean = float(np.mean(yv))
        if yv.size == 1 or band == "none":
            low = high = mean
        elif band == "ci":
            low, high = bootstrap_ci(yv, np.mean, n_resamples=1000, confidence=0.95, seed=0)
        else:
            low, high = float(np.min(yv)), float(np.max(yv))
        rows.append((float(np.mean(xv)), mean, low, high))
    rows.sort(key=lambda r: r[0])
    arr = np.asarray(rows, dtype=np.float64).reshape(-1, 4)  # (T, 4)
    return arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], max_seeds


def _draw(ax: Any, xs: np.ndarray, mean: np.ndarray, low: np.ndarray, high: np.ndarray, label: str) -> None:
    """Mean line (with markers when there are few points) and shaded band."""
    marker = "o" if len(xs) <= 20 else None
    (line,) = ax.plot(xs, mean, marker=marker, markersize=3, linewidth=1.5, label=label)
    if np.any(high > low):
        ax.fill_between(xs, low, high, color=line.get_color(), alpha=0.2, linewidth=0)


def _save(fig: Figure, out_png: str | Path) -> Path:
    """Render to a temporary file next to `out_png`, then atomically rename."""
    out = Path(out_png)
    if out.suffix.lower() != ".png":
        raise ValueError(f"out_png must end with .png, got {out}")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.tmp{os.getpid()}.png")
    FigureCanvasAgg(fig)
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, out)
    return out


def plot_learning_curves(
    runs: Mapping[str, RunSource],
    out_png: str | Path,
    *,
    x: str = "env_steps",
    y: str = "eval/episode_return",
    title: str | None = None,
    band: str = "ci",
) -> Path:
    """One curve per run (mean over seeds with a shaded band) of `y` against `x`; returns the PNG path.

    runs: name -> metrics.jsonl path or list of records. Records lacking `y` or `x` are skipped; a run with
    none left is listed in the legend as "(no data)".
    """
    if not isinstance(runs, Mapping) or not runs:
        raise ValueError(f"runs must be a non-empty dict of name -> metrics path / records, got {runs!r}")
    if band not in _BANDS:
        raise ValueError(f"band must be one of {_BANDS}, got {band!r}")
    band = _band(band)
    fig = Figure(figsize=(7.0, 4.5), layout="constrained")
    ax = fig.add_subplot()
    any_data = False
    for name, source in runs.items():
        xs, mean, low, high, k = curve(_records(source), x=x, y=y, band=band)
        if xs.size == 0:
            ax.plot([], [], label=f"{name} (no data)")
            continue
        any_data = True
        _draw(ax, xs, mean, low, high, f"{name} ({k} seed{'s' if k != 1 else ''})")
    if not any_data:
        ax.text(0.5, 0.5, f"no records with '{y}'", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(f"{title or y}\n{_BAND_TEXT[band]}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, out_png)


FEW_SEEDS = 3  # up to this many runs: one line per run; more: their mean with a band
RUN_CURVES = {"train/episode_return": "training episodes", "eval/episode_return": "evaluation (deterministic)"}


def seed_curves(records: Sequence[Mapping[str, Any]], *, x: str, y: str) -> tuple[np.ndarray, np.ndarray]:
    """(xs (T,), values (T, runs)) of metric `y` against `x` per run, over the records holding both (NaN where a
    run's value is missing); sorted by x."""
    rows: list[tuple[float, list[float]]] = []
    for rec in records:
        if rec.get(y) is None or rec.get(x) is None:
            continue
        values = [np.nan if v is None else float(v) for v in np.ravel(np.asarray(rec[y], dtype=object)).tolist()]
        rows.append((float(np.mean(_values(rec[x]))), values))
    rows.sort(key=lambda r: r[0])
    width = max((len(v) for _, v in rows), default=0)
    values = np.full((len(rows), width), np.nan)  # (T, runs)
    for t, (_, v) in enumerate(rows):
        values[t, : len(v)] = v
    return np.asarray([r[0] for r in rows]), values


def plot_run_curves(source: RunSource, out_png: str | Path, *, x: str = "env_steps", title: str = "") -> Path:
    """A run's `learning_curve.png` (`run_curves_figure`); returns the PNG path."""
    return _save(run_curves_figure(_records(source), x=x, title=title), out_png)


def run_curves_figure(records: Sequence[Mapping[str, Any]], *, x: str = "env_steps", title: str = "") -> Figure:
    """The training and the evaluation episode return against `x`: one line per run (seed) up to FEW_SEEDS runs,
    else the mean over runs with a 95% bootstrap CI band (min-max without rliable)."""
    fig = Figure(figsize=(7.0, 4.5), layout="constrained")
    ax = fig.add_subplot()
    runs = 0
    for (key, what), colour in zip(RUN_CURVES.items(), ("tab:blue", "tab:orange"), strict=True):
        xs, values = seed_curves(records, x=x, y=key)
        if xs.size == 0:
            ax.plot([], [], color=colour, label=f"{what}: no data yet")
            continue
        runs = max(runs, values.shape[1])
        if values.shape[1] <= FEW_SEEDS:
            for r in range(values.shape[1]):
                keep = np.isfinite(values[:, r])
                label = what if values.shape[1] == 1 else f"{what}, run {r}"
                style = {"marker": "o", "markersize": 3} if keep.sum() <= 20 else {}
                ax.plot(xs[keep], values[keep, r], color=colour, alpha=1.0 - 0.25 * r, label=label, **style)
            continue
        xs_m, mean, low, high, _ = curve(records, x=x, y=key, band="ci")
        (line,) = ax.plot(xs_m, mean, color=colour, label=f"{what}, mean of {values.shape[1]} runs")
        ax.fill_between(xs_m, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    if runs > FEW_SEEDS:
        band = "95% bootstrap CI of the mean" if _band("ci") == "ci" else "min-max over runs"
        shown = f"mean over {runs} runs, band: {band}"
    else:
        shown = "one line per run" if runs > 1 else "one run"
    ax.set_xlabel(x)
    ax.set_ylabel("episode return")
    ax.set_title(f"{title + ': ' if title else ''}episode return ({shown})", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def plot_metric_grid(
    path: RunSource,
    out_png: str | Path,
    keys: Sequence[str],
    *,
    x: str = "env_steps",
    ncols: int = 3,
    title: str | None = None,
    band: str = "minmax",
) -> Path:
    """One subplot per metric in `keys` (losses, alpha, entropy...) of a single run; returns the PNG path."""
    if isinstance(keys, str) or not keys or not all(isinstance(k, str) for k in keys):
        raise ValueError(f"keys must be a non-empty list of metric names, got {keys!r}")
    if not isinstance(ncols, int) or ncols < 1:
        raise ValueError(f"ncols must be a positive int, got {ncols!r}")
    records = _records(path)
    ncols = min(ncols, len(keys))
    nrows = math.ceil(len(keys) / ncols)
    fig = Figure(figsize=(4.0 * ncols, 3.0 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for i, ax in enumerate(axes.ravel()):
        if i >= len(keys):
            ax.set_visible(False)
            continue
        key = keys[i]
        xs, mean, low, high, _ = curve(records, x=x, y=key, band=band)
        if xs.size == 0:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
        else:
            _draw(ax, xs, mean, low, high, key)
        ax.set_title(key, fontsize=9)
        ax.set_xlabel(x, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title + ' — ' if title else ''}{_BAND_TEXT[band]}", fontsize=10)
    return _save(fig, out_png)
