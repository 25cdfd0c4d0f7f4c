"""One run per run directory: an exclusive lock on `<run_dir>/run.lock`, held for the run's lifetime.

The lock is the kernel's (`fcntl.flock`) on an open file, so it goes away with the process however that ends
(return, exception, `kill -9`): a lock file left by a killed run is never stale, the next run takes it over. The
file records the holder's pid, host and start time, which a second run names in its one-line refusal. On a file
system without `flock` (some network mounts) the recorded pid and host decide: a live pid on this host holds the
directory, anything else is stale and taken over. A running run never deletes the file; releasing the lock removes
it, while still holding it (so a finished run directory has no `run.lock`), as does a start that fails before
writing anything (`runner.rundir`); a run that then finds it holds a removed file locks the new one, so two runs
never hold two files of the same name.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import time
from pathlib import Path
from types import TracebackType

from mnse_jax.config import ConfigError

LOCK_FILE = "run.lock"


class RunDirBusy(ConfigError):
    """Another live run holds the run directory."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


class RunLock:
    """`with RunLock(run_dir):` holds `run_dir` exclusively (RunDirBusy, one line naming the holder, if held)."""

    def __init__(self, run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_FILE
        self._fd: int | None = None

    def _holder(self) -> dict:
        try:
            return json.loads(os.pread(self._fd, 4096, 0) or b"{}")  # type: ignore[arg-type]
        except ValueError:
            return {}

    def _refuse(self, holder: dict) -> None:
        os.close(self._fd)  # type: ignore[arg-type]
        self._fd = None
        who = f"pid {holder.get('pid', '?')} on host {holder.get('host', '?')}, since {holder.get('started', '?')}"
        raise RunDirBusy(
            f"run_dir={str(self.run_dir)!r} is in use by another run ({who}); allowed: wait for it to end, or "
            "another run_dir"
        )

    def _unlinked(self) -> bool:
        """Whether the file this lock holds is no longer `path` (a failed start removed it meanwhile)."""
        try:
            now, held = os.stat(self.path), os.fstat(self._fd)  # type: ignore[arg-type]
        except FileNotFoundError:
            return True
        return (now.st_dev, now.st_ino) != (held.st_dev, held.st_ino)

    def acquire(self) -> None:
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            if self._unlinked():  # locked a removed file: lock the one that is there now
                os.close(self._fd)
                self.acquire()
                return
        except BlockingIOError:
            self._refuse(self._holder())
        except OSError as err:  # no flock here: fall back on the recorded pid and host
            if err.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                raise
            holder = self._holder()
            pid = holder.get("pid")
            here = holder.get("host") == socket.gethostname() and isinstance(pid, int) and pid != os.getpid()
            if here and _alive(pid):
                self._refuse(holder)
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, json.dumps(me).encode() + b"\n", 0)

    def release(self) -> None:
        """Drop the lock and remove the lock file, while still holding it (idempotent)."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):  # a read-only or full disk must not hide the error that ended the run
            os.ftruncate(self._fd, 0)
            if not self._unlinked():  # the file is still the one this lock holds
                os.unlink(self.path)  # a run that locked it meanwhile re-checks the file it locked
        os.close(self._fd)  # closing releases the flock
        self._fd = None

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.release()
