"""The bonus-coefficient sweep of NovelD or MinRed (paper App. E: 5e-3 to 5e-1) as ONE compiled program.

    python -m experiments.bonus_sweep --algo noveld --out results/sweep_noveld_ant -- env=ant eap=0.4 seeds=3
    python -m experiments.bonus_sweep --algo minred --smoke --out /tmp/sweep     # CPU, pointmass
    python -m experiments.bonus_sweep --algo noveld --out results/sweep_noveld_ant --summarize-only

A thin wrapper over the trainer's `noveld.coefs` / `minred.coefs` key: `python -m mnse_jax.train algo=noveld seeds=3
noveld.coefs=[0.005,0.015,0.05,0.15,0.5]` trains every (coefficient, seed) pair vmapped in one chunk program, with
the ordinary host loop, so metrics stream to `--out/run/metrics.jsonl` per chunk, checkpoints are written as
usual and a stopped sweep resumes (`python -m mnse_jax.train resume=<out>/run`). Extra `key=value` arguments after
`--` go to the TrainConfig. Writes `summary.json` under --out (also after a stopped run, from what finished, with
`--summarize-only`): provenance (command, date, device, versions, commit), config, and per coefficient the final
evaluation return and next-state entropy per seed (with rliable-style aggregates) and the mean evaluation curve.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from mnse_jax.analysis.stats import summarize
from mnse_jax.config import TrainConfig, as_dict
from mnse_jax.config.cli import parse_args
from mnse_jax.config.files import load_saved_config
from mnse_jax.runner.loop import run
from mnse_jax.runner.metrics import read_metrics
from mnse_jax.runner.provenance import provenance

COEFS = (5e-3, 1.5e-2, 5e-2, 1.5e-1, 5e-1)
SMOKE = (  # seconds on a CPU: pointmass, tiny networks, a few chunks
    "preset=smoke",
    "env=pointmass",
    "num_envs=8",
    "hidden=[32,32]",
    "total_steps=2400",
    "learning_starts=400",
    "log_every=400",
    "episode_length=50",
    "eval_episodes=4",
    "nse_states=2",
    "nse_samples=16",
    "seeds=2",
)
RUN = "run"  # the sweep's run directory under --out


def per_coef(values: Any, config: TrainConfig) -> np.ndarray:
    """(len(coefs), seeds) view of one metric entry over the sweep's coefficient-major runs."""
    return np.asarray(values, dtype=float).reshape(len(config.sweep_values or ()), config.seeds)


def summary_of(
    config: TrainConfig, records: list[dict[str, Any]], wall_s: float | None, command: list[str] | None = None
) -> dict:
    """JSON-ready record of the sweep from its metrics records: final values per seed, mean curves per coefficient."""
    evals = [r for r in records if "eval/episode_return" in r]
    if not evals:
        raise SystemExit("error: the sweep has no evaluation yet; nothing to summarize")
    returns = np.stack([per_coef(r["eval/episode_return"], config) for r in evals])  # (E, C, S)
    entropy = per_coef(evals[-1]["eval/next_state_entropy"], config)
    last = records[-1]
    results = {}
    for i, coef in enumerate(config.sweep_values or ()):
        final = returns[-1, i].tolist()
        results[f"{coef:g}"] = {
            "final_eval_return": final,
            "final_eval_return_summary": summarize(final) if len(final) > 1 else None,
            "final_next_state_entropy": entropy[i].tolist(),
            "final_bonus_mean": per_coef(last["bonus_mean"], config)[i].tolist() if "bonus_mean" in last else None,
            "eval_return_curve": returns[:, i].mean(axis=1).tolist(),
        }
    return {
        "provenance": provenance(command),
        "wall_s": wall_s,
        "finished": last.get("env_steps") == config.total_env_steps,
        "env_steps": [int(r["env_steps"]) for r in evals],
        "config": as_dict(config),
        "coefs": list(config.sweep_values or ()),
        "results": results,
        "best_coef_by_mean_final_return": max(results, key=lambda c: np.mean(results[c]["final_eval_return"])),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=("noveld", "minred"), required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--coefs", default=",".join(f"{c:g}" for c in COEFS), help="comma-separated")
    parser.add_argument("--smoke", action="store_true", help="CPU smoke test on pointmass, tiny sizes")
    parser.add_argument(
        "--summarize-only", action="store_true", help="write summary.json from --out/run as it stands (no training)"
    )
    parser.add_argument("overrides", nargs="*", help="extra key=value TrainConfig overrides")
    args = parser.parse_args(argv)
    run_dir = args.out / RUN
    wall_s = None
    if args.summarize_only:
        config = load_saved_config(run_dir)
    else:
        try:
            coefs = [float(c) for c in args.coefs.split(",")]
        except ValueError:
            parser.error(f"--coefs={args.coefs!r} is not a comma-separated list of numbers")
        coef_list = "[" + ",".join(f"{c:g}" for c in coefs) + "]"
        smoke = [*SMOKE, f"{args.algo}.hidden=[32,32]"] if args.smoke else []
        base = [*smoke, f"algo={args.algo}", f"{args.algo}.coefs={coef_list}"]
        config = parse_args([*base, *args.overrides])
        start = time.perf_counter()
        run(config, run_dir=run_dir)
        wall_s = time.perf_counter() - start
    command = None if argv is None else ["python", "-m", "experiments.bonus_sweep", *argv]
    summary = summary_of(config, read_metrics(run_dir / "metrics.jsonl"), wall_s, command)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    for coef, result in summary["results"].items():
        print(f"bonus_coef={coef}: final eval return {result['final_eval_return']}", flush=True)
    return summary


if __name__ == "__main__":
    main()
