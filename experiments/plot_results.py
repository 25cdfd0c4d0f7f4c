"""Figures from committed result folders (runs on the CPU, so the GPU host needs no matplotlib).

    python experiments/plot_results.py results/ant_sac_vs_brax      # ours vs Brax SAC learning curves
    python experiments/plot_results.py results/<compare_algos folder> # one curve per algorithm

A folder with `brax_metrics.jsonl` is an `ant_sac_vs_brax.py` result; otherwise every `<algo>/metrics.jsonl`
(from `compare_algos.py`) becomes one curve. Writes `learning_curves.png` into the folder.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mnse_jax.metrics import read_metrics
from mnse_jax.plotting import plot_learning_curves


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
    else:
        runs = {p.parent.name: p for p in sorted(folder.glob("*/metrics.jsonl"))}
        title = folder.name
    return plot_learning_curves(runs, folder / "learning_curves.png", title=title)


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print(main(Path(arg)))
