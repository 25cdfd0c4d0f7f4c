"""Ctrl-C and SIGTERM handling that lets the trainer finish its current chunk, checkpoint and exit cleanly.

Usage::

    with GracefulInterrupt() as stop:
        while not done and not stop.requested:
            state = train_chunk(state)        # a compiled chunk is never cut in half
            checkpointer.save(step, state)

The first SIGINT or SIGTERM (what `timeout`, `kill` and batch schedulers send) sets `.requested` and `.signal`
(its number) and prints one line, on a line of its own when stderr is a terminal with a progress bar on it; a
second raises KeyboardInterrupt (the escape hatch if the chunk hangs). Python runs signal handlers only between
bytecodes, so even the second Ctrl-C takes effect once the running XLA computation returns control. Off the main
thread, signal handlers cannot be installed: the context is then a no-op (`.requested` stays False, `.active` is
False).
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Sequence
from types import FrameType, TracebackType
from typing import Any

__all__ = ["GracefulInterrupt"]

_DEFAULT_MESSAGE = (
    "interrupt received: finishing the current chunk, checkpointing, then exiting (the same signal again aborts)."
)


class GracefulInterrupt:
    """Context manager turning the first SIGINT (or any of `signals`) into a flag instead of an exception."""

    def __init__(
        self, *, signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM), message: str = _DEFAULT_MESSAGE
    ) -> None:
        valid = set(signal.valid_signals())
        sigs = tuple(signals)
        if not sigs or any(s not in valid for s in sigs):
            raise ValueError(f"signals must be a non-empty sequence of valid signal numbers, got {signals!r}")
        self.signals: tuple[int, ...] = sigs
        self.message = message
        self.requested = False
        self.signal: int | None = None  # the first signal received
        self.active = False
        self._previous: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        """First signal: set the flag and notify; any later one: abort with KeyboardInterrupt."""
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        self.signal = signum
        newline = "\n" if sys.stderr.isatty() else ""  # off a progress bar's line
        print(f"{newline}[{signal.Signals(signum).name}] {self.message}", file=sys.stderr, flush=True)

    def __enter__(self) -> GracefulInterrupt:
        if self.active:
            raise ValueError("GracefulInterrupt is not re-entrant; create a new instance")
        self.requested = False
        self.signal = None
        if threading.current_thread() is not threading.main_thread():
            return self  # signal.signal only works on the main thread: no-op
        for s in self.signals:
            self._previous[s] = signal.getsignal(s)
            signal.signal(s, self._handler)
        self.active = True
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if not self.active:
            return
        for s, prev in self._previous.items():
            # getsignal returns None for handlers not installed from Python; SIG_DFL is the closest restore.
            signal.signal(s, prev if prev is not None else signal.SIG_DFL)
        self._previous.clear()
        self.active = False
