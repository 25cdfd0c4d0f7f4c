"""The table of the theta-objective comparison, read from run directories' metrics.jsonl at a common env step.

    python -m experiments.objective_table --at-steps 161792 --out results/mnse_objective_cpu/table.md \
        sac=results/mnse_saturation_cpu_pilot/ant_u_sac mnse_joint=results/mnse_objective_cpu/ant_u_mnse_joint

Each `label=DIR` is one method's run (K vmapped seeds). For every run the table takes the last evaluation at or
before `--at-steps` (per seed: the deterministic return, the episode length and the kNN next-state entropy) and the
training row of that chunk (alpha, the entropy alpha targets, the applied action's entropy, the redundant share of
applied actions, the map's slope range, q_mean). A run with a map that did not log the applied entropy (older runs)
shows "-" there, never its inner entropy. Each cell is the mean over seeds with [low, high] the range over seeds
(the per-seed values are in the JSON). Runs that stopped early or streamed only part of their chunks are
read as far as they got: the step actually used is a column, so a shorter run is never passed off as a longer one.
Writes a markdown table (`--out`) and the same numbers as JSON beside it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from mnse_jax.runner.metrics import read_metrics

TRAIN_KEYS = ("alpha", "entropy", "applied_entropy", "redundant_fraction", "slope_min", "slope_max", "q_mean")


def _seeds(value: Any) -> list[float]:
    return [float(v) for v in np.ravel(np.asarray(value, dtype=float))]


def row_at(run_dir: Path, at_steps: int) -> dict[str, Any]:
    """The last evaluation at or before `at_steps` and that chunk's training diagnostics, per seed."""
    rows = [r for r in read_metrics(run_dir / "metrics.jsonl") if r["env_steps"] <= at_steps]
    evals = [r for r in rows if "eval/episode_return" in r]
    if not evals:
        raise ValueError(f"{run_dir}: no evaluation at or before env step {at_steps}")
    last = evals[-1]
    out: dict[str, Any] = {"env_steps": int(last["env_steps"]), "run_dir": str(run_dir)}
    for key in ("eval/episode_return", "eval/episode_length", "eval/next_state_entropy"):
        out[key] = _seeds(last[key]) if key in last else None
    for key in TRAIN_KEYS:
        out[key] = _seeds(last[key]) if key in last else None
    if out["applied_entropy"] is None and out["slope_min"] is None:  # no map (SAC): the policy's entropy is it
        out["applied_entropy"] = out["entropy"]
    return out


def _cell(values: list[float] | None, digits: int = 2) -> str:
    """Mean [low, high], the range over seeds."""
    if values is None:
        return "-"
    return f"{np.mean(values):.{digits}f} [{min(values):.{digits}f}, {max(values):.{digits}f}]"


def markdown(rows: dict[str, dict[str, Any]]) -> str:
    """One line per method: mean [range over seeds] of each quantity."""
    head = ["method", "env step", "eval return", "eval ep. length", "kNN H(S')", "alpha", "H applied"]
    head += ["saturated share", "slopes", "q_mean"]
    lines = ["Mean over seeds; **[low, high] = the range over seeds**.", ""]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, r in rows.items():
        slopes = "-" if r["slope_min"] is None else f"{min(r['slope_min']):.2f}-{max(r['slope_max']):.2f}"
        cells = [
            label,
            str(r["env_steps"]),
            _cell(r["eval/episode_return"], 1),
            _cell(r["eval/episode_length"], 0),
            _cell(r["eval/next_state_entropy"], 1),
            _cell(r["alpha"], 3),
            _cell(r["applied_entropy"], 1),
            _cell(r["redundant_fraction"], 2),
            slopes,
            _cell(r["q_mean"], 1),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, dict[str, Any]]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", help="label=RUN_DIR, one per method")
    parser.add_argument("--at-steps", type=int, required=True, help="read each run at its last evaluation <= this")
    parser.add_argument("--out", type=Path, default=None, help="markdown file to write (and .json beside it)")
    args = parser.parse_args(argv)
    rows = {}
    for spec in args.runs:
        label, eq, path = spec.partition("=")
        if not eq or not label:
            parser.error(f"run {spec!r} is not label=RUN_DIR")
        try:
            rows[label] = row_at(Path(path), args.at_steps)
        except ValueError as err:
            parser.error(str(err))
    table = markdown(rows)
    print(table, end="")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(table)
        args.out.with_suffix(".json").write_text(json.dumps({"at_steps": args.at_steps, "runs": rows}, indent=2))
    return rows


if __name__ == "__main__":
    main()
