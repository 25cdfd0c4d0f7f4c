"""A run directory's parts, what a new run may take and what a failed start leaves behind.

A directory holds a run (or what is left of one) as soon as it has any file the project writes: `config.yaml`,
`layout.json`, `metrics.jsonl`, the policy file, the learning curve, a non-empty `checkpoints/`,
`checkpoints.damaged/`, `play/` or `tensorboard/` (a lone `policy.msgpack` copied into a new folder counts). A new
run refuses such a directory before it creates or writes anything (`refuse_existing`), so nothing a user made is
replaced. `claim` creates the directory and takes its lock; a start that fails before the run
wrote a metrics row or a checkpoint (bad input found late, a compile error, a TensorBoard folder that cannot be
made, a signal, the watchdog) removes what it created (`config.yaml`, `layout.json`, an empty `metrics.jsonl`,
`checkpoints/`, `run.lock`, the directory itself), so a failed start leaves the file system as it found it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from mnse_jax.config import ConfigError
from mnse_jax.runner.failures import start_errors
from mnse_jax.runner.hard_exit import cleanup_on_hard_exit
from mnse_jax.runner.lock import LOCK_FILE, RunLock
from mnse_jax.runner.metrics import read_metrics

FILES = ("config.yaml", "layout.json", "metrics.jsonl")  # the files of a run, written by process 0
OUTPUTS = ("policy.msgpack", "learning_curve.png")  # written at a run's end: a user may have kept them alone
FOLDERS = ("checkpoints", "checkpoints.damaged", "play", "tensorboard")  # once they hold anything


def run_parts(run_dir: Path) -> list[str]:
    """The parts of a run that `run_dir` holds (empty: no run there)."""
    files = [name for name in (*FILES, *OUTPUTS) if (run_dir / name).exists()]
    folders = [name for name in FOLDERS if (run_dir / name).is_dir() and any((run_dir / name).iterdir())]
    return folders + files


def refuse_existing(run_dir: Path) -> None:
    """ConfigError (one line, exit 2) if `run_dir` holds any part of a run: a new run never writes into one."""
    with contextlib.suppress(OSError):  # an unreadable directory is refused when the run creates it
        parts = run_parts(run_dir)
        if parts:
            resumable = any(p in parts for p in (*FILES, "checkpoints", "checkpoints.damaged"))  # a run's own
            hint = f"resume={str(run_dir)!r} or a new run_dir" if resumable else "a new run_dir (or move them away)"
            raise ConfigError(f"run_dir={str(run_dir)!r} already holds a run ({', '.join(parts)}); allowed: {hint}")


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


def _wrote_nothing(run_dir: Path) -> bool:
    """True while a run has committed no checkpoint and written no metrics row: it is still starting up."""
    folder = run_dir / "checkpoints"
    committed = folder.is_dir() and any(p.name.isdigit() for p in folder.iterdir())
    metrics = run_dir / "metrics.jsonl"
    return not committed and (not metrics.is_file() or metrics.stat().st_size == 0)


def _tidy(run_dir: Path, before: set[str], made_dir: bool, made_lock: bool) -> None:
    """Remove what a failed start created (entries not in `before`), if the run has written nothing yet."""
    with contextlib.suppress(OSError):
        if not run_dir.is_dir() or not _wrote_nothing(run_dir):
            return
        for path in run_dir.iterdir():
            if path.name in before or path.name == LOCK_FILE:
                continue
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path, ignore_errors=True)
            else:
                path.unlink(missing_ok=True)
    if made_lock:
        with contextlib.suppress(OSError):
            os.unlink(run_dir / LOCK_FILE)  # still held: a waiting run re-checks the file it locked
    if made_dir:
        with contextlib.suppress(OSError):
            run_dir.rmdir()  # only if empty


@contextlib.contextmanager
def claim(run_dir: Path, *, primary: bool) -> Iterator[None]:
    """Create `run_dir` and hold its lock (process 0 holds it for all) for the body; tidy up after a failed start.

    A start that fails (an exception, or a hard exit from a signal or the watchdog) before the run wrote a metrics
    row or a checkpoint removes every entry it created; what existed before stays, whatever happens.
    """
    with start_errors(run_dir):
        made_dir = not run_dir.exists()
        run_dir.mkdir(parents=True, exist_ok=True)
        made_lock = not (run_dir / LOCK_FILE).exists()
        lock = RunLock(run_dir) if primary else None
        if lock is not None:
            lock.acquire()
        before = set(os.listdir(run_dir))  # under the lock: no other run writes here meanwhile
    tidy = lambda: _tidy(run_dir, before, made_dir, made_lock)
    try:
        with cleanup_on_hard_exit(tidy if primary else lambda: None):
            yield
    except BaseException:
        if primary:
            tidy()
        raise
    finally:
        if lock is not None:
            lock.release()
