"""The host loop and the command line: run directory, resume equality, bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.runner.loop import run
from mnse_jax.runner.metrics import read_metrics
from mnse_jax.training.programs import commit as run_commit

TIMING_KEYS = {"env_steps_per_s", "time_s"}
TINY = dict(
    algo="sac",
    env="pointmass",
    num_envs=8,
    hidden=(32, 32),
    total_steps=2_400,
    learning_starts=400,
    log_every=400,
    eval_every=800,
    checkpoint_every=800,
    progress=False,
)


def tiny(**kw) -> TrainConfig:
    return TrainConfig.from_preset("smoke", **{**TINY, **kw})


def strip_timing(records: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in records]


def test_resume_equals_uninterrupted_run(tmp_path):
    config = tiny(seeds=2)
    full = run(config, run_dir=tmp_path / "full")
    first = run(config, run_dir=tmp_path / "split", max_chunks=2)
    assert first.chunks_done == 2 and not first.interrupted
    resumed = run(config.replace(resume=str(tmp_path / "split")))
    assert resumed.chunks_done == config.num_chunks == full.chunks_done
    for a, b in zip(jax.tree.leaves(full.state), jax.tree.leaves(resumed.state), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert strip_timing(read_metrics(tmp_path / "full" / "metrics.jsonl")) == strip_timing(
        read_metrics(tmp_path / "split" / "metrics.jsonl")
    )


def test_parallel_compile_gives_the_same_run_and_resumes(tmp_path):
    """Executables compiled ahead in threads train bit for bit like the lazily jitted ones, also after a resume."""
    from mnse_jax.training.programs import parallel_compile_on

    config = tiny(seeds=2)
    assert not parallel_compile_on(config)  # null: off on the CPU backend
    assert parallel_compile_on(config.replace(parallel_compile=True))
    plain = run(config.replace(parallel_compile=False), run_dir=tmp_path / "plain")
    first = run(config.replace(parallel_compile=True), run_dir=tmp_path / "ahead", max_chunks=2)
    assert first.chunks_done == 2
    resumed = run(config.replace(parallel_compile=True, resume=str(tmp_path / "ahead")))
    assert resumed.chunks_done == config.num_chunks
    for a, b in zip(jax.tree.leaves(plain.state), jax.tree.leaves(resumed.state), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert strip_timing(read_metrics(tmp_path / "plain" / "metrics.jsonl")) == strip_timing(
        read_metrics(tmp_path / "ahead" / "metrics.jsonl")
    )


def test_compile_ahead_returns_executables_of_each_program():
    from mnse_jax.training import make_trainer
    from mnse_jax.training.programs import compile_ahead, compile_trainer, seed_keys

    config = tiny(seeds=2)
    fns = compile_ahead(compile_trainer(make_trainer(config)), seed_keys(config), threads=2)
    assert all(isinstance(f, jax.stages.Compiled) for f in (fns.init, fns.prefill, fns.chunk, fns.evaluate))
    state = fns.prefill(run_commit(fns.init(seed_keys(config))))
    state, metrics = fns.chunk(state)
    assert np.asarray(metrics["env_steps"]).shape == (2,)
    assert np.isfinite(np.asarray(fns.evaluate(state)["eval/episode_return"])).all()
    resumed = compile_ahead(compile_trainer(make_trainer(config)), seed_keys(config), skip=("init", "prefill"))
    assert not isinstance(resumed.init, jax.stages.Compiled) and not isinstance(resumed.prefill, jax.stages.Compiled)
    assert isinstance(resumed.chunk, jax.stages.Compiled) and isinstance(resumed.evaluate, jax.stages.Compiled)
    state, _ = resumed.chunk(state)  # the skipped programs still give the avals the others were compiled for


def test_resume_can_extend_a_run_and_keeps_its_buffer(tmp_path):
    config = tiny(total_steps=1_600)
    run(config, run_dir=tmp_path / "r")
    longer = run(config.replace(resume=str(tmp_path / "r"), total_steps=2_400))
    assert longer.chunks_done == tiny(total_steps=2_400).num_chunks
    assert longer.state.buffer.data.obs.shape[1] == config.buffer_capacity  # (seeds, capacity, obs): the saved one
    records = read_metrics(tmp_path / "r" / "metrics.jsonl")
    assert [r["chunk"] for r in records] == list(range(1, longer.chunks_done + 1))


def test_run_directory_contents(tmp_path):
    result = run(tiny(), run_dir=tmp_path / "r")
    names = {p.name for p in result.run_dir.iterdir()}
    assert {"config.yaml", "metrics.jsonl", "learning_curve.png", "checkpoints"} <= names
    records = read_metrics(result.run_dir / "metrics.jsonl")
    assert [r["chunk"] for r in records] == list(range(1, tiny().num_chunks + 1))
    assert all(r["env_steps_per_s"] > 0 for r in records)
    assert sum("eval/episode_return" in r for r in records) == 3  # every 2 chunks and at the end
    assert (result.run_dir / "learning_curve.png").stat().st_size > 1000


def cli(*args: str, cwd) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run(
        [sys.executable, "-m", "mnse_jax.train", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=600,
    )


def test_cli_trains_end_to_end(tmp_path):
    out = tmp_path / "cli"
    proc = cli(
        "preset=smoke",
        "total_steps=1600",
        "learning_starts=400",
        "log_every=400",
        "num_envs=8",
        "hidden=[32,32]",
        f"run_dir={out}",
        "progress=false",
        "seeds=2",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "final eval return" in proc.stdout
    last = read_metrics(out / "metrics.jsonl")[-1]
    assert len(last["eval/episode_return"]) == 2
    config = (out / "config.yaml").read_text()
    assert "seeds: 2" in config and "hidden:" in config


@pytest.mark.parametrize(
    ("arg", "message"),
    [
        ("env=nope", "env='nope' is not allowed"),
        ("eap=0", "eap=0.0 is out of range"),
        ("eap=1.5", "eap=1.5 is out of range"),
        ("total_steps=-10", "total_steps=-10 is out of range"),
        ("num_envs=abc", "num_envs='abc' is not a valid integer"),
        ("bogus=1", "unknown key 'bogus'"),
        ("algo=ppo2", "algo='ppo2' is not allowed"),
        ("actuator=weird", "actuator='weird' is not allowed"),
        ("notakeyvalue", "is not of the form key=value"),
    ],
)
def test_cli_rejects_bad_input_in_one_line(tmp_path, arg, message):
    proc = cli(arg, cwd=tmp_path)
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_cli_help_lists_every_key(tmp_path):
    proc = cli("--help", cwd=tmp_path)
    assert proc.returncode == 0
    from mnse_jax.config import SECTIONS, section_fields

    keys = [f for f in TrainConfig.__dataclass_fields__ if f not in SECTIONS]
    keys += [f"{s}.{f}" for s in SECTIONS for f in section_fields(s)]
    for key in keys:
        assert f"  {key}=" in proc.stdout, key


def test_resume_of_missing_directory_is_one_line_error(tmp_path):
    proc = cli(f"resume={tmp_path / 'nothing'}", cwd=tmp_path)
    assert proc.returncode == 2 and "has no config.yaml" in proc.stderr and "Traceback" not in proc.stderr


def test_existing_run_dir_is_not_overwritten(tmp_path):
    config = tiny(total_steps=800)
    run(config, run_dir=tmp_path / "r")
    with pytest.raises(ConfigError, match="already holds a run"):
        run(config, run_dir=tmp_path / "r")


def test_resume_rejects_keys_that_would_change_the_run(tmp_path):
    proc = cli(f"resume={tmp_path}", "eap=0.5", cwd=tmp_path)
    assert proc.returncode == 2 and "eap=0.5 cannot change it" in proc.stderr and "Traceback" not in proc.stderr


def test_metrics_lines_are_json(tmp_path):
    result = run(tiny(total_steps=800), run_dir=tmp_path / "m")
    for line in (result.run_dir / "metrics.jsonl").read_text().splitlines():
        json.loads(line)


def test_cli_rejects_a_run_that_would_never_train(tmp_path):
    proc = cli("preset=paper", "total_steps=50000", cwd=tmp_path)  # the paper preset starts learning at 1e5
    assert proc.returncode == 2 and "learning_starts=100000 leaves no training" in proc.stderr


def test_cli_resume_starts_from_the_saved_configuration(tmp_path):
    """`resume=DIR` alone finishes the saved run; a resumable key given with it is checked against the saved
    values (a short smoke run extended to 1600 steps is valid, though the default learning_starts is 10000)."""
    from mnse_jax.config.cli import parse_args
    from mnse_jax.config.files import save_config

    saved = tiny(total_steps=800)
    save_config(saved, tmp_path / "config.yaml")
    same = parse_args([f"resume={tmp_path}"])
    assert same.replace(resume=None) == saved
    longer = parse_args([f"resume={tmp_path}", "total_steps=1600", "progress=false"])
    assert (longer.total_steps, longer.learning_starts, longer.hidden) == (1600, saved.learning_starts, saved.hidden)


def test_sweep_values_come_from_the_registry():
    """Each swept agent leaf gets its value per run, coefficient-major; algorithms without the sweep get none."""
    config = tiny(algo="noveld", seeds=2, **{"noveld.coefs": (0.01, 0.5)})
    assert config.sweep_leaf == "bonus_coef" and config.run_sweep_values == (0.01, 0.01, 0.5, 0.5)
    assert config.run_seeds == (0, 1, 0, 1)
    assert tiny(algo="noveld", seeds=2).run_sweep_values is None
    assert tiny(algo="sac").run_sweep_values is None
