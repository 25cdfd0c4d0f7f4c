"""The second round of failure modes (docs/failures.md): each ends in one line with its exit status and leaves every
file of the run directory as it was (bytes and mtimes; `run.lock`, which every attempt locks, by its bytes).

One finished pointmass run (`finished`, module-scoped) is copied for each case; most cases are refused before
anything compiles.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from run_files import copy, snapshot

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.config.cli import parse_args
from mnse_jax.runner.diverged import run_names
from mnse_jax.runner.loop import run
from mnse_jax.train import main

TINY = dict(
    env="pointmass", algo="sac", num_envs=8, hidden=(32, 32), total_steps=2_400, buffer_size=2_400,
    learning_starts=400, log_every=400, eval_every=800, checkpoint_every=800, progress=False,
)  # fmt: skip
ARGS = ["preset=smoke", "hidden=[32,32]"] + [f"{k}={v}" for k, v in TINY.items() if k != "hidden"]


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished run: checkpoints 4 and 5, config.yaml, layout.json, metrics.jsonl, the figure."""
    run_dir = tmp_path_factory.mktemp("finished") / "run"
    run(TrainConfig.from_preset("smoke", **TINY), run_dir=run_dir)
    return run_dir


def refused(capfd: pytest.CaptureFixture[str], argv: list[str], status: int = 2) -> str:
    """Run the command line; assert its exit status and exactly one line on stderr (no traceback, no warning)."""
    capfd.readouterr()
    assert main(argv) == status
    lines = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert lines[0].startswith("error: "), lines
    return lines[0]


# ------------------------------------------------------------------------------------------- a new run
@pytest.mark.parametrize(
    "parts", [("checkpoints",), ("config.yaml",), ("layout.json",), ("checkpoints", "layout.json")]
)
def test_a_new_run_never_writes_into_a_directory_with_any_part_of_a_run(finished, tmp_path, capfd, parts):
    run_dir = copy(finished, tmp_path)
    for path in run_dir.iterdir():
        if path.name not in parts:
            shutil.rmtree(path) if path.is_dir() else path.unlink()
    before = snapshot(run_dir)
    line = refused(capfd, [*ARGS, "algo=mnse", f"run_dir={run_dir}"])
    assert f"run_dir='{run_dir}' already holds a run (" in line and f"resume='{run_dir}'" in line
    assert all(part in line for part in parts)
    assert snapshot(run_dir) == before


def test_a_failed_start_leaves_nothing_behind(tmp_path, capfd):
    """devices=2 on a one-device machine fails after the directory, its lock and checkpoints/ were created."""
    run_dir = tmp_path / "new"
    line = refused(capfd, [*ARGS, "devices=2", f"run_dir={run_dir}"])
    assert "devices=2 is more than" in line
    assert not run_dir.exists()


def test_a_lock_on_a_removed_file_is_seen():
    """What makes removing a failed start's lock file safe: a holder can tell that its file is gone."""
    import os
    import tempfile

    from mnse_jax.runner.lock import RunLock

    with tempfile.TemporaryDirectory() as d:
        lock = RunLock(d)
        lock.acquire()
        assert not lock._unlinked()
        os.unlink(lock.path)
        assert lock._unlinked()
        lock.release()


def test_a_failed_start_in_an_existing_empty_directory_keeps_the_directory(tmp_path, capfd):
    refused(capfd, [*ARGS, "devices=2", f"run_dir={tmp_path}"])
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------------------- command line
def test_boolean_words_reach_string_keys_as_typed():
    assert parse_args(["distributed=off"]).distributed == "off"
    assert parse_args(["compile_cache=off"]).compile_cache == "off"
    assert parse_args(["run_dir=no", "compile_cache=null"]).run_dir == "no"
    assert parse_args(["run_dir=1e3"]).run_dir == "1e3"
    assert parse_args(["compile_cache=null"]).compile_cache is None
    assert parse_args(["progress=off"]).progress is False and parse_args(["progress=yes"]).progress is True
    with pytest.raises(ConfigError, match=r"^actuator='off' is not allowed; allowed: default, none"):
        parse_args(["actuator=off"])


@pytest.mark.parametrize(
    ("arg", "shown"),
    [
        ("updates_per_step=nan", "updates_per_step=nan is not a finite float32 number"),
        ("updates_per_step=inf", "updates_per_step=inf is not a finite float32 number"),
        ("actor_lr=nan", "actor_lr=nan is not a finite"),
        ("reward_scale=inf", "reward_scale=inf is not a finite"),
        ("critic_lr=1e39", "critic_lr=1e+39 is not a finite"),
        ("sac.init_alpha=nan", "sac.init_alpha=nan is not a finite"),
        ("sac.target_entropy=-inf", "sac.target_entropy=-inf is not a finite"),
        ("eaps=[0.5,nan]", "eaps=[0.5, nan] is not a finite"),
        ("seed=99999999999999999999", "seed=100000000000000000000 is out of range; allowed: an integer <= 4294967295"),
        ("episode_length=9999999999", "episode_length=9999999999 is out of range; allowed: an integer <= 2147483647"),
        ("learning_starts=1.5", "learning_starts='1.5' is not a valid integer"),
        ("total_steps=1e20", "total_steps=100000000000000000000 is out of range; allowed: <= 2146435072 per seed"),
    ],
)
def test_non_finite_and_out_of_range_numbers_are_refused_before_anything_runs(tmp_path, capfd, arg, shown):
    line = refused(capfd, [*ARGS, arg, f"run_dir={tmp_path / 'r'}"])
    assert shown in line
    assert not (tmp_path / "r").exists()


def test_the_number_checks_cover_every_section():
    with pytest.raises(ConfigError, match=r"^mnse\.theta_lr=nan is not a finite"):
        parse_args(["algo=mnse", "mnse.theta_lr=nan"])
    with pytest.raises(ConfigError, match=r"^ppo\.epochs=10000000000 is out of range"):
        parse_args(["algo=ppo", "ppo.epochs=1e10"])
    with pytest.raises(ConfigError, match=r"^seed=4294967295 with seeds=2 is out of range"):
        parse_args(["seed=4294967295", "seeds=2"])


def test_every_integer_key_reads_a_whole_float():
    config = parse_args(["learning_starts=1e3", "total_steps=1e6", "buffer_size=2.5e5", "ppo.epochs=4.0", "algo=ppo"])
    assert (config.learning_starts, config.total_steps, config.buffer_size, config.ppo.epochs) == (
        1000,
        10**6,
        250_000,
        4,
    )


def test_a_run_that_cannot_fit_in_memory_is_refused_before_compiling(tmp_path, capfd):
    line = refused(capfd, ["env=pointmass", "algo=sac", "seeds=200000", f"run_dir={tmp_path / 'r'}"])
    assert line.startswith("error: the run needs at least ") and "allowed: fewer seeds" in line
    assert not (tmp_path / "r").exists()


# ------------------------------------------------------------------------------------------- resume
@pytest.mark.parametrize(
    ("edit", "named"),
    [
        ({"eap: 1.0": "eap: 0.4", "actuator: default": "actuator: saturation"}, "actuator 'default' -> 'saturation', "
         "eap 1.0 -> 0.4"),
        ({"seeds: 1": "seeds: 2"}, "seeds 1 -> 2"),
        ({"log_every: 400": "log_every: 800"}, "log_every 400 -> 800"),
    ],
)  # fmt: skip
def test_resume_refuses_an_edited_config_yaml(finished, tmp_path, capfd, edit, named):
    run_dir = copy(finished, tmp_path)
    text = (run_dir / "config.yaml").read_text()
    for old, new in edit.items():
        assert f"\n{old}\n" in text
        text = text.replace(f"\n{old}\n", f"\n{new}\n")
    (run_dir / "config.yaml").write_text(text)
    before = snapshot(run_dir)
    line = refused(capfd, [f"resume={run_dir}", "total_steps=3200"])
    assert "config.yaml differs from the configuration its checkpoints were trained with in " + named in line
    allowed = "only checkpoint_every, compile_cache, connect_timeout_s, devices, distributed, eval_every, "
    allowed += "parallel_compile"
    assert allowed in line
    assert snapshot(run_dir) == before


@pytest.mark.parametrize("content", [b"\x00\x01::: [\n", b"env: [unclosed\n", b"- a list\n"])
def test_a_garbage_config_yaml_is_one_line_on_resume(finished, tmp_path, capfd, content):
    run_dir = copy(finished, tmp_path)
    (run_dir / "config.yaml").write_bytes(content)
    before = snapshot(run_dir)
    line = refused(capfd, [f"resume={run_dir}"])
    assert f"resume='{run_dir}': its config.yaml " in line
    assert snapshot(run_dir) == before


def test_a_corrupt_middle_line_of_metrics_is_one_line_on_resume(finished, tmp_path, capfd):
    run_dir = copy(finished, tmp_path)
    lines = (run_dir / "metrics.jsonl").read_text().splitlines(keepends=True)
    lines[1] = "{garbage\n"
    (run_dir / "metrics.jsonl").write_text("".join(lines))
    before = snapshot(run_dir)
    line = refused(capfd, [f"resume={run_dir}", "total_steps=3200"])
    assert "metrics.jsonl:2: corrupt JSON line" in line and "repair or delete that line" in line
    assert snapshot(run_dir) == before


def test_a_second_damage_to_the_same_step_goes_to_a_fresh_name(finished, tmp_path, capfd):
    """Checkpoint 5 damaged, resumed (rewritten), damaged again: both copies are kept, both resumes finish, and the
    warning names no library internals."""
    run_dir = copy(finished, tmp_path)
    for aside in ("5", "5.1"):
        metadata = next((run_dir / "checkpoints" / "5").rglob("_METADATA"))
        metadata.write_bytes(metadata.read_bytes()[:20])
        capfd.readouterr()
        assert main([f"resume={run_dir}"]) == 0
        err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
        assert len(err) == 1 and err[0].startswith("warning: checkpoint 5 in "), err
        assert err[0].endswith(f"moved to {run_dir}/checkpoints.damaged/{aside}")
        assert " at 0x" not in err[0] and "bound method" not in err[0]
    assert sorted(p.name for p in (run_dir / "checkpoints.damaged").iterdir()) == ["5", "5.1"]


def test_a_missing_array_folder_falls_back_without_orbax_noise(finished, tmp_path, capfd):
    run_dir = copy(finished, tmp_path)
    shutil.rmtree(run_dir / "checkpoints" / "5" / "default")
    capfd.readouterr()
    assert main([f"resume={run_dir}"]) == 0
    err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "checkpoint 5 " in err[0] and "metadata is missing or incomplete" in err[0], err
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == ["4", "5"]  # 4 restored, 5 written again


def test_a_late_refusal_on_resume_is_one_line_and_changes_nothing(finished, tmp_path, capfd):
    """devices=2 fails after the checkpoint manager is open: it is closed (no orbax thread traceback)."""
    run_dir = copy(finished, tmp_path)
    before = snapshot(run_dir)
    refused(capfd, [f"resume={run_dir}", "devices=2"])
    assert snapshot(run_dir) == before


# ------------------------------------------------------------------------------------------- divergence, plots
def test_the_divergence_error_names_the_seeds(tmp_path, capfd):
    line = refused(capfd, [*ARGS, "seed=5", "seeds=2", "sac.init_alpha=1e38", f"run_dir={tmp_path}"], status=3)
    assert line.startswith("error: diverged: seeds 5, 6 (first: seed 5): ")
    assert run_names({"run_seed": [0, 1, 0, 1], "run_eap": [0.4, 0.4, 1.0, 1.0]}, 4)[2] == "0 (eap 1)"


def test_plot_results_on_a_missing_or_empty_folder_is_one_line(tmp_path, capfd):
    from experiments.plot_results import cli

    assert cli([str(tmp_path / "missing")]) == 2
    assert cli([str(tmp_path)]) == 2
    lines = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 2 and all(line.startswith("error: ") for line in lines), lines


# ------------------------------------------------------------------------------------------- extra output
def test_a_failed_write_echoes_nothing_besides_its_error(capfd):
    """What orbax's background tasks print after a failed save (exit 4) is muted; other unraisables still show."""
    import logging
    import sys
    import types
    import warnings

    from mnse_jax.runner.failures import mute_write_noise

    hook = sys.unraisablehook
    with warnings.catch_warnings():
        restore = mute_write_noise()
        try:
            sys.unraisablehook(types.SimpleNamespace(exc_value=RuntimeError("Event loop is closed")))
            logging.getLogger("asyncio").error("Task exception was never retrieved")
            logging.getLogger("absl").error("_SignalingThread.run() raised an exception")
            warnings.warn("coroutine 'write' was never awaited", RuntimeWarning, stacklevel=1)
            assert capfd.readouterr().err == ""
        finally:
            restore()
    assert sys.unraisablehook is hook


def test_the_bootstrap_statistics_raise_no_warning():
    import warnings

    import numpy as np

    from mnse_jax.analysis import stats

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        stats.aggregates({"a": np.linspace(0.0, 1.0, 5)})
        stats.improvement(np.linspace(0.0, 1.0, 5), np.linspace(0.5, 1.5, 5))
