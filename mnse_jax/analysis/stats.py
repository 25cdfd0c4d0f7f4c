"""Aggregate statistics of final returns over seeds (and optionally tasks), through `rliable` (Agarwal et al., "Deep
RL at the Edge of the Statistical Precipice", NeurIPS 2021).

- `iqm`: `rliable.metrics.aggregate_iqm` (scipy's 25 % trimmed mean of the flattened scores: it drops floor(n/4)
  values from each end, so for n not divisible by 4 it is not the fractionally weighted interquartile mean).
- `bootstrap_ci`: rliable's stratified percentile bootstrap (`rliable.library.StratifiedBootstrap`): for a score
  matrix of shape (n_runs, n_tasks) the runs of each task are resampled with replacement independently (strata =
  tasks); a 1-D input is one task.
- `aggregates`: IQM and mean with 95 % stratified bootstrap intervals per algorithm (`get_interval_estimates`).
- `improvement`: the probability of improvement P(X > Y) of one algorithm over another, with its interval.
- `difference`: IQM(X) - IQM(Y) and P(X > Y), each with its interval, from the same independent resamples of X's
  and Y's runs (`rliable.library.StratifiedIndependentBootstrap` through `get_interval_estimates`).

rliable 1.2.0's `StratifiedBootstrap` draws its indices from NumPy's global generator and ignores its
`random_state`, so every function here seeds that generator with its `seed` for the call and restores its state
afterwards (`_seeded`): same seed, same interval. rliable 1.2.0 pins `arch<8`, and arch 7.x fails to import
with pandas 3, hence the `pandas<3` pin beside it in the `experiments` and `test` extras. rliable is imported
when a statistic is first computed, not with this module.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import numpy as np

__all__ = ["aggregates", "bootstrap_ci", "difference", "improvement", "iqm", "summarize"]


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


def _matrix(x: Any) -> np.ndarray:
    arr = _as_scores(x)
    return arr[:, None] if arr.ndim == 1 else arr


@contextlib.contextmanager
def _seeded(seed: int) -> Iterator[np.random.RandomState]:
    """NumPy's global generator seeded with `seed` (rliable's stratified bootstrap draws from it), then restored;
    yields a RandomState of `seed` for rliable's `random_state` arguments. arch's FutureWarning about rliable's
    `random_state` argument (rliable 1.2.0 passes it; nothing here can change that) is muted meanwhile."""
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
            yield np.random.RandomState(seed)
    finally:
        np.random.set_state(saved)


def iqm(x: Any) -> float:
    """Interquartile mean of all scores (rliable's `aggregate_iqm` of the flattened array)."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(_as_scores(x)))


def bootstrap_ci(
    x: Any,
    statistic: Callable[[np.ndarray], float] = np.mean,
    n_resamples: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Stratified percentile bootstrap confidence interval (low, high) of `statistic(x)` (rliable's bootstrap).

    x: scores of shape (n_runs,) or (n_runs, n_tasks); runs are resampled with replacement within each task.
    statistic: maps an array shaped like x to a scalar. A single run gives the degenerate interval (s, s).
    """
    from rliable import library

    arr = _as_scores(x)
    if not isinstance(n_resamples, (int, np.integer)) or n_resamples < 1:
        raise ValueError(f"n_resamples must be a positive int, got {n_resamples!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if not callable(statistic):
        raise ValueError(f"statistic must be callable, got {statistic!r}")
    flat = arr.ndim == 1
    fn = (lambda m: statistic(m[:, 0])) if flat else statistic
    with _seeded(seed) as state:
        boot = library.StratifiedBootstrap(_matrix(arr), random_state=state)
        low, high = boot.conf_int(
            lambda m: np.atleast_1d(np.asarray(fn(m), np.float64)),
            reps=n_resamples,
            size=confidence,
            method="percentile",
        )
    return float(np.ravel(low)[0]), float(np.ravel(high)[0])


def aggregates(
    scores: Mapping[str, Any], *, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> dict[str, dict[str, Any]]:
    """Per algorithm: IQM and mean of its (n_runs,) or (n_runs, n_tasks) scores, each with its stratified bootstrap
    interval (`rliable.library.get_interval_estimates`), and the number of runs."""
    from rliable import library, metrics

    mats = {name: _matrix(x) for name, x in scores.items()}
    both = lambda m: np.array([metrics.aggregate_iqm(m), metrics.aggregate_mean(m)])
    with _seeded(seed) as state:
        point, interval = library.get_interval_estimates(
            mats, both, reps=reps, confidence_interval_size=confidence, random_state=state
        )
    out: dict[str, dict[str, Any]] = {}
    for name, mat in mats.items():
        lo, hi = np.asarray(interval[name], dtype=np.float64)  # (2 statistics,) each
        out[name] = {
            "iqm": float(point[name][0]),
            "iqm_ci": [float(lo[0]), float(hi[0])],
            "mean": float(point[name][1]),
            "mean_ci": [float(lo[1]), float(hi[1])],
            "n": int(mat.shape[0]),
        }
    return out


def improvement(x: Any, y: Any, *, reps: int = 2000, confidence: float = 0.95, seed: int = 0) -> dict[str, Any]:
    """P(X > Y) (ties count half; averaged over tasks) of scores x over scores y, with its stratified bootstrap
    interval (`rliable.metrics.probability_of_improvement` through `get_interval_estimates`)."""
    from rliable import library, metrics

    pair = {"x,y": (_matrix(x), _matrix(y))}
    with _seeded(seed) as state:
        point, interval = library.get_interval_estimates(
            pair, metrics.probability_of_improvement, reps=reps, confidence_interval_size=confidence, random_state=state
        )
    lo, hi = np.ravel(np.asarray(interval["x,y"], dtype=np.float64))
    return {"p": float(point["x,y"]), "ci": [float(lo), float(hi)]}


def difference(x: Any, y: Any, *, reps: int = 2000, confidence: float = 0.95, seed: int = 0) -> dict[str, Any]:
    """IQM(x) - IQM(y) and P(X > Y) with their stratified percentile bootstrap intervals: each resample draws x's
    runs and y's runs with replacement, independently and within each task, and both statistics are computed from
    it, so the two intervals come from the same resamples."""
    from rliable import library, metrics

    pair = {"x,y": (_matrix(x), _matrix(y))}
    both = lambda a, b: np.array(
        [metrics.aggregate_iqm(a) - metrics.aggregate_iqm(b), metrics.probability_of_improvement(a, b)]
    )
    with _seeded(seed) as state:
        point, interval = library.get_interval_estimates(
            pair, both, reps=reps, confidence_interval_size=confidence, random_state=state
        )
    lo, hi = np.asarray(interval["x,y"], dtype=np.float64)  # (2 statistics,) each
    return {
        "iqm_difference": float(point["x,y"][0]),
        "iqm_difference_ci": [float(lo[0]), float(hi[0])],
        "p_improvement": float(point["x,y"][1]),
        "p_improvement_ci": [float(lo[1]), float(hi[1])],
    }


def summarize(x: Any, *, n_resamples: int = 2000, confidence: float = 0.95, seed: int = 0) -> dict[str, float | int]:
    """Summary of final scores: mean, std (ddof=1; 0 for one run), median, iqm, bootstrap CI of the mean, n.

    `ci_low` / `ci_high` bound the mean (stratified percentile bootstrap, see `bootstrap_ci`).
    """
    arr = _as_scores(x)
    low, high = bootstrap_ci(arr, np.mean, n_resamples=n_resamples, confidence=confidence, seed=seed)
    return {
        "mean": float(np.mean(arr)),
        "std": float(np.std(arr, ddof=1)) if arr.size > 1 else 0.0,
        "median": float(np.median(arr)),
        "iqm": iqm(arr),
        "ci_low": low,
        "ci_high": high,
        "n": int(arr.shape[0]),
    }
