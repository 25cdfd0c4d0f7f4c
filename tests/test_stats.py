"""Aggregate statistics (through rliable): IQM by hand, bootstrap CI coverage / width / stratification, summarize,
IQM / mean intervals and the probability of improvement against rliable and direct computations."""

from __future__ import annotations

import numpy as np
import pytest

from mnse_jax.analysis.stats import aggregates, bootstrap_ci, improvement, iqm, summarize


def test_iqm_hand_computed() -> None:
    assert iqm([1, 2, 3, 4, 5, 6, 7, 8]) == pytest.approx(4.5)  # drop 2 each side: mean(3, 4, 5, 6)
    # n = 10: floor(10 / 4) = 2 dropped each side (rliable / scipy.trim_mean convention); outliers ignored.
    x = [-1000.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 1e6]
    assert iqm(x) == pytest.approx((1 + 2 + 3 + 4 + 5 + 6) / 6)
    assert iqm([[8, 1], [2, 7], [3, 6], [4, 5]]) == pytest.approx(4.5)  # (n_runs, n_tasks): flattened
    assert iqm([3.0]) == 3.0
    assert iqm(np.arange(3.0)) == pytest.approx(1.0)  # floor(3/4) = 0 trimmed -> plain mean


def test_bootstrap_ci_covers_true_mean_at_nominal_rate() -> None:
    """Monte Carlo: the 95% CI of the mean of 20 N(0, 1) draws covers 0 about 95% of the time."""
    rng = np.random.default_rng(123)
    trials = 300
    covered = 0
    for t in range(trials):
        lo, hi = bootstrap_ci(rng.normal(size=20), n_resamples=500, seed=t)
        covered += lo <= 0.0 <= hi
    rate = covered / trials
    assert 0.87 <= rate <= 0.99, rate  # percentile bootstrap slightly undercovers at n = 20 (~93%)


def test_bootstrap_ci_width_matches_normal_theory() -> None:
    """For the mean, the bootstrap SE is sigma_hat / sqrt(n) (ddof=0): CI ~ mean ± 1.96 SE."""
    x = np.random.default_rng(0).exponential(size=400)
    lo, hi = bootstrap_ci(x, n_resamples=20_000, seed=1)
    se = np.std(x) / np.sqrt(x.size)
    assert (hi - lo) / 2 == pytest.approx(1.96 * se, rel=0.06)
    assert (lo + hi) / 2 == pytest.approx(np.mean(x), abs=0.3 * se)
    lo90, hi90 = bootstrap_ci(x, n_resamples=20_000, seed=1, confidence=0.9)
    assert lo < lo90 < hi90 < hi


def test_bootstrap_ci_is_rliables_interval() -> None:
    """The IQM interval equals rliable's `get_interval_estimates` with NumPy's global generator seeded alike."""
    from rliable import library, metrics

    x = np.random.default_rng(5).normal(size=(7, 3))
    np.random.seed(2)  # rliable 1.2.0's stratified bootstrap draws from the global generator
    _, want = library.get_interval_estimates({"a": x}, metrics.aggregate_iqm, reps=300)
    assert bootstrap_ci(x, iqm, n_resamples=300, seed=2) == pytest.approx(np.ravel(want["a"]).tolist(), abs=1e-12)


def test_aggregates_points_and_intervals() -> None:
    x = np.random.default_rng(3).normal(size=(8,))
    out = aggregates({"a": x, "b": x + 10.0}, reps=500)
    assert out["a"]["iqm"] == pytest.approx(iqm(x)) and out["a"]["mean"] == pytest.approx(np.mean(x))
    assert out["b"]["mean"] == pytest.approx(np.mean(x) + 10.0) and out["a"]["n"] == 8
    for stat in ("iqm", "mean"):
        lo, hi = out["a"][stat + "_ci"]
        assert lo <= out["a"][stat] <= hi and hi > lo


def test_improvement_equals_the_direct_count() -> None:
    """P(X > Y) = (#{x_i > y_j} + #{x_i = y_j} / 2) / (n m), the Mann-Whitney statistic over all pairs."""
    x, y = np.array([1.0, 3.0, 5.0, 7.0]), np.array([2.0, 3.0, 4.0])
    direct = (np.sum(x[:, None] > y[None]) + 0.5 * np.sum(x[:, None] == y[None])) / (x.size * y.size)
    out = improvement(x, y, reps=500)
    assert out["p"] == pytest.approx(direct)
    assert out["ci"][0] <= out["p"] <= out["ci"][1]
    assert improvement(x + 100.0, y, reps=50)["p"] == 1.0


def test_stratified_bootstrap_resamples_within_tasks() -> None:
    """Task 1 is constant 10: stratified resamples always hold four 10s, so the mean lies in [5, 5.5]."""
    x = np.array([[0.0, 10.0], [0.0, 10.0], [0.0, 10.0], [1.0, 10.0]])  # (n_runs=4, n_tasks=2)
    lo, hi = bootstrap_ci(x, n_resamples=5000, seed=0)
    assert 5.0 <= lo <= hi <= 5.5
    assert hi > lo  # the single 1.0 in task 0 does get resampled
    # A generic statistic receives the (n_runs, n_tasks) matrix: mean of per-task maxima is 5 or 5.5 only.
    lo2, hi2 = bootstrap_ci(x, lambda s: float(np.mean(np.max(s, axis=0))), n_resamples=2000, seed=0)
    assert {lo2, hi2} <= {5.0, 5.5}


def test_bootstrap_ci_degenerate_and_deterministic() -> None:
    assert bootstrap_ci([4.0]) == (4.0, 4.0)
    x = np.random.default_rng(1).normal(size=10)
    assert bootstrap_ci(x, seed=3) == bootstrap_ci(x, seed=3)
    assert bootstrap_ci(x, seed=3) != bootstrap_ci(x, seed=4)


def test_summarize() -> None:
    x = np.array([1.0, 2.0, 3.0, 4.0, 10.0])
    s = summarize(x)
    assert set(s) == {"mean", "std", "median", "iqm", "ci_low", "ci_high", "n"}
    assert s["mean"] == pytest.approx(4.0)
    assert s["std"] == pytest.approx(np.sqrt((9 + 4 + 1 + 0 + 36) / 4))  # ddof = 1
    assert s["median"] == 3.0
    assert s["iqm"] == pytest.approx(3.0)  # floor(5/4) = 1 dropped each side: mean(2, 3, 4)
    assert s["n"] == 5 and isinstance(s["n"], int)
    assert s["ci_low"] <= s["mean"] <= s["ci_high"]
    assert summarize([7.0])["std"] == 0.0
    assert all(isinstance(v, (int, float)) for v in s.values())


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"x": []}, "non-empty"),
        ({"x": [1.0, np.nan]}, "finite"),
        ({"x": np.zeros((2, 2, 2))}, "shape"),
        ({"x": [1.0, 2.0], "confidence": 1.0}, "confidence"),
        ({"x": [1.0, 2.0], "n_resamples": 0}, "n_resamples"),
        ({"x": [1.0, 2.0], "statistic": 3}, "statistic"),
    ],
)
def test_bad_input(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        bootstrap_ci(**kwargs)


def test_bad_input_iqm_summarize() -> None:
    with pytest.raises(ValueError, match="finite"):
        iqm([np.inf])
    with pytest.raises(ValueError, match="non-empty"):
        summarize([])
