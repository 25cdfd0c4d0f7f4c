"""A figure's results from its streamed files alone: every run's curve from the metrics.jsonl of its job (a stopped
or killed job gives its finished chunks), rliable statistics of the final evaluation returns per group (env and
EAP, env, or env and N), the probability of improvement of MNSE over each baseline, a JSON and a markdown table.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from experiments.paper.runner import JOB_FILE
from mnse_jax.runner.host_io import METRICS_FILE
from mnse_jax.runner.metrics import read_metrics

RETURN = "eval/episode_return"


def _per_run(value: Any, n: int) -> list:
    return list(value) if isinstance(value, list) else [value] * n


def job_runs(run_dir: Path) -> list[dict[str, Any]]:
    """One entry per run of a job directory: labels, the evaluation curve, the final return, finished or not."""
    job = json.loads((run_dir / JOB_FILE).read_text())
    path = run_dir / METRICS_FILE
    records = read_metrics(path) if path.is_file() else []
    if not records:
        return []
    n = job["runs"]
    evals = [r for r in records if RETURN in r]
    first = records[0]
    seeds, eaps = _per_run(first["run_seed"], n), _per_run(first["run_eap"], n)
    coefs = _per_run(first.get("run_bonus_coef"), n)
    runs = []
    for i in range(n):
        curve = [_per_run(r[RETURN], n)[i] for r in evals]
        runs.append(
            {
                "figure": job["figure"],
                "env": job["env"],
                "algo": job["algo"],
                "job": job["name"],
                "seed": seeds[i],
                "eap": eaps[i],
                "N": job["meta"].get("N"),
                "bonus_coef": coefs[i],
                "env_steps": [r["env_steps"] for r in evals],
                "eval_return": curve,
                "final_eval_return": next((v for v in reversed(curve) if v is not None), None),
                "final_env_steps": evals[-1]["env_steps"] if evals else 0,
                "steps": job["steps"],
                "finished": bool(evals) and evals[-1]["env_steps"] >= job["steps"],
            }
        )
    return runs


def collect(out: Path, figure: str) -> list[dict[str, Any]]:
    """Every run of `figure` under `out` (jobs in name order)."""
    root = out / figure
    dirs = sorted(p.parent for p in root.glob(f"*/*/{JOB_FILE}")) if root.is_dir() else []
    return [run for d in dirs for run in job_runs(d)]


def group_of(run: dict[str, Any]) -> str:
    """The cell a run's final return is compared in: env and EAP (fig4), env (fig3), env and N (fig5)."""
    if run["figure"] == "fig4":
        return f"{run['env']} eap={run['eap']:g}"
    if run["figure"] == "fig5":
        return f"{run['env']} N={run['N']}"
    return run["env"]


def label(run: dict[str, Any]) -> str:
    """The algorithm as reported: Figure 4's PPO at its own budget apart from PPO at the figure's budget."""
    return "ppo_own" if run["job"].startswith("ppo_own") else run["algo"]


def statistics(runs: list[dict[str, Any]], *, reps: int = 2000) -> dict[str, Any]:
    """Per group and algorithm: IQM and mean with 95 % stratified bootstrap intervals; P(MNSE > each baseline)."""
    from mnse_jax.analysis.stats import aggregates, improvement

    cells: dict[str, dict[str, list[float]]] = {}
    steps: dict[str, dict[str, int]] = {}
    for run in runs:
        if run["final_eval_return"] is None or run["job"].endswith("-select"):
            continue
        g, a = group_of(run), label(run)
        cells.setdefault(g, {}).setdefault(a, []).append(float(run["final_eval_return"]))
        steps.setdefault(g, {})[a] = min(steps.get(g, {}).get(a, run["final_env_steps"]), run["final_env_steps"])
    out: dict[str, Any] = {}
    for g, by_algo in cells.items():
        stats = aggregates({a: np.asarray(v) for a, v in by_algo.items()}, reps=reps)
        for a in stats:
            stats[a]["min_final_env_steps"] = steps[g][a]
        poi = {}
        if "mnse" in by_algo:
            for a, v in by_algo.items():
                if a != "mnse":
                    poi[a] = improvement(by_algo["mnse"], v, reps=reps)
        out[g] = {"algos": stats, "p_mnse_better": poi}
    return out


def markdown(figure: str, stats: dict[str, Any], runs: list[dict[str, Any]]) -> str:
    """One row per group: IQM [95 % CI] and mean per algorithm, then P(MNSE > baseline) [CI]."""
    algos = sorted({a for cell in stats.values() for a in cell["algos"]})
    baselines = sorted({a for cell in stats.values() for a in cell["p_mnse_better"]})
    head = ["group", *[f"{a} IQM [95% CI] / mean (n)" for a in algos], *[f"P(MNSE > {b})" for b in baselines]]
    lines = [
        f"{figure}: final evaluation return per run; IQM and mean with 95 % stratified bootstrap intervals "
        "(rliable); P(MNSE > X) is the probability of improvement with its interval. A run that had not finished "
        "is counted at its last evaluation (`*`: some runs of the cell stopped early).",
        "",
        "| " + " | ".join(head) + " |",
        "| " + " | ".join("---" for _ in head) + " |",
    ]
    totals = {(group_of(r), label(r)): r["steps"] for r in runs}
    for g, cell in stats.items():
        row = [g]
        for a in algos:
            s = cell["algos"].get(a)
            if s is None:
                row.append("-")
                continue
            partial = "*" if s["min_final_env_steps"] < totals.get((g, a), 0) else ""
            lo, hi = s["iqm_ci"]
            row.append(f"{s['iqm']:.1f} [{lo:.1f}, {hi:.1f}] / {s['mean']:.1f} ({s['n']}){partial}")
        for b in baselines:
            p = cell["p_mnse_better"].get(b)
            row.append("-" if p is None else f"{p['p']:.2f} [{p['ci'][0]:.2f}, {p['ci'][1]:.2f}]")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def chosen_coefs(out: Path) -> dict[str, dict[str, Any]]:
    """Figure 3's bonus coefficients from the selection jobs' files: per env and algorithm the coefficient with the
    highest mean final evaluation return over the selection seeds (never the reported ones), and every mean."""
    picks: dict[str, dict[str, Any]] = {}
    for run in collect(out, "fig3"):
        if not run["job"].endswith("-select") or run["final_eval_return"] is None:
            continue
        entry = picks.setdefault(run["env"], {}).setdefault(run["algo"], {"by_coef": {}, "seeds": set()})
        entry["by_coef"].setdefault(f"{run['bonus_coef']:g}", []).append(run["final_eval_return"])
        entry["seeds"].add(run["seed"])
        entry.setdefault("finished", True)
        entry["finished"] &= run["finished"]
    for by_algo in picks.values():
        for entry in by_algo.values():
            means = {c: float(np.mean(v)) for c, v in entry["by_coef"].items()}
            entry.update(coef=float(max(means, key=means.get)), mean_by_coef=means, seeds=sorted(entry["seeds"]))
    return picks
