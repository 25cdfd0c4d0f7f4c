"""Ending the process from a helper thread while the main thread may be blocked inside a compiled XLA call.

Python runs signal handlers and exceptions only between bytecodes of the main thread; a computation that never
returns (a deadlock) never gives it one. `hard_exit` writes one line to stderr and calls `os._exit`, which works from
any thread. Small writes that must not be cut in half (a metrics line, config.yaml, layout.json) run inside
`whole_writes()`: a hard exit waits for the one in progress (at most `wait_s`). Committed checkpoints are safe
without it: orbax writes a step into a temporary folder and renames it when complete. Work that must run before
such an exit (removing what a failed start created) is registered with `cleanup_on_hard_exit`.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress

__all__ = ["cleanup_on_hard_exit", "hard_exit", "whole_writes"]

_WRITES = threading.RLock()
_CLEANUPS: list[Callable[[], None]] = []


@contextmanager
def cleanup_on_hard_exit(fn: Callable[[], None]) -> Iterator[None]:
    """Within the block, a hard exit calls `fn()` (after the write in progress, before the process ends)."""
    _CLEANUPS.append(fn)
    try:
        yield
    finally:
        with suppress(ValueError):
            _CLEANUPS.remove(fn)


@contextmanager
def whole_writes() -> Iterator[None]:
    """Run a small file write that a hard exit from another thread must let finish."""
    with _WRITES:
        yield


def hard_exit(line: str, status: int, *, wait_s: float = 10.0) -> None:
    """Print `line` (one line, on a line of its own if stderr is a terminal) and end the process with `status`."""
    _WRITES.acquire(timeout=wait_s)  # never released: the process ends here
    for stream in (sys.stdout, sys.stderr, sys.__stderr__):
        with suppress(OSError, ValueError, AttributeError):
            stream.flush()
    newline = "\n" if _isatty() else ""  # off a progress bar's line
    err = _silence_stderr()
    for fn in reversed(_CLEANUPS):
        with suppress(Exception):
            fn()
    with suppress(OSError):  # to the file descriptor: sys.stderr may be redirected for a while (an import's output)
        os.write(err, f"{newline}{line}\n".encode(errors="replace"))
    os._exit(status)


def _silence_stderr() -> int:
    """Point fd 2 at /dev/null and return a descriptor of the real stderr.

    The cleanups remove what a failed start created; threads still running (orbax's checkpoint thread, absl's
    logging) may complain about the vanished files on stderr before `os._exit`, which would bury the one line.
    """
    try:
        saved = os.dup(2)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
        os.close(devnull)
    except OSError:
        return 2
    return saved


def _isatty() -> bool:
    try:
        return os.isatty(2)
    except OSError:
        return False
