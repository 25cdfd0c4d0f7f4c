"""One word per planned comparison of two methods, computed from their runs' per-seed evaluation returns.

Each run directory holds K vmapped seeds; every evaluation record of its metrics.jsonl has `eval/episode_return`,
one value per seed (the mean over that evaluation's episodes). A comparison "A:B" reads both runs up to the last
evaluation step both reached (its horizon, so a run that went further is never compared on evaluations the other
lacks) and reduces each seed to three endpoints fixed in advance:

- `last3`: the mean of the seed's last three evaluations at or before the horizon;
- `all`: the mean over all its evaluations at or before the horizon;
- `at`: its evaluation at a given env step (the last one at or before it; the step used is reported).

Per comparison and endpoint: the IQM of A's and of B's seeds, IQM(A) - IQM(B) and the probability of improvement
P(A > B) (ties count half), each with a 95 % stratified percentile bootstrap interval from the same resamples (A's
and B's seeds drawn independently with replacement), a one-sided exact Mann-Whitney p for A > B and one for B > A,
and Holm's correction of each direction's p over all planned comparisons x endpoints. The statistics come from
rliable (`mnse_jax.analysis.stats`), the project's statistics dependency, so that these numbers are the ones the
RL literature reports (Agarwal et al., NeurIPS 2021) and match the project's other tables; the exact test is scipy's.

The word: "beats" only when the difference interval lies above 0, P's interval above 0.5 and the Holm-corrected
p(A > B) < 0.05; "behind" when the reverse holds (interval below 0, P's interval below 0.5, Holm-corrected
p(B > A) < 0.05); "level" when the IQM difference is 0 (as for identical seeds); otherwise "ahead, not significant"
or "behind, not significant" by the sign of the difference. Each direction is corrected over the planned family,
so under no difference at all the chance of either strong word in a family is at most 2 x 0.05 for the test part
(less with the two interval conditions, which must hold as well). The bootstrap seed is fixed: same runs, same
output.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ENDPOINTS = ("last3", "all", "at")
ALPHA = 0.05
WORDS = ("beats", "ahead, not significant", "level", "behind, not significant", "behind")


def eval_curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """The evaluation steps (E,) and per-seed returns (E, K) of a run directory's metrics.jsonl."""
    from mnse_jax.runner.metrics import read_metrics

    path = Path(run_dir) / "metrics.jsonl"
    if not path.is_file():
        raise ValueError(f"{run_dir}: no metrics.jsonl")
    evals = [r for r in read_metrics(path) if "eval/episode_return" in r]
    if not evals:
        raise ValueError(f"{run_dir}: no evaluation in metrics.jsonl")
    returns = np.array([np.ravel(np.asarray(r["eval/episode_return"], dtype=float)) for r in evals])  # (E, K)
    return np.array([int(r["env_steps"]) for r in evals]), returns


def endpoints(steps: np.ndarray, returns: np.ndarray, at_steps: int, horizon: int | None = None) -> dict[str, Any]:
    """Per-seed values (K,) of each endpoint from evaluations `steps` (E,) and `returns` (E, K), read up to
    `horizon` (default: all); with the env steps each one used."""
    keep = steps <= (steps[-1] if horizon is None else horizon)
    if not keep.any():
        raise ValueError(f"no evaluation at or before the horizon {horizon} (the first is at {int(steps[0])})")
    steps, returns = steps[keep], returns[keep]
    at = steps <= at_steps
    if not at.any():
        raise ValueError(f"no evaluation at or before env step {at_steps} (the first is at {int(steps[0])})")
    i = int(np.flatnonzero(at)[-1])
    last = returns[-3:]  # (<=3, K)
    return {
        "last3": {"values": last.mean(axis=0).tolist(), "steps": steps[-3:].tolist()},
        "all": {"values": returns.mean(axis=0).tolist(), "steps": [int(steps[0]), int(steps[-1])]},
        "at": {"values": returns[i].tolist(), "steps": [int(steps[i])]},
    }


def mann_whitney_greater(x: Sequence[float], y: Sequence[float]) -> float:
    """One-sided exact Mann-Whitney p for "x tends to exceed y" (scipy; exact null distribution, no tie correction)."""
    from scipy import stats

    return float(stats.mannwhitneyu(x, y, alternative="greater", method="exact").pvalue)


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p values, in the input's order: the i-th smallest p times (m - i + 1), made
    non-decreasing along the sorted order and capped at 1."""
    p = np.asarray(pvalues, dtype=float)
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    out = np.empty(m)
    out[order] = adjusted
    return out.tolist()


def word(row: Mapping[str, Any], alpha: float = ALPHA) -> str:
    """The verdict of one comparison at one endpoint (see the module docstring)."""
    lo, hi = row["iqm_difference_ci"]
    p_lo, p_hi = row["p_improvement_ci"]
    if lo > 0 and p_lo > 0.5 and row["p_holm"] < alpha:
        return "beats"
    if hi < 0 and p_hi < 0.5 and row["p_reverse_holm"] < alpha:
        return "behind"
    scale = max(abs(row["iqm_a"]), abs(row["iqm_b"]), 1.0)
    if abs(row["iqm_difference"]) <= 1e-12 * scale:
        return "level"
    return "ahead, not significant" if row["iqm_difference"] > 0 else "behind, not significant"


def parse_comparison(spec: str, labels: Sequence[str]) -> tuple[str, str]:
    """ "A:B" -> (A, B), both labels of `labels`."""
    a, sep, b = spec.partition(":")
    if not sep or not a or not b or a == b:
        raise ValueError(f"comparison {spec!r} is not A:B with two different labels")
    for name in (a, b):
        if name not in labels:
            raise ValueError(f"comparison {spec!r} names {name!r}; allowed: {', '.join(labels)}")
    return a, b


def verdicts(
    curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
    comparisons: Sequence[tuple[str, str]],
    at_steps: int,
    *,
    reps: int = 10_000,
    seed: int = 0,
    alpha: float = ALPHA,
) -> dict[str, Any]:
    """Every planned comparison at every endpoint, Holm-corrected over all of them. `curves`: label -> (steps (E,),
    returns (E, K)) from `eval_curve`."""
    from mnse_jax.analysis import stats

    rows = []
    for (a, b), endpoint in itertools.product(comparisons, ENDPOINTS):
        horizon = int(min(curves[a][0][-1], curves[b][0][-1]))
        ea, eb = (endpoints(*curves[name], at_steps, horizon)[endpoint] for name in (a, b))
        x, y = ea["values"], eb["values"]
        rows.append(
            {
                "a": a,
                "b": b,
                "endpoint": endpoint,
                "horizon": horizon,
                "steps_a": ea["steps"],
                "steps_b": eb["steps"],
                "seeds_a": len(x),
                "seeds_b": len(y),
                "iqm_a": stats.iqm(x),
                "iqm_b": stats.iqm(y),
                **stats.difference(x, y, reps=reps, seed=seed),
                "p": mann_whitney_greater(x, y),
                "p_reverse": mann_whitney_greater(y, x),
                "values_a": x,
                "values_b": y,
            }
        )
    for key in ("p", "p_reverse"):
        for row, adjusted in zip(rows, holm([r[key] for r in rows]), strict=True):
            row[f"{key}_holm"] = adjusted
    for row in rows:
        row["verdict"] = word(row, alpha)
    settings = {"at_steps": at_steps, "reps": reps, "bootstrap_seed": seed, "confidence": 0.95, "alpha": alpha}
    return {"settings": settings, "family_size": len(rows), "comparisons": rows}


def methods_table(curves: Mapping[str, tuple[np.ndarray, np.ndarray]], at_steps: int) -> str:
    """Markdown: per method, its seeds, last evaluation step and each endpoint's IQM [range over seeds]."""
    from mnse_jax.analysis import stats

    head = "| method | seeds | last evaluation | last three evaluations | all evaluations | at step |"
    lines = [
        "IQM over seeds of each per-seed endpoint, read over the run's own evaluations; "
        "**[low, high] = the range over seeds**.",
        "",
        head,
        "|---|---:|---:|---|---|---|",
    ]
    for label, (steps, returns) in curves.items():
        ends = endpoints(steps, returns, at_steps)
        cells = [_iqm_range(stats.iqm(ends[e]["values"]), ends[e]["values"]) for e in ENDPOINTS]
        cells[2] += f" ({ends['at']['steps'][0]})"
        lines.append(f"| {label} | {returns.shape[1]} | {int(steps[-1])} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _iqm_range(value: float, values: Sequence[float]) -> str:
    return f"{value:.1f} [{min(values):.1f}, {max(values):.1f}]"


def _steps(steps: Sequence[int]) -> str:
    return f"{steps[0]}" if len(steps) == 1 else f"{steps[0]}-{steps[-1]}"


def comparisons_table(result: Mapping[str, Any]) -> str:
    """Markdown: one line per comparison and endpoint, with its word."""
    s = result["settings"]
    lines = [
        f"Holm's correction over {result['family_size']} one-sided tests per direction (comparisons x endpoints); "
        f"**[low, high] = 95 % stratified percentile bootstrap interval** ({s['reps']} resamples, seed "
        f"{s['bootstrap_seed']}); p: one-sided exact Mann-Whitney for A > B.",
        "",
        "| A vs B | endpoint (env steps) | IQM A | IQM B | IQM A - IQM B [interval] | P(A > B) [interval] | p | "
        "Holm p | verdict |",
        "|---|---|---:|---:|---|---|---:|---:|---|",
    ]
    names = {"last3": "last three", "all": "all evaluations", "at": "at step"}
    for r in result["comparisons"]:
        steps = (
            _steps(r["steps_a"]) if r["steps_a"] == r["steps_b"] else f"{_steps(r['steps_a'])} / {_steps(r['steps_b'])}"
        )
        lo, hi = r["iqm_difference_ci"]
        p_lo, p_hi = r["p_improvement_ci"]
        cells = [
            f"{r['a']} vs {r['b']} ({r['seeds_a']} vs {r['seeds_b']} seeds)",
            f"{names[r['endpoint']]} ({steps})",
            f"{r['iqm_a']:.1f}",
            f"{r['iqm_b']:.1f}",
            f"{r['iqm_difference']:.1f} [{lo:.1f}, {hi:.1f}]",
            f"{r['p_improvement']:.2f} [{p_lo:.2f}, {p_hi:.2f}]",
            f"{r['p']:.2g}",
            f"{r['p_holm']:.2g}",
            f"**{r['verdict']}**" if r["verdict"] in ("beats", "behind") else r["verdict"],
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
