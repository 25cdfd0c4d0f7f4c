"""Command line: `python -m mnse_jax.train env=ant eap=0.4 algo=mnse seeds=3` (see `--help`).

Exit statuses (docs/failures.md): 0 finished, 2 bad input, 3 diverged, 4 file-system failure during the run,
5 stalled (the `stall_timeout_s` watchdog), 130 / 143 / 129 interrupted by SIGINT / SIGTERM / SIGHUP (after its
checkpoint; at once during start-up, after the run or on a second signal), 1 an unexpected error (a traceback).
"""

from __future__ import annotations

import signal
import sys

import numpy as np

from mnse_jax.config import ConfigError
from mnse_jax.config.cli import help_text, parse_args
from mnse_jax.runner.interrupt import exit_on_signals

STARTING = "interrupted during start-up (before the first chunk): exiting now; nothing was written"
ENDED = "interrupted after the run ended: exiting now; every file of the run is written"


def main(argv: list[str] | None = None) -> int:
    """Parse, train, report; every anticipated failure is one line on stderr and its exit status.

    Outside the run (importing, parsing, printing the result) a SIGINT / SIGTERM / SIGHUP ends the command at once
    with one line and 128 + its number (`interrupt.exit_on_signals`)."""
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help", "help") for a in argv):
        print(help_text())
        return 0
    phase = [STARTING]
    previous = exit_on_signals(lambda signum: phase[0])
    try:
        return _main(argv, phase)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler if handler is not None else signal.SIG_DFL)


def _main(argv: list[str], phase: list[str]) -> int:
    try:
        config = parse_args(argv)
        from mnse_jax.runner import failures
        from mnse_jax.runner.failures import FileSystemFailure, RunFailure, interrupted_status, mute_write_noise
        from mnse_jax.runner.loop import run  # late import: jax and brax load only for a real run

        failures.mute_damaged_reads()  # a damaged checkpoint is reported in one line of the run's own

        try:
            result = run(config, exit_on_signal=True)  # a signal before the first chunk: one line, exit at once
            phase[0] = ENDED
        except RunFailure as err:
            if isinstance(err, FileSystemFailure):
                mute_write_noise()  # the failed write's background tasks echo it until the process ends
            print(f"error: {err}", file=sys.stderr)
            return err.exit_status
    except (ConfigError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    from mnse_jax.runner.metrics import read_metrics

    records = [r for r in read_metrics(result.run_dir / "metrics.jsonl") if "eval/episode_return" in r]
    status = f"interrupted; continue with resume={result.run_dir}" if result.interrupted else "done"
    if records:
        final = np.atleast_1d(np.asarray(records[-1]["eval/episode_return"], dtype=float))
        last = records[-1]
        at = f"from chunk {last['chunk']} (env step {last['env_steps']})"
        if last["chunk"] != result.chunks_done:
            at += f"; the run stopped at chunk {result.chunks_done} of {config.num_chunks}"
        seeds = final.round(2).tolist()
        print(f"{status}: {result.run_dir}  final eval return {np.mean(final):.2f} {at} (seeds: {seeds})")
    else:
        print(f"{status}: {result.run_dir}  (no evaluation yet)")
    return interrupted_status(result.stop_signal) if result.interrupted and result.stop_signal else 0


if __name__ == "__main__":
    status = main()
    exit_on_signals(lambda signum: ENDED)  # through the interpreter's teardown too
    sys.exit(status)
