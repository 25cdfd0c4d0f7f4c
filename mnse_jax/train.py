"""Command line: `python -m mnse_jax.train env=ant eap=0.4 algo=mnse seeds=3` (see `--help`)."""

from __future__ import annotations

import sys

import numpy as np

from mnse_jax.cli import help_text, parse_args
from mnse_jax.config import ConfigError


def main(argv: list[str] | None = None) -> int:
    """Parse, train, report; bad input exits with status 2 and a one-line message."""
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help", "help") for a in argv):
        print(help_text())
        return 0
    try:
        config = parse_args(argv)
        from mnse_jax.training.loop import run  # late import: jax and brax load only for a real run

        result = run(config)
    except (ConfigError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    from mnse_jax.metrics import read_metrics

    records = [r for r in read_metrics(result.run_dir / "metrics.jsonl") if "eval/episode_return" in r]
    status = f"interrupted; continue with resume={result.run_dir}" if result.interrupted else "done"
    if records:
        final = np.atleast_1d(np.asarray(records[-1]["eval/episode_return"], dtype=float))
        print(f"{status}: {result.run_dir}  final eval return {np.mean(final):.2f} (seeds: {final.round(2).tolist()})")
    else:
        print(f"{status}: {result.run_dir}  (no evaluation yet)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
