"""Verdicts of planned comparisons: endpoints, IQM, exact Mann-Whitney, Holm and the word, on synthetic seeds."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mnse_jax.analysis import verdicts as v

ROOT = Path(__file__).resolve().parents[1]
STEPS = np.array([50_000, 100_000, 150_000, 200_000, 250_000])


def curve(base: np.ndarray, slope: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Evaluations at STEPS of seeds whose return is `base` (K,) plus `slope` per evaluation."""
    return STEPS, base[None, :] + slope * np.arange(len(STEPS))[:, None]  # (E, K)


def write_run(path: Path, steps: np.ndarray, returns: np.ndarray) -> Path:
    """A run directory whose metrics.jsonl has a training row and an evaluation row per step."""
    path.mkdir(parents=True)
    with (path / "metrics.jsonl").open("w") as f:
        for step, ret in zip(steps, returns, strict=True):
            f.write(json.dumps({"env_steps": int(step) - 10, "alpha": [0.1] * len(ret)}) + "\n")
            f.write(json.dumps({"env_steps": int(step), "eval/episode_return": ret.tolist()}) + "\n")
    return path


def test_endpoints_by_hand():
    """last3 = mean of the last three evaluations, all = mean of all, at = the last evaluation at or before the
    step (reported); a horizon cuts the evaluations after it."""
    steps = np.array([10, 20, 30, 40])
    returns = np.array([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0], [8.0, 80.0]])  # (E=4, K=2)
    ends = v.endpoints(steps, returns, at_steps=25)
    assert ends["last3"]["values"] == [13 / 3, 130 / 3] and ends["last3"]["steps"] == [20, 30, 40]
    assert ends["all"]["values"] == [3.5, 35.0]
    assert ends["at"]["values"] == [2.0, 20.0] and ends["at"]["steps"] == [20]
    cut = v.endpoints(steps, returns, at_steps=100, horizon=30)
    assert cut["last3"]["values"] == [2.0, 20.0] and cut["at"]["steps"] == [30] and cut["all"]["values"] == [2.0, 20.0]
    with pytest.raises(ValueError, match="no evaluation at or before env step 5"):
        v.endpoints(steps, returns, at_steps=5)
    with pytest.raises(ValueError, match="no evaluation at or before the horizon 5"):
        v.endpoints(steps, returns, at_steps=100, horizon=5)


def test_iqm_by_hand():
    """IQM of 8 seeds drops the 2 lowest and 2 highest (floor(n/4) per end) and averages the rest."""
    from mnse_jax.analysis.stats import iqm

    x = [100.0, -50.0, 3.0, 7.0, 5.0, 1.0, 9.0, 2.0]  # sorted: -50 1 2 3 5 7 9 100
    assert iqm(x) == pytest.approx((2 + 3 + 5 + 7) / 4)


def brute_force_p(x: list[float], y: list[float]) -> float:
    """P(U >= u_obs) under the null: every way of choosing which of the pooled ranks belong to x, equally likely."""
    pooled = np.concatenate([x, y])
    ranks = np.argsort(np.argsort(pooled)) + 1  # no ties in these samples
    n, m = len(x), len(y)
    u_of = lambda r: sum(r) - n * (n + 1) / 2
    observed = u_of(ranks[:n])
    hits = sum(u_of(c) >= observed for c in itertools.combinations(range(1, n + m + 1), n))
    return hits / math.comb(n + m, n)


@pytest.mark.parametrize(
    "x,y",
    [([5.1, 3.2, 8.0, 7.7], [1.0, 2.5, 6.1, 4.4, 0.3]), ([0.1, 0.2, 0.9], [0.5, 0.6, 0.7]), ([1.0, 2.0], [3.0, 4.0])],
)
def test_exact_mann_whitney_against_enumeration(x, y):
    """The one-sided exact p equals the share of all rank assignments with a U at least the observed one."""
    assert v.mann_whitney_greater(x, y) == pytest.approx(brute_force_p(x, y), abs=1e-12)


def test_holm_by_hand():
    """p = [0.01, 0.04, 0.03, 0.005]: sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 = 0.02, 0.03, 0.06, 0.04;
    running maximum 0.02, 0.03, 0.06, 0.06; capped at 1."""
    assert v.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert v.holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])  # 0.5 x 2 caps at 1, and 0.9 may not fall below it
    assert v.holm([0.02, 0.9]) == pytest.approx([0.04, 0.9])
    assert v.holm([0.2]) == [0.2]
    multipletests = pytest.importorskip("statsmodels.stats.multitest").multipletests
    p = np.random.default_rng(0).uniform(0, 0.2, size=9)
    np.testing.assert_allclose(v.holm(p), multipletests(p, method="holm")[1])


BASE = np.array([100.0, 130.0, 90.0, 115.0, 105.0, 95.0, 125.0, 110.0, 120.0, 85.0, 101.0, 117.0])


def test_large_shift_beats_same_sample_level_reversed_behind():
    """12 seeds: A = B + 500 beats B; B against A is behind; a run against a copy of itself is level; a small
    shift inside the seeds' spread is only ahead, not significant. Holm over 3 comparisons x 3 endpoints."""
    curves = {"a": curve(BASE + 500.0), "b": curve(BASE), "b2": curve(BASE.copy()), "c": curve(BASE + 3.0)}
    result = v.verdicts(curves, [("a", "b"), ("b", "a"), ("b", "b2"), ("c", "b")], at_steps=200_000, reps=500)
    assert result["family_size"] == 12
    words = {(r["a"], r["b"], r["endpoint"]): r["verdict"] for r in result["comparisons"]}
    for endpoint in v.ENDPOINTS:
        assert words["a", "b", endpoint] == "beats"
        assert words["b", "a", endpoint] == "behind"
        assert words["b", "b2", endpoint] == "level"
        assert words["c", "b", endpoint] == "ahead, not significant"
    row = next(r for r in result["comparisons"] if (r["a"], r["b"], r["endpoint"]) == ("a", "b", "at"))
    assert row["steps_a"] == [200_000] and row["iqm_difference"] == pytest.approx(500.0)
    assert row["p_improvement"] == 1.0 and row["p"] == pytest.approx(1 / math.comb(24, 12))
    assert row["p_holm"] == pytest.approx(min(1.0, row["p"] * 12)) or row["p_holm"] >= row["p"]


def test_each_condition_is_needed_for_beats():
    """A clear shift with too few seeds for the corrected test (2 against 2: the smallest exact p is 1/6) is only
    ahead; the word needs the interval, P's interval and the Holm p together."""
    curves = {"a": curve(np.array([500.0, 520.0])), "b": curve(np.array([100.0, 110.0]))}
    result = v.verdicts(curves, [("a", "b")], at_steps=200_000, reps=500)
    for row in result["comparisons"]:
        assert row["iqm_difference_ci"][0] > 0 and row["p"] == pytest.approx(1 / 6)
        assert row["verdict"] == "ahead, not significant"
    row = {"iqm_a": 2.0, "iqm_b": 1.0, "iqm_difference": 1.0, "iqm_difference_ci": [0.5, 1.5], "p_holm": 0.01}
    assert v.word({**row, "p_improvement_ci": [0.6, 1.0], "p_reverse_holm": 1.0}) == "beats"
    assert v.word({**row, "p_improvement_ci": [0.5, 1.0], "p_reverse_holm": 1.0}) == "ahead, not significant"
    assert v.word({**row, "iqm_difference_ci": [-0.1, 1.5], "p_improvement_ci": [0.6, 1.0], "p_reverse_holm": 1.0}) == (
        "ahead, not significant"
    )


def test_the_horizon_is_the_shorter_run(tmp_path):
    """A run that went further is read only up to the other's last evaluation."""
    long = curve(BASE, slope=10.0)
    short = (STEPS[:3], np.tile(BASE, (3, 1)))
    result = v.verdicts({"long": long, "short": short}, [("long", "short")], at_steps=200_000, reps=200)
    rows = {r["endpoint"]: r for r in result["comparisons"]}
    assert all(r["horizon"] == 150_000 for r in rows.values())
    assert rows["last3"]["steps_a"] == [50_000, 100_000, 150_000] and rows["at"]["steps_a"] == [150_000]
    assert rows["all"]["iqm_difference"] == pytest.approx(10.0)  # (0 + 10 + 20) / 3


def test_deterministic_output_and_command_line(tmp_path, capsys):
    """The command writes markdown and JSON; the same runs give the same JSON numbers; bad input is one line with
    exit status 2."""
    from experiments import verdicts as cli

    a = write_run(tmp_path / "a", *curve(BASE + 500.0))
    b = write_run(tmp_path / "b", *curve(BASE))
    argv = ["--at-steps", "200000", "--reps", "300", f"a={a}", "--compare", "a:b", f"b={b}"]
    out = []
    for i in range(2):
        cli.main([*argv, "--out", str(tmp_path / f"v{i}.md")])
        out.append(json.loads((tmp_path / f"v{i}.json").read_text())["comparisons"])
    assert out[0] == out[1] and [r["verdict"] for r in out[0]] == ["beats"] * 3
    table = (tmp_path / "v0.md").read_text()
    assert "range over seeds" in table and "95 % stratified percentile bootstrap interval" in table
    capsys.readouterr()
    for bad, message in [
        (["--compare", "a:z"], "names 'z'; allowed: a, b"),
        (["--compare", "ab"], "is not A:B"),
        (["--at-steps", "10"], "no evaluation at or before env step 10"),
        (["--reps", "0"], "--reps 0: allowed: a positive integer"),
    ]:
        with pytest.raises(SystemExit) as exit_info:
            cli.main([*argv, *bad])
        err = capsys.readouterr().err
        assert exit_info.value.code == 2 and message in err.splitlines()[-1], err
