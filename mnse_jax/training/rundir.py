"""A run directory's parts, what a new run may take and what a failed start leaves behind.

A directory holds a run as soon as it has any of its parts: `config.yaml`, `layout.json`, `metrics.jsonl`, a
non-empty `checkpoints/` or `checkpoints.damaged/`. A new run refuses such a directory before it creates or writes
anything (`refuse_existing`). `claim` creates the directory and takes its lock; a start that fails before the run
wrote any part (bad input found late, a compile error, an interrupt) removes what it created (the empty
`checkpoints/`, `run.lock`, the directory itself), so a failed start leaves the file system as it found it.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from mnse_jax.config import ConfigError
from mnse_jax.host.metrics import read_metrics
from mnse_jax.training.failures import start_errors
from mnse_jax.training.lock import LOCK_FILE, RunLock

FILES = ("config.yaml", "layout.json", "metrics.jsonl")  # the files of a run, written by process 0
FOLDERS = ("checkpoints", "checkpoints.damaged")  # a run's folders, once they hold anything


def run_parts(run_dir: Path) -> list[str]:
    """The parts of a run that `run_dir` holds (empty: no run there)."""
    files = [name for name in FILES if (run_dir / name).exists()]
    folders = [name for name in FOLDERS if (run_dir / name).is_dir() and any((run_dir / name).iterdir())]
    return folders + files


def refuse_existing(run_dir: Path) -> None:
    """ConfigError (one line, exit 2) if `run_dir` holds any part of a run: a new run never writes into one."""
    with contextlib.suppress(OSError):  # an unreadable directory is refused when the run creates it
        parts = run_parts(run_dir)
        if parts:
            raise ConfigError(
                f"run_dir={str(run_dir)!r} already holds a run ({', '.join(parts)}); allowed: "
                f"resume={str(run_dir)!r} or a new run_dir"
            )


def check_metrics(resume_dir: Path) -> None:
    """ConfigError (one line) if the metrics file of `resume_dir` has a corrupt line before its last (a last line
    cut short by a kill is expected and dropped), before the resume rewrites the file."""
    path = resume_dir / "metrics.jsonl"
    if not path.exists():
        return
    try:
        read_metrics(path)
    except ValueError as err:
        raise ConfigError(
            f"resume={str(resume_dir)!r}: {err}; allowed: repair or delete that line (the file is unchanged), then "
            "resume again"
        ) from None


def _tidy(run_dir: Path, made_dir: bool, made_lock: bool) -> None:
    """Remove what a failed start created, if the run wrote none of its parts."""
    if run_parts(run_dir):
        return
    with contextlib.suppress(OSError):
        (run_dir / "checkpoints").rmdir()  # only if empty
    if made_lock:
        with contextlib.suppress(OSError):
            os.unlink(run_dir / LOCK_FILE)  # still held: a waiting run re-checks the file it locked
    if made_dir:
        with contextlib.suppress(OSError):
            run_dir.rmdir()  # only if empty


@contextlib.contextmanager
def claim(run_dir: Path, *, primary: bool) -> Iterator[None]:
    """Create `run_dir` and hold its lock (process 0 holds it for all) for the body; tidy up after a failed start.

    A directory or lock file that existed before stays, whatever happens.
    """
    with start_errors(run_dir):
        made_dir = not run_dir.exists()
        run_dir.mkdir(parents=True, exist_ok=True)
        made_lock = not (run_dir / LOCK_FILE).exists()
        lock = RunLock(run_dir) if primary else None
        if lock is not None:
            lock.acquire()
    try:
        yield
    except BaseException:
        if primary:
            _tidy(run_dir, made_dir, made_lock)
        raise
    finally:
        if lock is not None:
            lock.release()
