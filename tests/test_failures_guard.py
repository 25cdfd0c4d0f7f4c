"""Nothing a user made is lost or silently replaced (docs/failures.md): a lone policy file, another run's policy, a
crafted policy file, signals at every moment, the bounds table, start-up failures that remove what they created,
play's arguments and output folder, run_dir as typed, and damaged checkpoints reported in their own lines only.

One finished pointmass run and one onestep run (module-scoped) are copied where a case needs a run; most cases are
refused before anything compiles. Three cases run the command line in a child process (signals, the watchdog).
"""

from __future__ import annotations

import errno
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from flax import serialization
from run_files import copy, snapshot

from mnse_jax.config import ConfigError, TrainConfig, train_config
from mnse_jax.config.cli import parse_args
from mnse_jax.config.validate import MAX_STEPS
from mnse_jax.policy.files import load_policy
from mnse_jax.runner import interrupt, rundir
from mnse_jax.runner.loop import run
from mnse_jax.runner.watchdog import Watchdog
from mnse_jax.train import main

TINY = dict(
    env="pointmass", algo="sac", num_envs=8, hidden=(32, 32), total_steps=2_400, buffer_size=2_400,
    learning_starts=400, log_every=400, eval_every=800, checkpoint_every=800, progress=False,
)  # fmt: skip
ARGS = ["preset=smoke", "hidden=[32,32]"] + [f"{k}={v}" for k, v in TINY.items() if k != "hidden"]
CHILD_ENV = {**os.environ, "JAX_PLATFORMS": "cpu"}


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished pointmass run (absolute path): checkpoints 4 and 5, its files, policy.msgpack, the curve."""
    run_dir = tmp_path_factory.mktemp("guard") / "pointmass"
    run(TrainConfig.from_preset("smoke", **TINY), run_dir=run_dir)
    return run_dir.resolve()


@pytest.fixture(scope="module")
def onestep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A one-chunk onestep run: another env's policy file."""
    run_dir = tmp_path_factory.mktemp("guard") / "onestep"
    config = TrainConfig.from_preset("smoke", **{**TINY, "env": "onestep", "total_steps": 800, "buffer_size": 800})
    run(config, run_dir=run_dir)
    return run_dir.resolve()


def err_lines(capfd: pytest.CaptureFixture[str]) -> list[str]:
    return [line for line in capfd.readouterr().err.splitlines() if line.strip()]


def one_line(capfd: pytest.CaptureFixture[str], status: int, code: int) -> str:
    """Assert the exit status and exactly one `error: ` line on stderr (no traceback, no warning)."""
    lines = err_lines(capfd)
    assert status == code, lines
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    return lines[0]


# ------------------------------------------------------------------------------------------- 1. nothing replaced
@pytest.mark.parametrize(
    "part", ["policy.msgpack", "learning_curve.png", "play/seed0-deterministic.png", "tensorboard/seed0/x"]
)
def test_a_folder_with_any_file_of_the_project_refuses_a_new_run(tmp_path, capfd, part):
    folder = tmp_path / "kept"
    (folder / part).parent.mkdir(parents=True)
    (folder / part).write_bytes(b"a user's file")
    before = snapshot(folder)
    capfd.readouterr()
    line = one_line(capfd, main([*ARGS, f"run_dir={folder}"]), 2)
    assert f"run_dir='{folder}' already holds a run ({part.split('/')[0]})" in line
    assert "allowed: a new run_dir" in line and "resume=" not in line  # a lone file is not resumable
    assert snapshot(folder) == before


def test_run_parts_names_every_output_and_ignores_empty_folders(tmp_path):
    for name in ("play", "tensorboard", "checkpoints"):
        (tmp_path / name).mkdir()
    assert rundir.run_parts(tmp_path) == []  # empty folders: what a failed start may leave, not a run
    (tmp_path / "policy.msgpack").write_bytes(b"")
    (tmp_path / "play" / "x.mp4").write_bytes(b"")
    assert rundir.run_parts(tmp_path) == ["play", "policy.msgpack"]


def test_a_resume_of_a_finished_run_rewrites_nothing(finished, tmp_path, capfd):
    run_dir = copy(finished, tmp_path)
    before = snapshot(run_dir)
    time.sleep(0.01)
    capfd.readouterr()
    assert main([f"resume={run_dir}"]) == 0
    assert err_lines(capfd) == []
    assert snapshot(run_dir) == before  # config.yaml's buffer_size, policy.msgpack and the curve included


# ------------------------------------------------------------------------------------------- 2. policy files
def _record(path: Path) -> dict:
    return serialization.msgpack_restore(path.read_bytes())


def _write(path: Path, record: dict) -> Path:
    path.write_bytes(serialization.msgpack_serialize(record))
    return path


def test_a_directory_never_gives_another_runs_policy_file(finished, onestep, tmp_path, capfd):
    run_dir = copy(finished, tmp_path)
    shutil.rmtree(run_dir / "checkpoints")  # no checkpoint: the directory's policy file is all there is
    assert load_policy(run_dir).config.env == "pointmass"  # its own file loads
    shutil.copy2(onestep / "policy.msgpack", run_dir / "policy.msgpack")
    with pytest.raises(ConfigError, match=r"policy.msgpack is not the policy of the run in .*env 'onestep' in the "):
        load_policy(run_dir)
    from mnse_jax.play import main as play

    capfd.readouterr()
    assert "is not the policy of the run" in one_line(capfd, play([str(run_dir)]), 2)
    assert not (run_dir / "play").exists()  # the folder play made for its output is removed again


@pytest.mark.parametrize("craft", ["no leaves", "no config", "obs_size x", "sizes of another env", "runs"])
def test_a_crafted_policy_file_is_one_line(finished, onestep, tmp_path, craft):
    record = _record(finished / "policy.msgpack")
    if craft == "no leaves":
        del record["leaves"]
    elif craft == "no config":
        del record["config"]
    elif craft == "obs_size x":
        record["obs_size"] = "x"
    elif craft == "sizes of another env":  # onestep's sizes and leaves under pointmass's config: consistent, wrong
        record = {**_record(onestep / "policy.msgpack"), "config": record["config"]}
    else:
        record["leaves"] = {k: np.concatenate([v, v]) for k, v in record["leaves"].items()}
    path = _write(tmp_path / "policy.msgpack", record)
    with pytest.raises(ConfigError) as err:
        load_policy(path)
    message = str(err.value)
    assert "\n" not in message and str(path) in message
    expected = {
        "no leaves": "lacks the field 'leaves'",
        "no config": "lacks the field 'config'",
        "obs_size x": "has a field of the wrong type",
        "sizes of another env": "its config's env=pointmass has",
        "runs": "holds 2 run(s), its config gives 1",
    }[craft]
    assert expected in message


# ------------------------------------------------------------------------------------------- 3. signals
def _child(args: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "mnse_jax.train", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=CHILD_ENV,
    )  # fmt: skip


def test_a_signal_during_the_imports_is_one_line(tmp_path):
    child = _child([*ARGS, f"run_dir={tmp_path / 'r'}"])
    time.sleep(0.5)
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=120)
    lines = [line for line in err.splitlines() if line.strip()]
    assert child.returncode == 130, err
    assert len(lines) == 1 and lines[0].startswith("[SIGINT] interrupted "), lines
    assert not (tmp_path / "r").exists()


def test_a_signal_during_start_up_removes_what_the_run_created(tmp_path):
    run_dir = tmp_path / "r"
    child = _child([*ARGS, f"run_dir={run_dir}"])
    deadline = time.monotonic() + 180
    while not (run_dir / "run.lock").exists() and time.monotonic() < deadline and child.poll() is None:
        time.sleep(0.05)
    child.send_signal(signal.SIGTERM)
    _, err = child.communicate(timeout=120)
    lines = [line for line in err.splitlines() if line.strip()]
    assert child.returncode == 143, err
    assert len(lines) == 1 and lines[0].startswith("[SIGTERM] interrupted during start-up"), lines
    assert not run_dir.exists()  # no empty checkpoints/, no run.lock


def test_the_watchdog_at_start_up_removes_what_the_run_created(tmp_path):
    run_dir = tmp_path / "r"
    child = _child([*ARGS, "stall_timeout_s=0.001", f"run_dir={run_dir}"])
    _, err = child.communicate(timeout=240)
    lines = [line for line in err.splitlines() if line.strip()]
    assert child.returncode == 5, err
    assert len(lines) == 1 and lines[0].startswith("error: stalled: "), lines
    assert not run_dir.exists()


def test_sighup_stops_a_run_as_sigterm_does():
    stop = interrupt.GracefulInterrupt()
    assert signal.SIGHUP in stop.signals  # checked first: without a handler SIGHUP would end this process
    with stop:
        os.kill(os.getpid(), signal.SIGHUP)
        deadline = time.monotonic() + 5
        while not stop.requested and time.monotonic() < deadline:
            time.sleep(0.01)
    assert stop.requested and stop.signal == signal.SIGHUP


def test_outside_the_run_a_signal_exits_through_one_line(monkeypatch):
    """What the command lines install for the imports, the parsing and after the run: a hard exit, never an
    exception that a garbage-collection callback could swallow."""
    ended: list[tuple[str, int]] = []
    monkeypatch.setattr(interrupt, "hard_exit", lambda line, status: ended.append((line, status)))
    previous = interrupt.exit_on_signals(lambda signum: "after the run")
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    assert ended == [("[SIGTERM] after the run", 143)]


# ------------------------------------------------------------------------------------------- 4. bounds
@pytest.mark.parametrize(
    ("args", "shown"),
    [
        (["nse_states=-1"], "nse_states=-1 is out of range; allowed: > 0"),
        (["nse_states=0"], "nse_states=0 is out of range; allowed: > 0"),
        (["updates_per_step=1e30"], "updates_per_step=1e+30 is out of range; allowed: <= 4096"),
        (["updates_per_step=99999999999"], "updates_per_step=99999999999.0 is out of range"),
        (["nse_samples=2147483647"], "nse_samples=2147483647 is out of range; allowed: <= 16384"),
        (["nse_states=4096", "nse_samples=16384"], "nse_pairs=1099511627776 is out of range"),
        (["eval_episodes=2147483647"], "eval_episodes=2147483647 is out of range"),
        (["hidden=[2147483647]"], "hidden=[2147483647] is out of range; allowed: <= 16384"),
        (["batch_size=2147483647"], "batch_size=2147483647 is out of range; allowed: <= 1000000"),
        (["batch_size=3000", "buffer_size=2000"], "batch_size=3000 is out of range; allowed: <= 2000"),
        (["algo=mnse", "mnse.mapping_bins=1e8"], "mnse.mapping_bins=100000000 is out of range"),
        (["log_every=2147483647"], "log_every=2147483647 is out of range; allowed: <= 2146435072"),
        ([f"log_every={MAX_STEPS}", "total_steps=20000"], f"total_env_steps={MAX_STEPS + 10112} is out of range"),
        (["checkpoint_every=2147483647"], "checkpoint_every=2147483647 is out of range"),
        (["updates_per_step=4096", "total_steps=2000000"], "total_updates="),
        (["connect_timeout_s=1e30"], "connect_timeout_s=1e+30 is out of range"),
        (["stall_timeout_s=1e30"], "stall_timeout_s=1e+30 is out of range"),
    ],
)
def test_every_numeric_key_has_a_bound_the_program_honours(args, shown):
    with pytest.raises(ConfigError) as err:
        parse_args(args)
    assert shown in str(err.value) and "\n" not in str(err.value)


def test_the_bounds_table_names_real_keys_and_honourable_limits():
    config = TrainConfig.from_preset("smoke")
    for key, (limit, why) in train_config.UPPER_BOUNDS.items():
        obj = config
        for part in key.split("."):
            obj = getattr(obj, part)  # an AttributeError: a key of the table that the configuration lacks
        assert why and (isinstance(limit, int | float) or isinstance(getattr(config, limit), int))
    assert train_config.UPPER_BOUNDS["stall_timeout_s"][0] <= threading.TIMEOUT_MAX  # the watchdog's Condition.wait
    assert train_config.UPPER_BOUNDS["total_env_steps"][0] + 2**20 == 2**31  # int32 counters, with a chunk of headroom
    # The update count from the env steps that train (after the prefill): one update per env step here.
    top = TrainConfig.from_preset("smoke", updates_per_step=1.0, num_envs=8, total_steps=2**28, learning_starts=800)
    assert top.total_updates == top.total_env_steps - 800 < 2**31


def test_a_watchdog_with_a_huge_deadline_keeps_watching():
    fired: list[int] = []
    dog = Watchdog(exit_fn=lambda line, status: fired.append(status))
    with dog.deadline(1e30, lambda: "late", 5):
        time.sleep(0.2)
        assert dog._thread is not None and dog._thread.is_alive()  # an OverflowError would have ended it
    with dog.deadline(0.05, lambda: "stalled", 5):
        time.sleep(0.5)
    assert fired == [5]


# ------------------------------------------------------------------------------------------- 5. start-up failures
def test_a_failed_tensorboard_start_leaves_no_fake_run(tmp_path, capfd):
    run_dir = tmp_path / "r"
    run_dir.mkdir()
    (run_dir / "tensorboard").write_text("a user's file")  # TensorBoard cannot make its folder
    capfd.readouterr()
    line = one_line(capfd, main([*ARGS, "logger=tensorboard", f"run_dir={run_dir}"]), 2)
    assert "cannot be used: Not a directory" in line
    assert sorted(p.name for p in run_dir.iterdir()) == ["tensorboard"]  # no config.yaml, layout.json, metrics
    (run_dir / "tensorboard").unlink()
    assert rundir.run_parts(run_dir) == []  # the same command may start again


def test_a_damaged_checkpoint_is_reported_in_the_runs_own_lines_only(finished, tmp_path, capfd, caplog):
    run_dir = copy(finished, tmp_path)
    shutil.rmtree(run_dir / "checkpoints" / "4")
    rng = np.random.default_rng(0)
    for path in [p for p in (run_dir / "checkpoints" / "5").rglob("*") if p.is_file()]:
        path.write_bytes(rng.bytes(65536))
    capfd.readouterr()
    assert main([f"resume={run_dir}"]) == 2
    lines = err_lines(capfd)
    assert len(lines) == 2, lines  # no orbax log lines, no thread tracebacks
    assert [r.getMessage()[:60] for r in caplog.records if r.levelno >= logging.WARNING] == []  # pytest's capture
    assert lines[0].startswith("warning: checkpoint 5 in ") and "moved to" in lines[0]
    assert lines[1].startswith(f"error: resume='{run_dir}': no checkpoint in ")


# ------------------------------------------------------------------------------------------- 7. play
@pytest.mark.parametrize(
    ("args", "shown"),
    [
        (["width=200000", "height=200000"], "width='200000' is not allowed; allowed: a whole number in 1..4096"),
        (["steps=99999999999999999999"], "steps='99999999999999999999' is not allowed"),
        (["steps=1000000000"], "steps=1000000000 is not allowed; allowed: 1..100 (the run's episode length)"),
        (["episodes=17"], "episodes=17 is not allowed; allowed: 1..16"),
        (["width=4096", "height=4096"], "needs 5.0 GiB; allowed: <= 4 GiB of frames"),
        (["out=/proc/x"], "out='/proc/x' cannot be written: "),
    ],
)
def test_play_refuses_bad_arguments_in_one_line_before_loading(finished, capfd, args, shown):
    from mnse_jax.play import main as play

    capfd.readouterr()
    assert shown in one_line(capfd, play([str(finished), *args]), 2)
    assert not (finished / "play").exists()


def test_play_under_a_file_or_on_a_failing_disk_is_one_line_and_removes_its_files(
    finished, tmp_path, capfd, monkeypatch
):
    import mnse_jax.play as play_module

    (tmp_path / "file").write_text("")
    capfd.readouterr()
    line = one_line(capfd, play_module.main([str(finished), f"out={tmp_path / 'file' / 'x'}"]), 2)
    assert "cannot be written: Not a directory" in line
    out = tmp_path / "out"
    out.mkdir()
    (out / "kept.png").write_bytes(b"an earlier play")

    def full_disk(args: play_module.PlayArgs) -> None:
        (args.out / "seed0-deterministic.html").write_text("<html>cut sh")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(args.out / "seed0-deterministic.html"))

    monkeypatch.setattr(play_module, "play", full_disk)
    line = one_line(capfd, play_module.main([str(finished), f"out={out}"]), 4)
    assert line.startswith(f"error: writing out='{out}' failed: No space left on device")
    assert sorted(p.name for p in out.iterdir()) == ["kept.png"]  # the cut page removed, the earlier file kept


# ------------------------------------------------------------------------------------------- 8. run_dir as typed
def test_run_dir_is_the_text_as_typed_or_one_line(tmp_path):
    assert parse_args(["run_dir=${oc.env:HOME}"]).run_dir == "${oc.env:HOME}"
    assert parse_args(["run_dir=~/runs/x"]).run_dir == os.path.expanduser("~/runs/x")
    assert parse_args(["run_dir=a b"]).run_dir == "a b"
    with pytest.raises(ConfigError, match=r"^run_dir='a\\nb' is invalid; allowed: a non-empty path without control"):
        parse_args(["run_dir=a\nb"])
    with pytest.raises(ConfigError, match=r"has a component of 300 bytes; allowed: <= 255 bytes"):
        parse_args([f"run_dir={tmp_path / ('a' * 300)}"])
