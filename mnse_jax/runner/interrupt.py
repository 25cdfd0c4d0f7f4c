"""Ctrl-C and SIGTERM handling that lets the trainer finish its current chunk, checkpoint and exit cleanly.

Usage::

    with GracefulInterrupt(abort=lambda signum: "the last checkpoint is ...") as stop:
        stop.graceful = True                  # from here on a first signal only asks to stop
        while not done and not stop.requested:
            state = train_chunk(state)        # a compiled chunk is never cut in half
            checkpointer.save(step, state)

The first SIGINT, SIGTERM (what `timeout`, `kill` and batch schedulers send) or SIGHUP (a closed terminal) while
`graceful` sets `.requested` and `.signal` (its number) and prints one line at once, on a line of its own when
stderr is a terminal with a progress bar on it. A second signal ends the process at once with one line
(`abort(signum)` says what is kept) and exit status 128 + its number (`mnse_jax.runner.hard_exit`), even while the
main thread is blocked in a computation that never returns: the signals are read by a helper thread
(`signal.set_wakeup_fd`), since Python runs its signal handlers only between bytecodes of the main thread. While not
`graceful` (start-up: building, compiling; nothing to checkpoint yet) the first signal already ends the run: with
`exit_at_once` (the command line) the process, with one line; otherwise `Interrupted` (a KeyboardInterrupt) is
raised in the main thread at its next bytecode, and a second signal before that ends the process. Off the main
thread, signal handlers cannot be installed: the context is then a no-op (`.requested` stays False, `.active` is
False).

Before and after such a context (importing JAX, parsing, printing the result, the interpreter's teardown), the
command lines use `exit_on_signals`: a signal ends the process at once with one line and 128 + its number.
`install_for_commands` sets that up at the very start of `import mnse_jax` when the process is one of the command
lines, so that a signal during the imports is one line too.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from types import FrameType, TracebackType
from typing import Any

from mnse_jax.runner.hard_exit import hard_exit

__all__ = ["STOP_SIGNALS", "GracefulInterrupt", "Interrupted", "exit_on_signals", "install_for_commands", "signal_name"]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""Signals that stop a run the same way (SIGHUP: the terminal closed)."""
COMMANDS = ("mnse_jax.train", "mnse_jax.play")

_DEFAULT_MESSAGE = (
    "interrupt received: finishing the current chunk, checkpointing, then exiting (the same signal again aborts)."
)


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def exit_on_signals(line: Callable[[int], str], signals: Sequence[int] = STOP_SIGNALS) -> dict[int, Any]:
    """From now on each of `signals` ends the process at once: `[NAME] line(signum)`, exit status 128 + signum.

    The handler exits (`hard_exit`) instead of raising, so that no `except` and no callback that swallows
    exceptions (a garbage-collection callback, a `__del__`) can lose it. Returns the handlers replaced ({} off
    the main thread, where handlers cannot be set).
    """

    def handler(signum: int, frame: FrameType | None) -> None:
        hard_exit(f"[{signal_name(signum)}] {line(signum)}", 128 + signum)

    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, handler) for s in signals}


def install_for_commands() -> None:
    """`exit_on_signals` from the first line of `import mnse_jax`, in `python -m mnse_jax.train` / `.play` only."""
    argv = getattr(sys, "orig_argv", [])
    command = next((argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "-m"), None)
    if command in COMMANDS:
        exit_on_signals(lambda signum: "interrupted while starting (importing): exiting now; nothing was written")


class Interrupted(KeyboardInterrupt):
    """A signal before the run could stop gracefully; `signum` is its number (exit status 128 + signum)."""

    def __init__(self, signum: int, message: str) -> None:
        super().__init__(message)
        self.signum = signum


class GracefulInterrupt:
    """Context manager turning the first SIGINT (or any of `signals`) into a flag instead of an exception."""

    def __init__(
        self,
        *,
        signals: Sequence[int] = STOP_SIGNALS,
        message: str = _DEFAULT_MESSAGE,
        abort: Callable[[int], str] | None = None,
        startup: Callable[[int], str] | None = None,
        graceful: bool = True,
        exit_at_once: bool = False,
        exit_fn: Callable[[str, int], None] = hard_exit,
    ) -> None:
        valid = set(signal.valid_signals())
        sigs = tuple(signals)
        if not sigs or any(s not in valid for s in sigs):
            raise ValueError(f"signals must be a non-empty sequence of valid signal numbers, got {signals!r}")
        self.signals: tuple[int, ...] = sigs
        self.message = message
        self.abort = abort or (lambda signum: "exiting now, without finishing the current chunk")
        self.startup = startup or (lambda signum: "interrupted before the first chunk: exiting")
        self.graceful = graceful
        self.exit_at_once = exit_at_once
        self._exit_fn = exit_fn
        self.requested = False
        self.signal: int | None = None  # the first signal received
        self.active = False
        self._previous: dict[int, Any] = {}
        self._pending: Interrupted | None = None  # raised in the main thread by the Python-level handler
        self._lock = threading.Lock()
        self._pipe: tuple[int, int] | None = None
        self._previous_fd = -1
        self._thread: threading.Thread | None = None
        self._count = self._handled = 0  # signals the reader thread processed / the handler has seen

    # ------------------------------------------------------------------ what a signal does (on the reader thread)
    def _received(self, signum: int) -> None:
        name = signal_name(signum)
        with self._lock:
            if not self.graceful:  # nothing to finish (start-up, closing): this signal ends the run
                line = f"[{name}] {self.startup(signum)}"
                if self.exit_at_once or self.requested or self._pending is not None:
                    self._exit_fn(line, 128 + signum)
                    return
                self._pending = Interrupted(signum, line)
                return
            if self.requested:
                self._exit_fn(f"[{name}] {self.abort(signum)}", 128 + signum)
                return
            self.requested = True
            self.signal = signum
        with contextlib.suppress(OSError, ValueError):  # a closed terminal (SIGHUP) must not end this thread
            newline = "\n" if sys.stderr.isatty() else ""  # off a progress bar's line
            print(f"{newline}[{name}] {self.message}", file=sys.stderr, flush=True)

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        """The Python-level handler (main thread, between bytecodes): raises a pending start-up interrupt."""
        if self._thread is None:  # no reader thread (set_wakeup_fd failed): act here, later but still once
            self._received(signum)
        else:  # let the reader thread see this signal's byte first (it is written before this handler runs)
            deadline = time.monotonic() + 1.0
            while self._count <= self._handled and time.monotonic() < deadline:
                time.sleep(0.001)
            self._handled = self._count
        pending, self._pending = self._pending, None
        if pending is not None:
            raise pending

    def _read(self, fd: int) -> None:
        while True:
            try:
                data = os.read(fd, 64)
            except OSError:
                return
            if not data:
                return
            for signum in data:
                if signum in self.signals:
                    self._received(signum)
                    self._count += 1
                elif self._previous_fd >= 0:  # another signal: to whoever listened before
                    with contextlib.suppress(OSError):
                        os.write(self._previous_fd, bytes([signum]))

    # ------------------------------------------------------------------ context
    def __enter__(self) -> GracefulInterrupt:
        if self.active:
            raise ValueError("GracefulInterrupt is not re-entrant; create a new instance")
        self.requested = False
        self.signal = None
        self._pending = None
        if threading.current_thread() is not threading.main_thread():
            return self  # signal.signal only works on the main thread: no-op
        for s in self.signals:
            self._previous[s] = signal.getsignal(s)
            signal.signal(s, self._handler)
        read_fd, write_fd = os.pipe()
        os.set_blocking(write_fd, False)
        try:
            self._previous_fd = signal.set_wakeup_fd(write_fd)
        except (ValueError, OSError):
            os.close(read_fd)
            os.close(write_fd)
        else:
            self._pipe = (read_fd, write_fd)
            self._thread = threading.Thread(target=self._read, args=(read_fd,), name="mnse-signals", daemon=True)
            self._thread.start()
        self.active = True
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if not self.active:
            return
        if self._pipe is not None:
            signal.set_wakeup_fd(self._previous_fd)
            os.close(self._pipe[1])  # the reader sees end of file and returns
            if self._thread is not None:
                self._thread.join(timeout=5)
            os.close(self._pipe[0])
            self._pipe, self._thread, self._previous_fd = None, None, -1
        for s, prev in self._previous.items():
            # getsignal returns None for handlers not installed from Python; SIG_DFL is the closest restore.
            signal.signal(s, prev if prev is not None else signal.SIG_DFL)
        self._previous.clear()
        self.active = False
