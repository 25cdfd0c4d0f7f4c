"""Verdicts of planned comparisons between runs: IQM, bootstrap intervals, P(A > B), exact Mann-Whitney with Holm.

    python -m experiments.verdicts --at-steps 212352 --compare mnse_joint:sac --out DIR/verdicts.md \\
        sac=RUNS/ant_u_sac mnse_joint=RUNS/ant_u_mnse_joint

Each `label=DIR` is one method's run directory (K vmapped seeds, read from its metrics.jsonl); each `--compare A:B`
is one planned comparison of A against B (runs and comparisons in any order). Every comparison is read at three
per-seed endpoints fixed in advance (the mean of the last three evaluations, the mean over all evaluations, the
evaluation at `--at-steps` or the last one before it), up to the last evaluation both runs reached; the rules for
the words "beats", "behind", "level" and "ahead/behind, not significant" are in `mnse_jax.analysis.verdicts`.
Prints and writes a markdown file (`--out`: the methods' endpoints, [low, high] the range over seeds; the
comparisons, [low, high] the 95 % interval) and the same numbers as JSON beside it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from mnse_jax.analysis import verdicts as v


def write(result: dict[str, Any], table: str, out: Path | None) -> None:
    """Print `table`; write it to `out` and `result` as JSON beside it (with how it was made)."""
    from mnse_jax.runner.provenance import provenance

    print(table, end="")
    if out is not None:
        result = {"computed_by": provenance(), **result}  # before writing, so the outputs do not count as dirty
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(table)
        out.with_suffix(".json").write_text(json.dumps(result, indent=2))


def compute(
    runs: dict[str, Path], compare: list[str], at_steps: int, reps: int = 10_000, seed: int = 0
) -> tuple[dict[str, Any], str]:
    """The verdicts of `compare` ("A:B" each) over `runs` (label -> run dir) and their markdown (title-less)."""
    pairs = [v.parse_comparison(spec, list(runs)) for spec in compare]
    curves = {label: v.eval_curve(path) for label, path in runs.items()}
    result = v.verdicts(curves, pairs, at_steps, reps=reps, seed=seed)
    result["runs"] = {label: str(path) for label, path in runs.items()}
    table = v.methods_table(curves, at_steps) + "\n" + v.comparisons_table(result)
    return result, table


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="*", help="label=RUN_DIR, one per method")
    parser.add_argument("--compare", nargs="+", action="extend", required=True, help="planned comparisons A:B (A vs B)")
    parser.add_argument("--at-steps", type=int, default=200_000, help="the fixed-step endpoint (default 200000)")
    parser.add_argument("--reps", type=int, default=10_000, help="bootstrap resamples (default 10000)")
    parser.add_argument("--seed", type=int, default=0, help="the bootstrap's seed (default 0)")
    parser.add_argument("--out", type=Path, default=None, help="markdown file to write (and .json beside it)")
    args = parser.parse_args(argv)
    specs = [*args.runs, *(c for c in args.compare if "=" in c)]  # label=DIR given after --compare is a run too
    compare = [c for c in args.compare if "=" not in c]
    if not specs or not compare:
        parser.error("give at least one label=RUN_DIR and one --compare A:B")
    if args.reps < 1:
        parser.error(f"--reps {args.reps}: allowed: a positive integer")
    runs: dict[str, Path] = {}
    for spec in specs:
        label, eq, path = spec.partition("=")
        if not eq or not label or not path:
            parser.error(f"run {spec!r} is not label=RUN_DIR")
        if label in runs:
            parser.error(f"run label {label!r} given twice; allowed: one RUN_DIR per label")
        runs[label] = Path(path)
    try:
        result, table = compute(runs, compare, args.at_steps, args.reps, args.seed)
    except ValueError as err:
        parser.error(str(err))
    write(result, table, args.out)
    return result


if __name__ == "__main__":
    main()
