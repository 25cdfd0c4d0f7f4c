"""The one-line messages of a run stopped from outside (signals) or by its stall watchdog, and what they name.

The host loop keeps a `RunStatus` current (the run directory, chunks done, the newest committed checkpoint); the
signal-reading thread (`runner.interrupt`) and the watchdog thread (`runner.watchdog`) read it when they end the
process, which can happen while the main thread is blocked inside a compiled XLA call.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mnse_jax.runner.failures import EXIT_STALLED

__all__ = ["EXIT_STALLED", "RunStatus"]


@dataclass
class RunStatus:
    """Where a run is, for the lines that end it from another thread."""

    run_dir: Path | None = None
    checkpoint: int | None = None  # the newest committed checkpoint (a chunk number)
    chunks_done: int = 0
    saving: int | None = None  # the checkpoint being written, if one is

    def kept(self) -> str:
        """What the run leaves behind, and how to continue it."""
        if self.run_dir is None:
            return "nothing was written"
        if self.checkpoint is None:
            return "no checkpoint had been written yet"
        return (
            f"checkpoint {self.checkpoint} in {self.run_dir / 'checkpoints'} is kept; resume={str(self.run_dir)!r} "
            "continues from it"
        )

    def startup_line(self, signum: int) -> str:
        """A signal before the first chunk: nothing to finish or checkpoint."""
        return f"interrupted during start-up (before the first chunk): exiting now; {self.kept()}"

    def abort_line(self, signum: int) -> str:
        """The second signal: the running chunk (or save) is abandoned."""
        if self.saving is not None:
            return f"interrupted again: exiting now, without finishing checkpoint {self.saving}; {self.kept()}"
        return f"interrupted again: exiting now, without finishing chunk {self.chunks_done + 1}; {self.kept()}"

    def closing_line(self, signum: int) -> str:
        """A signal after the last chunk's checkpoint (closing files, drawing the learning curve)."""
        return f"interrupted while closing the run: exiting now; {self.kept()}"

    def stall_line(self, what: str, seconds: float) -> str:
        """The watchdog's line: `what` ran longer than `stall_timeout_s`."""
        return (
            f"error: stalled: {what} made no progress for {seconds:g} s (stall_timeout_s={seconds:g}); the run is "
            f"ended; {self.kept()}; see docs/failures.md (on a CPU, a deadlock in XLA's thread pool)"
        )
