"""How a run ends when it cannot go on (docs/failures.md): divergence, damaged checkpoints, file-system errors,
SIGTERM, and the small command-line fixes. Pointmass on the CPU; every run shares one compiled program shape
(`buffer_size` fixed, so `total_steps` does not change the state's shapes) and the test-wide XLA cache.
"""

from __future__ import annotations

import dataclasses
import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
import pytest

from mnse_jax.agents.registry import ALGO_NAMES
from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.config.cli import help_text, parse_args
from mnse_jax.envs.registry import ENV_NAMES
from mnse_jax.runner import diverged
from mnse_jax.runner.checkpoint import Checkpointer
from mnse_jax.runner.failures import Diverged
from mnse_jax.runner.loop import run
from mnse_jax.runner.metrics import read_metrics
from mnse_jax.train import main
from mnse_jax.training import guard, make_trainer
from mnse_jax.training.programs import seed_keys

TINY = dict(
    env="pointmass",
    algo="sac",
    num_envs=8,
    hidden=(32, 32),
    total_steps=2_400,
    buffer_size=2_400,
    learning_starts=400,
    log_every=400,
    eval_every=800,
    checkpoint_every=800,
    progress=False,
)
ARGS = ["preset=smoke", "hidden=[32,32]"] + [f"{k}={v}" for k, v in TINY.items() if k != "hidden"]


def tiny(**kw) -> TrainConfig:
    return TrainConfig.from_preset("smoke", **{**TINY, **kw})


def steps(run_dir: Path) -> list[int]:
    return sorted(int(p.name) for p in (run_dir / "checkpoints").iterdir() if p.name.isdigit())


def one_line(text: str) -> str:
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1, text
    return lines[0]


# ------------------------------------------------------------------------------------------- divergence
def test_divergence_through_a_config_value_exits_3_without_a_checkpoint(tmp_path, capsys):
    """sac.init_alpha=1e38 (the issue's reproduction): one line naming the quantity, seed, env step; exit 3."""
    assert main([*ARGS, "sac.init_alpha=1e38", f"run_dir={tmp_path / 'r'}"]) == 3
    line = one_line(capsys.readouterr().err)
    assert line.startswith("error: diverged: seed 0: ") and "env step 800" in line and "chunk 1" in line
    assert steps(tmp_path / "r") == []  # the diverged state was not saved
    (row,) = read_metrics(tmp_path / "r" / "metrics.jsonl")
    assert "critic_loss" in row["nonfinite"] and row["critic_loss"] == "nan"


def test_a_diverged_seed_stops_the_run_and_keeps_the_last_good_checkpoint(tmp_path):
    """NaN injected into seed 1's parameters from chunk 4 on: the run stops there, checkpoint 2 stays, seed 0's row
    is finite, seed 1's row names its quantities."""
    config = tiny(seeds=2)
    trainer = make_trainer(config)
    seed1 = jax.vmap(trainer.init)(seed_keys(config)).eval_key[1]
    after3 = config.env_steps_after(3)
    inner = trainer.train_chunk

    def poisoned(state):
        bad = jnp.all(state.eval_key == seed1) & (state.env_steps >= after3)
        nan = lambda x: jnp.where(bad, jnp.nan, x) if jnp.issubdtype(x.dtype, jnp.floating) else x
        return inner(state.replace(agent=jax.tree.map(nan, state.agent)))

    with pytest.raises(Diverged, match=r"^diverged: seed 1: .* in chunk 4 .*the last good checkpoint is chunk 2"):
        run(config, run_dir=tmp_path, trainer=dataclasses.replace(trainer, train_chunk=poisoned))
    assert steps(tmp_path) == [2]
    rows = read_metrics(tmp_path / "metrics.jsonl")
    assert [r["chunk"] for r in rows] == [1, 2, 3, 4] and all("nonfinite" not in r for r in rows[:3])
    good, bad = rows[3]["nonfinite"]
    assert good == [] and "params/policy" in bad and "critic_loss" in bad
    assert np.isfinite(rows[3]["critic_loss"][0]) and rows[3]["critic_loss"][1] == "nan"
    abstract = jax.eval_shape(jax.vmap(trainer.init), seed_keys(config))
    restored = Checkpointer(tmp_path / "checkpoints").restore(2, abstract)
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(restored.agent))


def test_mark_tells_no_finished_episode_from_not_finite():
    """Host side: a NaN return with 0 episodes is null; a NaN with episodes, or an inf loss, is a string + named."""
    record = {
        "chunk": 3, "env_steps": 9.0, "train/episodes": [0.0, 2.0], "train/episode_return": [np.nan, np.nan],
        "critic_loss": [1.0, np.inf], "nonfinite/critic_loss": [0.0, 1.0], "nonfinite/params/q": [0.0, 0.0],
    }  # fmt: skip
    assert diverged.mark(record, 2) == {1: ["critic_loss"]}
    assert record["train/episode_return"] == [None, "nan"] and record["critic_loss"] == [1.0, "inf"]
    assert record["nonfinite"] == [[], ["critic_loss"]] and not any(k.startswith("nonfinite/") for k in record)
    clean = {"chunk": 1, "train/episodes": 0.0, "train/episode_return": np.nan, "nonfinite/x": 0.0}
    assert diverged.mark(clean, 1) == {} and clean == {"chunk": 1, "train/episodes": 0.0, "train/episode_return": None}


def test_finite_report_flags_each_quantity():
    @dataclasses.dataclass
    class State:
        agent: dict = dataclasses.field(
            default_factory=lambda: {"q": {"w": jnp.array([1.0, jnp.inf])}, "policy": jnp.ones(2), "step": jnp.array(3)}
        )
        episode_return: jax.Array = dataclasses.field(default_factory=lambda: jnp.zeros(4))

    summary = {"loss": jnp.array(jnp.nan), "train/episode_return": jnp.array(jnp.nan), "train/episodes": jnp.array(0)}
    flags = {k: bool(v) for k, v in jax.jit(lambda s: guard.finite_report(s, State()))(summary).items()}
    assert flags == {
        "nonfinite/loss": True, "nonfinite/train/episode_return": False, "nonfinite/train/running_return": False,
        "nonfinite/params/q": True, "nonfinite/params/policy": False, "nonfinite/params/step": False,
    }  # fmt: skip


# ------------------------------------------------------------------------------------------- checkpoints
@pytest.mark.parametrize("damage", ["array", "metadata"])
def test_a_damaged_latest_checkpoint_falls_back_to_the_previous_one(tmp_path, capsys, damage):
    """A truncated array file / a truncated _METADATA of checkpoint 4: one warning line, resume from 2, finish."""
    config = tiny()
    run(config, run_dir=tmp_path, max_chunks=4)
    assert steps(tmp_path) == [2, 4]
    latest = tmp_path / "checkpoints" / "4"
    if damage == "array":
        target = max(
            (p for p in latest.rglob("*") if p.is_file() and "ocdbt" in str(p)), key=lambda p: p.stat().st_size
        )
    else:
        target = next(latest.rglob("_METADATA"))
    target.write_bytes(target.read_bytes()[: target.stat().st_size // 2])
    capsys.readouterr()
    result = run(config.replace(resume=str(tmp_path)))
    warning = one_line(capsys.readouterr().err)
    assert warning.startswith("warning: checkpoint 4 in ") and "does not restore" in warning
    assert result.chunks_done == config.num_chunks and not result.interrupted
    assert (tmp_path / "checkpoints.damaged" / "4").is_dir()  # kept for inspection, not deleted
    assert [r["chunk"] for r in read_metrics(tmp_path / "metrics.jsonl")] == list(range(1, config.num_chunks + 1))


# ------------------------------------------------------------------------------------------- file system
@pytest.mark.parametrize("where", ["file", "proc"])
def test_an_unusable_run_dir_is_one_line_and_exit_2(tmp_path, capsys, where):
    """A path under a regular file (ENOTDIR) and one under /proc (ENOENT), which root cannot create either."""
    (tmp_path / "a_file").write_text("")
    run_dir = tmp_path / "a_file" / "run" if where == "file" else Path("/proc/mnse_jax_no_such/run")
    assert main([*ARGS, f"run_dir={run_dir}"]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith(f"error: run_dir='{run_dir}' cannot be used: ")
    assert ("Not a directory" if where == "file" else "No such file or directory") in line


def test_a_full_disk_during_a_checkpoint_is_one_line_and_exit_4(tmp_path, capsys, monkeypatch):
    """Disk full simulated (tests run as root, so no permission trick works): orbax's save of checkpoint 4 leaves a
    partial tmp folder and raises ENOSPC wrapped as orbax does; checkpoint 2 must survive and the tmp go."""
    real_save = ocp.CheckpointManager.save

    def full(self, step, *args, **kwargs):
        if step < 4:
            return real_save(self, step, *args, **kwargs)
        partial = Path(self.directory) / f"{step}.orbax-checkpoint-tmp-1"
        partial.mkdir()
        (partial / "array").write_bytes(b"\0" * 10)
        cause = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(partial / "array"))
        raise ValueError("Error writing array") from cause

    monkeypatch.setattr(ocp.CheckpointManager, "save", full)
    assert main([*ARGS, f"run_dir={tmp_path}"]) == 4
    line = one_line(capsys.readouterr().err)
    assert "No space left on device" in line and str(tmp_path) in line and "checkpoint 2 is kept" in line
    assert steps(tmp_path) == [2] and not list((tmp_path / "checkpoints").glob("*tmp*"))
    monkeypatch.setattr(ocp.CheckpointManager, "save", real_save)
    assert main([f"resume={tmp_path}"]) == 0  # space again: resumes from checkpoint 2 and finishes


# ------------------------------------------------------------------------------------------- signals, CLI
def test_sigterm_checkpoints_and_exits_143(tmp_path):
    """SIGTERM to a child run: it finishes the chunk, checkpoints it, exits 143 and says where its return is from."""
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    args = [a for a in ARGS if not a.startswith("total_steps")] + ["total_steps=400000", f"run_dir={tmp_path}"]
    child = subprocess.Popen(
        [sys.executable, "-m", "mnse_jax.train", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=env,
    )  # fmt: skip
    metrics = tmp_path / "metrics.jsonl"
    deadline = time.monotonic() + 240
    while not (metrics.exists() and read_metrics(metrics)) and time.monotonic() < deadline and child.poll() is None:
        time.sleep(0.2)
    child.send_signal(signal.SIGTERM)
    out, err = child.communicate(timeout=240)
    assert child.returncode == 143, err
    assert "[SIGTERM]" in err
    rows = read_metrics(metrics)
    done, evaluated = rows[-1]["chunk"], [r["chunk"] for r in rows if "eval/episode_return" in r][-1]
    assert steps(tmp_path) == [done] and done < 500
    assert out.startswith(f"interrupted; continue with resume={tmp_path}") and f"from chunk {evaluated} " in out
    assert (f"stopped at chunk {done} of " in out) == (done != evaluated)


def test_small_command_line_items():
    assert parse_args(["total_steps=1e6"]).total_steps == 1_000_000
    assert parse_args(["total_steps=2.5e5"]).total_steps == 250_000
    with pytest.raises(ConfigError, match=r"total_steps=100000000000000000000 is out of range"):
        parse_args(["total_steps=1e20"])
    with pytest.raises(ConfigError, match=r"total_steps='1.5' is not a valid integer"):
        parse_args(["total_steps=1.5"])
    lines = help_text().splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("  compile_cache="))
    assert lines[head].strip() == "compile_cache=~/.cache/mnse_jax/xla" and lines[head + 1].startswith(" " * 34)
    text = " ".join(help_text().split())
    assert "mjx, generalized, positional, spring" in text
    assert f"environment (the Meta-World tasks need the metaworld extra): {', '.join(ENV_NAMES)} [string]" in text
    assert f"algorithm: {', '.join(ALGO_NAMES)} [string]" in text
