"""One run per run directory: a second process gets one line naming the holder; a killed holder leaves no block."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys

import pytest

from mnse_jax.runner.lock import LOCK_FILE, RunDirBusy, RunLock
from mnse_jax.train import main

HOLD = "import sys, time; from mnse_jax.runner.lock import RunLock; RunLock(sys.argv[1]).acquire(); print('held', flush=True); time.sleep(600)"  # noqa: E501


def holder(run_dir) -> subprocess.Popen:
    child = subprocess.Popen([sys.executable, "-c", HOLD, str(run_dir)], stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "held"
    return child


def test_a_second_process_is_refused_naming_the_holder(tmp_path, capsys):
    """Another process holds the directory: `python -m mnse_jax.train` on it exits 2 with one line, before compiling."""
    child = holder(tmp_path)
    try:
        assert main(["preset=smoke", "env=pointmass", f"run_dir={tmp_path}"]) == 2
        (line,) = capsys.readouterr().err.splitlines()
        assert line.startswith(f"error: run_dir='{tmp_path}' is in use by another run (pid {child.pid} on host ")
        assert not (tmp_path / "metrics.jsonl").exists()
    finally:
        child.kill()
        child.wait()
    # kill -9 left the lock file behind with the dead holder's record: not stale, the kernel dropped the lock
    assert json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == child.pid
    with RunLock(tmp_path):
        assert json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == os.getpid()
    assert not (tmp_path / LOCK_FILE).exists()  # released: the file removed, no empty run.lock left behind


def test_in_process_lock_is_exclusive_and_released_on_error(tmp_path):
    with pytest.raises(ZeroDivisionError), RunLock(tmp_path):
        with pytest.raises(RunDirBusy, match=f"pid {os.getpid()} on host {socket.gethostname()}"):
            RunLock(tmp_path).acquire()
        1 / 0  # noqa: B018
    with RunLock(tmp_path):  # released by the exception
        pass


def test_without_flock_the_recorded_pid_and_host_decide(tmp_path, monkeypatch):
    """A file system without flock (ENOLCK): a live pid on this host holds the directory, a dead one is stale."""
    import fcntl

    def no_flock(fd, op):
        raise OSError(37, "No locks available")  # ENOLCK

    monkeypatch.setattr(fcntl, "flock", no_flock)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    record = {"pid": child.pid, "host": socket.gethostname(), "started": "then"}
    (tmp_path / LOCK_FILE).write_text(json.dumps(record))
    with pytest.raises(RunDirBusy, match=f"pid {child.pid}"):
        RunLock(tmp_path).acquire()
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    with RunLock(tmp_path):  # the holder is gone: stale, taken over
        assert json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == os.getpid()
