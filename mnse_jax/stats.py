"""rliable-style aggregate statistics of final returns over seeds (and optionally tasks).

Follows Agarwal et al., "Deep RL at the Edge of the Statistical Precipice" (NeurIPS 2021) and its `rliable`
library:
- `iqm` is `scipy.stats.trim_mean(x, 0.25, axis=None)` exactly as `rliable.metrics.aggregate_iqm`: it drops
  floor(n/4) values from each end and averages the rest (for n not divisible by 4 this is not the fractionally
  weighted interquartile mean; we match rliable so numbers are comparable with published ones).
- `bootstrap_ci` is rliable's stratified percentile bootstrap: for a score matrix of shape (n_runs, n_tasks)
  the runs of each task are resampled with replacement independently (strata = tasks); a 1-D input is one
  task.

Why not `rliable` itself: `pip install rliable` (1.2.0) pulls arch, statsmodels, pandas, seaborn, formulaic,
patsy, narwhals and wrapt (~490 MB) and then fails to import on this stack (arch 7.2 is incompatible with
pandas 3: `deprecate_kwarg() missing 1 required positional argument`). The algorithm is ~30 lines of numpy, so
it lives here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy import stats as sp_stats

__all__ = ["bootstrap_ci", "iqm", "summarize"]


def _as_scores(x: Any) -> np.ndarray:
    """Validate and convert scores to a float64 array of shape (n_runs,) or (n_runs, n_tasks)."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim not in (1, 2):
        raise ValueError(f"scores must have shape (n_runs,) or (n_runs, n_tasks), got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"scores must be non-empty, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"scores must be finite, got {int(np.sum(~np.isfinite(arr)))} NaN/inf value(s)")
    return arr


def iqm(x: Any) -> float:
    """Interquartile mean of all scores (rliable's definition: 25% trimmed mean over the flattened array)."""
    arr = _as_scores(x)
    return float(sp_stats.trim_mean(arr, proportiontocut=0.25, axis=None))


def _iqm_axis1(samples: np.ndarray) -> np.ndarray:
    """Batched IQM over axis 1 of (R, N)."""
    return sp_stats.trim_mean(samples, proportiontocut=0.25, axis=1)


# Statistics that aggregate the flattened score matrix; for these the (R, n_runs, n_tasks) resamples are
# reduced in one vectorised call instead of R Python calls.
_FLAT_BATCHED: dict[Callable[..., Any], Callable[[np.ndarray], np.ndarray]] = {
    np.mean: lambda s: np.mean(s, axis=1),
    np.median: lambda s: np.median(s, axis=1),
    iqm: _iqm_axis1,
}


def bootstrap_ci(
    x: Any,
    statistic: Callable[[np.ndarray], float] = np.mean,
    n_resamples: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Stratified percentile bootstrap confidence interval (low, high) of `statistic(x)`.

    x: scores of shape (n_runs,) or (n_runs, n_tasks); runs are resampled with replacement within each task.
    statistic: maps an array shaped like x to a scalar (np.mean, np.median and `iqm` are vectorised).
    A single run gives the degenerate interval (s, s).
    """
    arr = _as_scores(x)
    if not isinstance(n_resamples, (int, np.integer)) or n_resamples < 1:
        raise ValueError(f"n_resamples must be a positive int, got {n_resamples!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if not callable(statistic):
        raise ValueError(f"statistic must be callable, got {statistic!r}")
    mat = arr[:, None] if arr.ndim == 1 else arr  # (n_runs, n_tasks)
    n_runs, n_tasks = mat.shape
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_runs, size=(n_resamples, n_runs, n_tasks))  # (R, n_runs, n_tasks)
    samples = np.take_along_axis(mat[None], idx, axis=1)  # (R, n_runs, n_tasks)
    batched = _FLAT_BATCHED.get(statistic)
    if batched is not None:
        boot = np.asarray(batched(samples.reshape(n_resamples, -1)), dtype=np.float64)  # (R,)
    else:
        shaped = samples[:, :, 0] if arr.ndim == 1 else samples
        boot = np.array([float(statistic(s)) for s in shaped])  # (R,)
    alpha = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(boot, [alpha, 100.0 - alpha])
    return float(low), float(high)


def summarize(x: Any, *, n_resamples: int = 2000, confidence: float = 0.95, seed: int = 0) -> dict[str, float | int]:
    """Summary of final scores: mean, std (ddof=1; 0 for one run), median, iqm, bootstrap CI of the mean, n.

    `ci_low` / `ci_high` bound the mean (stratified percentile bootstrap, see `bootstrap_ci`).
    """
    arr = _as_scores(x)
    low, high = bootstrap_ci(arr, np.mean, n_resamples=n_resamples, confidence=confidence, seed=seed)
    n = int(arr.shape[0])
    return {
        "mean": float(np.mean(arr)),
        "std": float(np.std(arr, ddof=1)) if arr.size > 1 else 0.0,
        "median": float(np.median(arr)),
        "iqm": iqm(arr),
        "ci_low": low,
        "ci_high": high,
        "n": n,
    }
