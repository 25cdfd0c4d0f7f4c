"""How a run ends when it cannot go on: exit statuses, and file-system errors turned into one line.

Exit statuses of `python -m mnse_jax.train` (docs/failures.md lists every failure mode):
  0 finished; 1 an unexpected error (a traceback: a bug to report); 2 bad input (a configuration value, a run
  directory that cannot be used or is held by another run, a resume directory without a usable checkpoint);
  3 diverged (a non-finite loss, parameter or return); 4 a file-system failure during the run (disk full,
  read-only, permission); 5 stalled (a chunk or evaluation ran longer than `stall_timeout_s`: the watchdog);
  128 + the signal number (130 SIGINT, 143 SIGTERM) interrupted: after its checkpoint, or at once during start-up
  or on a second signal.

A file-system error is found anywhere in an exception's chain (`__cause__` / `__context__`): an `OSError` with an
errno, or an error whose text carries the system's message for one (orbax and tensorstore wrap the OSError of a
write in their own exceptions, with `[OS error 28: No space left on device]` in the text).
"""

from __future__ import annotations

import errno
import logging
import os
import shutil
import sys
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from mnse_jax.config import ConfigError

EXIT_OK, EXIT_ERROR, EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_FILE_SYSTEM, EXIT_STALLED = 0, 1, 2, 3, 4, 5
FILE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOTDIR, errno.EISDIR,
               errno.EEXIST, errno.EIO, errno.ENOENT, errno.ENAMETOOLONG, errno.ELOOP)  # fmt: skip
# Matched in an error's text too (ENOENT, EEXIST and EPERM are not: their messages also describe other failures).
TEXT_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.ENOTDIR, errno.EISDIR, errno.EIO,
               errno.ENAMETOOLONG)  # fmt: skip


def interrupted_status(signum: int) -> int:
    """The shell's convention for a process ended by signal `signum` (130 for SIGINT, 143 for SIGTERM)."""
    return 128 + signum


class RunFailure(RuntimeError):
    """A run that stopped before finishing; the message is one line, `exit_status` what the command line returns."""

    exit_status = EXIT_ERROR


class Diverged(RunFailure):
    """A quantity of a chunk became NaN or infinite (see `mnse_jax.training.guard`)."""

    exit_status = EXIT_DIVERGED


class FileSystemFailure(RunFailure):
    """Writing the run directory failed during the run (disk full, read-only, permission)."""

    exit_status = EXIT_FILE_SYSTEM


def os_cause(err: BaseException) -> tuple[str, str | None] | None:
    """(the system's message, the path if known) of the first file-system error in `err`'s chain, else None."""
    seen: set[int] = set()
    chain: BaseException | None = err
    while chain is not None and id(chain) not in seen:
        seen.add(id(chain))
        if isinstance(chain, OSError) and chain.errno in FILE_ERRNOS:
            return chain.strerror or os.strerror(chain.errno), chain.filename
        text = str(chain)
        for code in TEXT_ERRNOS:
            if os.strerror(code) in text:
                return os.strerror(code), None
        chain = chain.__cause__ or chain.__context__
    return None


def remove_partial_saves(directory: Path) -> None:
    """Delete `*.orbax-checkpoint-tmp*` folders of saves that did not commit (never a committed checkpoint)."""
    if directory.is_dir():
        for tmp in directory.glob("*.orbax-checkpoint-tmp*"):
            shutil.rmtree(tmp, ignore_errors=True)


@contextmanager
def start_errors(run_dir: Path) -> Iterator[None]:
    """File-system errors while setting up `run_dir` -> ConfigError (exit 2) naming the path and the cause."""
    try:
        yield
    except ConfigError:
        raise
    except Exception as err:
        cause = os_cause(err)
        if cause is None:
            raise
        where = f" ({cause[1]})" if cause[1] and str(cause[1]) != str(run_dir) else ""
        raise ConfigError(
            f"run_dir={str(run_dir)!r} cannot be used: {cause[0]}{where}; allowed: a writable directory path"
        ) from err


def _is_write_noise(unraisable: Any) -> bool:
    """Whether an unraisable exception is the echo of a failed background write (orbax / tensorstore callbacks
    reaching an event loop that the failed save already closed, or the write's own file-system error)."""
    exc = unraisable.exc_value
    closed = isinstance(exc, RuntimeError) and "Event loop is closed" in str(exc)
    return exc is not None and (closed or os_cause(exc) is not None)


def mute_write_noise() -> Callable[[], None]:
    """Silence what a failed checkpoint write echoes besides its error: orbax's error logs (a traceback per
    background save thread, via absl), asyncio's "Task exception was never retrieved" logs, the "Event loop is
    closed" callbacks (`sys.unraisablehook`), "coroutine was never awaited" warnings (filtered until the caller's
    `warnings.catch_warnings` ends, or the process). Returns the function that restores the loggers and the hook
    (`train.main` never calls it: after exit 4 the process ends, while the failed save's threads still finish)."""
    loggers = [logging.getLogger(name) for name in ("absl", "asyncio")]
    levels, hook = [log.level for log in loggers], sys.unraisablehook
    for log in loggers:
        log.setLevel(logging.CRITICAL)
    sys.unraisablehook = lambda u: None if _is_write_noise(u) else hook(u)
    warnings.filterwarnings("ignore", message="coroutine .* was never awaited", category=RuntimeWarning)

    def restore() -> None:
        sys.unraisablehook = hook
        for log, level in zip(loggers, levels, strict=True):
            log.setLevel(level)

    return restore


DAMAGED_READ_LOGS = ("Failed to read Metadata file", "Metadata file does not exist", "Failed to get item metadata")


class _DamagedReads(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not any(record.getMessage().startswith(text) for text in DAMAGED_READ_LOGS)


def mute_damaged_reads() -> None:
    """Drop orbax's logs about a checkpoint whose metadata does not read (once per reader, several per step): the
    command lines report each damaged checkpoint in one line of their own. Idempotent; other logs still show."""
    absl = logging.getLogger("absl")
    if not any(isinstance(f, _DamagedReads) for f in absl.filters):
        absl.addFilter(_DamagedReads())


@contextmanager
def quiet_writes() -> Iterator[None]:
    """`mute_write_noise` for the body (also closing a checkpoint manager whose last save failed)."""
    with warnings.catch_warnings():
        restore = mute_write_noise()
        try:
            yield
        finally:
            restore()


@contextmanager
def run_errors(run_dir: Path, checkpoints: Path, latest: Callable[[], int | None]) -> Iterator[None]:
    """File-system errors during training -> FileSystemFailure (exit 4); partial checkpoint folders removed.

    `latest()` gives the newest committed checkpoint step (named in the message as the one kept). Orbax's own error
    logs and the other echoes of a failed write are muted meanwhile (`mute_write_noise`): an error it logs reaches
    the caller anyway, as this one line or, if not a file-system error, as the exception with its traceback.
    """
    try:
        with quiet_writes():
            yield
    except (RunFailure, ConfigError):
        raise
    except Exception as err:
        cause = os_cause(err)
        if cause is None:
            raise
        remove_partial_saves(checkpoints)
        try:
            step = latest()
        except Exception:
            step = None
        kept = (
            f"checkpoint {step} is kept; resume={str(run_dir)!r} continues from it once the cause is fixed"
            if step is not None
            else "no checkpoint had been written yet"
        )
        where = f" ({cause[1]})" if cause[1] else ""
        raise FileSystemFailure(f"writing run_dir={str(run_dir)!r} failed: {cause[0]}{where}; {kept}") from err
