"""A deadline on one blocking step (a compiled chunk, an evaluation, joining a cluster), enforced from a thread.

    dog = Watchdog()                           # or watchdog.shared(): one thread for the whole process
    with dog.deadline(600, lambda: "error: stalled: ...", EXIT_STALLED):
        state, metrics = fns.chunk(state)      # may block in XLA forever

If the step is still running after its seconds, the watchdog's daemon thread writes the line that `message()`
returns and ends the process with `status` (`mnse_jax.runner.hard_exit`): it fires even while the main thread is blocked
inside a compiled XLA call, where no Python exception or signal handler can run. `seconds=None` sets no deadline.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from mnse_jax.runner.hard_exit import hard_exit

__all__ = ["Watchdog", "shared"]


class Watchdog:
    """One daemon thread, started lazily, that watches the innermost active deadline of this object."""

    def __init__(self, *, exit_fn: Callable[[str, int], None] = hard_exit) -> None:
        self._exit_fn = exit_fn
        self._cond = threading.Condition()
        self._armed: tuple[float, Callable[[], str], int] | None = None
        self._thread: threading.Thread | None = None

    @contextmanager
    def deadline(self, seconds: float | None, message: Callable[[], str], status: int) -> Iterator[None]:
        """Within the block, end the process with `message()` and `status` once `seconds` have passed."""
        if seconds is None:
            yield
            return
        with self._cond:
            previous = self._armed
            self._armed = (time.monotonic() + float(seconds), message, status)
            self._start()
            self._cond.notify_all()
        try:
            yield
        finally:
            with self._cond:
                self._armed = previous
                self._cond.notify_all()

    def _start(self) -> None:
        if self._thread is None or not self._thread.is_alive():
            self._thread = threading.Thread(target=self._watch, name="mnse-watchdog", daemon=True)
            self._thread.start()

    def _watch(self) -> None:
        with self._cond:
            while True:
                armed = self._armed
                if armed is None:
                    self._cond.wait()
                    continue
                left = armed[0] - time.monotonic()
                if left > 0:
                    self._cond.wait(timeout=min(left, threading.TIMEOUT_MAX))  # a longer wait raises OverflowError
                    continue
                self._exit_fn(armed[1](), armed[2])  # under the lock: the step cannot end in between
                self._armed = None  # only reached with an exit_fn that returns (tests)


_SHARED: list[Watchdog] = []


def shared() -> Watchdog:
    """The process's watchdog: one thread for the deadlines of every run (`training.run`, `distributed`)."""
    if not _SHARED:
        _SHARED.append(Watchdog())
    return _SHARED[0]
