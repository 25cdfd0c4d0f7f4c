"""Figures from committed result folders (runs on the CPU, so the GPU host needs no matplotlib).

    python -m experiments.plot_results results/ant_sac_vs_brax       # ours vs Brax SAC learning curves
    python -m experiments.plot_results results/<compare_algos folder> # one curve per algorithm
    python -m experiments.plot_results results/<bonus_sweep folder>   # one curve per bonus coefficient

A folder with `brax_metrics.jsonl` is a `experiments.sac_vs_brax` result; one whose `summary.json` lists `coefs` is
an `experiments.bonus_sweep` result (its `metrics.jsonl` holds coefficient-major runs); otherwise every
`<algo>/metrics.jsonl` (from `experiments.compare_algos`) becomes one curve. Writes `learning_curves.png` into the
folder.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from mnse_jax.analysis.plotting import plot_learning_curves
from mnse_jax.runner.metrics import read_metrics


def sweep_runs(records: list[dict[str, Any]], coefs: list[float], seeds: int) -> dict[str, list[dict[str, Any]]]:
    """Per coefficient, the records of its `seeds` runs (run i of a sweep has coefficient i // seeds)."""
    out: dict[str, list[dict[str, Any]]] = {}
    for i, coef in enumerate(coefs):
        part = slice(i * seeds, (i + 1) * seeds)
        out[f"bonus_coef={coef:g}"] = [
            {"env_steps": r["env_steps"], "eval/episode_return": r["eval/episode_return"][part]}
            for r in records
            if "eval/episode_return" in r
        ]
    return out


def main(folder: Path) -> Path:
    brax = folder / "brax_metrics.jsonl"
    if brax.exists():
        # Brax names its deterministic evaluation return `eval/episode_reward`.
        brax_records = [
            {"env_steps": r["env_steps"], "eval/episode_return": r["eval/episode_reward"]}
            for r in read_metrics(brax)
            if "eval/episode_reward" in r
        ]
        runs = {"mnse_jax SAC": folder / "ours_metrics.jsonl", "Brax SAC (brax.training)": brax_records}
        title = "MJX ant, eap=1.0, matched settings, 1 seed each"
        return plot_learning_curves(runs, folder / "learning_curves.png", title=title)
    summary = json.loads((folder / "summary.json").read_text()) if (folder / "summary.json").exists() else {}
    if "coefs" in summary:
        metrics = folder / "metrics.jsonl" if (folder / "metrics.jsonl").exists() else folder / "run" / "metrics.jsonl"
        runs = sweep_runs(read_metrics(metrics), summary["coefs"], summary["config"]["seeds"])
        title = f"{folder.parent.name}/{folder.name}: {summary['config']['algo']} bonus sweep"
        return plot_learning_curves(runs, folder / "learning_curves.png", title=title, band="minmax")
    runs = {p.parent.name: p for p in sorted(folder.glob("*/metrics.jsonl"))}
    if not runs:
        raise ValueError("it holds no brax_metrics.jsonl, no bonus sweep and no <name>/metrics.jsonl")
    return plot_learning_curves(runs, folder / "learning_curves.png", title=folder.name)


def cli(argv: list[str]) -> int:
    """Plot each folder given; a folder that is missing or holds no metrics is one line on stderr and exit 2."""
    if not argv:
        print("usage: python -m experiments.plot_results FOLDER [FOLDER ...]", file=sys.stderr)
        return 2
    for arg in argv:
        folder = Path(arg)
        if not folder.is_dir():
            print(
                f"error: {arg!r} is not a folder; allowed: a result folder (e.g. results/ant_sac_vs_brax)",
                file=sys.stderr,
            )
            return 2
        try:
            print(main(folder))
        except (ValueError, KeyError, OSError) as err:  # no metrics files, a corrupt line, a partial summary.json
            first = (str(err).strip().splitlines() or [type(err).__name__])[0][:300]
            print(
                f"error: {arg!r} cannot be plotted: {first}; allowed: a result folder",
                file=sys.stderr,
            )
            return 2
    return 0


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
