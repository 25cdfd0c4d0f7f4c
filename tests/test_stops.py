"""A run that cannot hang silently (docs/failures.md): signals during start-up, a chunk and a save, the stall
watchdog, an unreachable coordinator, and the one-thread XLA:CPU pool (mnse_jax/host/cpu_threads.py).

The runs are child processes of the command line (`tests/data/blocked_run.py` makes one step block forever inside a
compiled call, as the CPU deadlock did); each test asserts the exit status, the stderr lines and that the run
directory's files are as they were when the run blocked. Pointmass on the CPU, with the test-wide XLA cache.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mnse_jax.host import cpu_threads
from mnse_jax.runner.watchdog import Watchdog
from mnse_jax.train import main

ROOT = Path(__file__).resolve().parents[1]
BLOCKED = ROOT / "tests" / "data" / "blocked_run.py"
ARGS = [
    "preset=smoke",
    "hidden=[32,32]",
    "env=pointmass",
    "algo=sac",
    "num_envs=8",
    "total_steps=2400",
    "buffer_size=2400",
    "learning_starts=400",
    "log_every=400",
    "eval_every=800",
    "checkpoint_every=800",
    "progress=False",
]


def _env(**extra: str) -> dict[str, str]:
    return {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1", **extra}


def files(run_dir: Path) -> dict[str, bytes]:
    """Every file of the run directory (but the lock, which records its holder) and its bytes."""
    if not run_dir.exists():
        return {}
    return {str(p.relative_to(run_dir)): p.read_bytes() for p in sorted(run_dir.rglob("*")) if p.is_file()
            and p.name != "run.lock"}  # fmt: skip


def lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip()]


def blocked(tmp_path: Path, where: str, after: int, keys: list[str], signals: list[int]) -> tuple[int, str, dict]:
    """Run the command line with `where` blocked after `after` calls; once blocked, send `signals` (0.5 s apart).

    Returns the exit status, stderr and the run directory's files when it blocked."""
    run_dir, out = tmp_path / "run", tmp_path / "stdout"
    with out.open("w") as stdout:
        child = subprocess.Popen(
            [sys.executable, str(BLOCKED), where, str(after), *ARGS, *keys, f"run_dir={run_dir}"],
            stdout=stdout, stderr=subprocess.PIPE, text=True, env=_env(), cwd=ROOT,
        )  # fmt: skip
        deadline = time.monotonic() + 300
        while f"blocked {where}" not in out.read_text() and child.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert f"blocked {where}" in out.read_text(), child.stderr.read() if child.poll() is not None else "timeout"
        before = files(run_dir)
        for signum in signals:
            child.send_signal(signum)
            time.sleep(0.5)
        _, err = child.communicate(timeout=120)
    return child.returncode, err, before


def test_second_sigterm_during_a_chunk_exits_143_at_once_and_the_checkpoint_resumes(tmp_path):
    """The hang's escape hatch: chunk 4 never returns; SIGTERM asks to stop, the second ends the process at once."""
    status, err, before = blocked(tmp_path, "chunk", 3, [], [signal.SIGTERM, signal.SIGTERM])
    assert status == 143, err
    first, second = lines(err)
    assert first.startswith("[SIGTERM] interrupt received: finishing the current chunk")
    assert second.startswith("[SIGTERM] interrupted again: exiting now, without finishing chunk 4; checkpoint 2 in ")
    run_dir = tmp_path / "run"
    assert f"resume={str(run_dir)!r} continues from it" in second
    assert files(run_dir) == before and "checkpoints/2/_CHECKPOINT_METADATA" in before
    assert main([f"resume={run_dir}"]) == 0  # the last checkpoint is valid: the run finishes from it


def test_second_sigterm_during_a_save_exits_143(tmp_path):
    """A save that does not return (the first, of checkpoint 2): two SIGTERMs exit 143 in one line each, not 130."""
    status, err, before = blocked(tmp_path, "save", 0, [], [signal.SIGTERM, signal.SIGTERM])
    assert status == 143, err
    first, second = lines(err)
    assert first.startswith("[SIGTERM] interrupt received")
    assert second == "[SIGTERM] interrupted again: exiting now, without finishing checkpoint 2; no checkpoint had " + (
        "been written yet"
    )
    assert files(tmp_path / "run") == before


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_start_up_exits_at_once_in_one_line(tmp_path, signum):
    """Before the first chunk (here: a prefill that never returns) one signal ends the run: one line, 128 + signum."""
    status, err, before = blocked(tmp_path, "prefill", 0, [], [signum])
    assert status == 128 + signum, err
    name = signal.Signals(signum).name
    assert lines(err) == [
        f"[{name}] interrupted during start-up (before the first chunk): exiting now; no checkpoint had been "
        "written yet"
    ]
    assert files(tmp_path / "run") == before


def test_the_stall_watchdog_ends_a_hung_evaluation_with_exit_5(tmp_path):
    """The issue's hang (the first evaluation never returns) with stall_timeout_s=30: one line, exit 5."""
    start = time.monotonic()
    status, err, before = blocked(tmp_path, "evaluate", 0, ["stall_timeout_s=30"], [])
    assert status == 5, err
    (line,) = lines(err)
    assert line.startswith(
        "error: stalled: the evaluation after chunk 2 made no progress for 30 s (stall_timeout_s=30)"
    )
    assert "no checkpoint had been written yet" in line and "docs/failures.md" in line
    assert files(tmp_path / "run") == before and time.monotonic() - start < 400


def test_watchdog_fires_only_past_its_deadline():
    exits: list[tuple[str, int]] = []
    dog = Watchdog(exit_fn=lambda line, status: exits.append((line, status)))
    with dog.deadline(5.0, lambda: "late", 5):
        time.sleep(0.05)
    with dog.deadline(None, lambda: "never", 5):
        time.sleep(0.05)
    assert exits == []
    with dog.deadline(0.05, lambda: "stalled", 5):
        time.sleep(0.5)
    assert exits == [("stalled", 5)]


HARD_EXIT_CHILD = """
import logging, os, sys, threading, time
from mnse_jax.runner.hard_exit import cleanup_on_hard_exit, hard_exit
def chatter():  # a thread that keeps logging to stderr, as orbax's checkpoint thread does when its folder vanishes
    while True:
        logging.error("background thread complains")
        time.sleep(0.001)
def cleanup():
    print("cleanup complains", file=sys.stderr, flush=True)
    time.sleep(0.1)
    open(sys.argv[1], "w").close()
threading.Thread(target=chatter, daemon=True).start()
time.sleep(0.05)
with cleanup_on_hard_exit(cleanup):
    hard_exit("error: stalled: the one line", 5)
"""


def test_a_hard_exit_prints_only_its_line_whatever_its_cleanups_and_other_threads_write(tmp_path):
    marker = tmp_path / "cleaned"
    done = subprocess.run([sys.executable, "-c", HARD_EXIT_CHILD, str(marker)], capture_output=True, text=True,
                          env=_env(), timeout=120)  # fmt: skip
    assert done.returncode == 5 and marker.exists()
    after = lines(done.stderr)[lines(done.stderr).index("error: stalled: the one line") + 1 :]
    assert "cleanup complains" not in done.stderr and after == [], done.stderr


def test_an_unreachable_coordinator_times_out_in_one_line(tmp_path):
    """distributed=auto as process 1 of 2, nobody at the coordinator's port: one line and exit 2, nothing written."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = _env(JAX_COORDINATOR_ADDRESS=f"127.0.0.1:{port}", JAX_NUM_PROCESSES="2", JAX_PROCESS_ID="1")
    run_dir = tmp_path / "run"
    keys = [*ARGS, "distributed=auto", "connect_timeout_s=3", f"run_dir={run_dir}"]
    done = subprocess.run([sys.executable, "-m", "mnse_jax.train", *keys], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=180)  # fmt: skip
    assert done.returncode == 2, done.stderr
    (line,) = lines(done.stderr)
    assert line.startswith("error: distributed=auto: the cluster did not form within connect_timeout_s=3 ")
    assert f"coordinator 127.0.0.1:{port}, process 1 of 2" in line and not run_dir.exists()


def test_limit_cpu_pool_sets_one_thread_only_where_it_may(monkeypatch):
    monkeypatch.setattr(cpu_threads, "_backends_started", lambda: False)
    monkeypatch.setattr(cpu_threads, "lapack_fans_out", lambda: True)
    env = {"JAX_PLATFORMS": "cpu"}
    assert cpu_threads.limit_cpu_pool(env) == "set" and env["PJRT_NPROC"] == "1" and cpu_threads.cpu_pool_limited(env)
    assert cpu_threads.limit_cpu_pool({"JAX_PLATFORMS": "cpu", "PJRT_NPROC": "2"}) == "user"
    assert cpu_threads.limit_cpu_pool({"JAX_PLATFORMS": "cpu", "NPROC": "4"}) == "user"
    assert cpu_threads.limit_cpu_pool({"JAX_PLATFORMS": "cuda"}) == "accelerator"
    monkeypatch.setattr(cpu_threads, "_backends_started", lambda: True)
    assert cpu_threads.limit_cpu_pool({"JAX_PLATFORMS": "cpu"}) == "late"
    monkeypatch.setattr(cpu_threads, "lapack_fans_out", lambda: False)
    assert cpu_threads.limit_cpu_pool({"JAX_PLATFORMS": "cpu"}) == "unaffected"


def test_the_jaxlib_releases_whose_lapack_kernels_wait_on_the_pool():
    affected = ["0.10.0", "0.10.2", "0.11.0", "unknown"]
    assert all(cpu_threads.lapack_fans_out(v) for v in affected)
    assert not any(cpu_threads.lapack_fans_out(v) for v in ["0.9.2", "0.11.1", "0.12.0", "1.0"])


@pytest.mark.parametrize(("given", "threads"), [(None, 1), ("2", 2)])
def test_importing_mnse_jax_gives_xla_one_cpu_thread(given, threads):
    """XLA's intra-op pool (threads tf_XLAEigen) has one thread after `import mnse_jax`, unless PJRT_NPROC is set."""
    code = (
        "import mnse_jax, jax, jax.numpy as jnp, pathlib; jnp.ones(3).block_until_ready(); "
        "print(sum(p.read_text().strip() == 'tf_XLAEigen' for p in pathlib.Path('/proc/self/task').glob('*/comm')))"
    )
    env = {k: v for k, v in _env().items() if k not in ("PJRT_NPROC", "NPROC")}
    if given is not None:
        env["PJRT_NPROC"] = given
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    assert int(done.stdout.split()[-1]) == threads


@pytest.mark.parametrize("error", [IndexError("list index out of range"), OSError("")])
def test_a_jax_distributed_failure_of_any_kind_is_one_line(monkeypatch, error):
    """jax.distributed.initialize raises IndexError for an unresolvable host ('nohost') and OSError for a socket
    failure: each becomes the one-line ConfigError (exit 2 on the command line), never a traceback."""
    import jax

    from mnse_jax.config import ConfigError, TrainConfig
    from mnse_jax.runner import distributed

    def fail(**_: object) -> None:
        raise error

    monkeypatch.setenv("JAX_COORDINATOR_ADDRESS", "nohost:1234")
    monkeypatch.setenv("JAX_NUM_PROCESSES", "2")
    monkeypatch.setenv("JAX_PROCESS_ID", "0")
    monkeypatch.setattr(jax.distributed, "initialize", fail)
    config = TrainConfig.from_preset("smoke", env="pointmass", distributed="auto", connect_timeout_s=30.0)
    with pytest.raises(ConfigError) as err:
        distributed.initialize(config)
    message = str(err.value)
    assert "\n" not in message and message.startswith("distributed=auto: jax.distributed.initialize failed (")
    assert message.count("distributed=auto") == 1 and (str(error) or type(error).__name__) in message
