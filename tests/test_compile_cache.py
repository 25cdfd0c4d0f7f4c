"""The persistent XLA compilation cache of `compile_cache=`: written by the CLI, off with null, bad paths, resume.

The test process itself already has a cache directory (conftest.py), so the CLI runs in subprocesses whose
environment has no JAX_COMPILATION_CACHE_DIR, as a user's shell would.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import jax
import pytest

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.config.cli import parse_args
from mnse_jax.config.files import load_saved_config, save_config
from mnse_jax.runner.loop import enable_compile_cache
from mnse_jax.runner.resume import resumed_config

TINY = (
    "preset=smoke",
    "env=pointmass",
    "num_envs=8",
    "hidden=[32,32]",
    "total_steps=1200",
    "learning_starts=400",
    "log_every=400",
    "progress=false",
)


def clean_env(home: Path) -> dict[str, str]:
    """The test's environment without JAX cache settings, a fresh HOME, and every compile worth caching."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    home.mkdir(parents=True, exist_ok=True)
    env.update(HOME=str(home), PYTHONUNBUFFERED="1", JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0")
    return env


def train(*args: str, tmp_path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mnse_jax.train", *TINY, *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=clean_env(tmp_path / "home"),
        timeout=600,
    )


def files(directory: Path) -> list[Path]:
    return [p for p in directory.rglob("*") if p.is_file()] if directory.exists() else []


def test_cli_writes_the_cache_and_null_writes_none(tmp_path):
    cache = tmp_path / "cache"
    proc = train(f"compile_cache={cache}", f"run_dir={tmp_path / 'run'}", tmp_path=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert any(p.name.endswith("-cache") for p in files(cache)), files(cache)
    assert f"compile_cache: {cache}" in (tmp_path / "run" / "config.yaml").read_text()

    proc = train("compile_cache=null", f"run_dir={tmp_path / 'off'}", tmp_path=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert not (tmp_path / "home" / ".cache" / "mnse_jax").exists()  # the default directory was not used
    entries = [p for p in files(tmp_path) if p.name.endswith("-cache")]
    assert entries and all(cache in p.parents for p in entries)  # ... nor any other: all entries are the first run's
    assert "compile_cache: null" in (tmp_path / "off" / "config.yaml").read_text()


def test_cli_rejects_a_cache_path_under_a_file_in_one_line(tmp_path):
    (tmp_path / "file").write_text("")
    proc = train(f"compile_cache={tmp_path / 'file' / 'xla'}", f"run_dir={tmp_path / 'run'}", tmp_path=tmp_path)
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and f"compile_cache='{tmp_path / 'file' / 'xla'}'" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_enable_compile_cache_leaves_a_configured_directory_alone(tmp_path):
    configured = jax.config.jax_compilation_cache_dir
    assert configured  # conftest.py set it for every test
    assert enable_compile_cache(str(tmp_path / "other")) is False
    assert enable_compile_cache(None) is False
    assert jax.config.jax_compilation_cache_dir == configured and not (tmp_path / "other").exists()


def test_enable_compile_cache_expands_home_and_creates_the_directory(tmp_path, monkeypatch):
    configured = jax.config.jax_compilation_cache_dir
    monkeypatch.setenv("HOME", str(tmp_path))
    jax.config.update("jax_compilation_cache_dir", None)
    try:
        assert enable_compile_cache("~/a/b") is True
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "a" / "b") and (tmp_path / "a" / "b").is_dir()
        jax.config.update("jax_compilation_cache_dir", None)
        (tmp_path / "file").write_text("")
        with pytest.raises(ConfigError, match=r"^compile_cache='~/file/x' cannot be created"):
            enable_compile_cache("~/file/x")
        assert jax.config.jax_compilation_cache_dir is None
    finally:
        jax.config.update("jax_compilation_cache_dir", configured)


def test_compile_cache_may_change_on_resume_and_round_trips(tmp_path):
    saved = TrainConfig.from_preset("smoke", env="pointmass")
    save_config(saved, tmp_path / "config.yaml")
    assert load_saved_config(tmp_path) == saved
    given = parse_args([f"resume={tmp_path}", "compile_cache=null"])  # allowed together with resume
    assert resumed_config(saved, given, tmp_path).compile_cache is None
    with pytest.raises(ConfigError, match="cannot change it"):
        parse_args([f"resume={tmp_path}", "seed=3"])
    # A config.yaml written before the key existed loads with the default.
    old = [ln for ln in (tmp_path / "config.yaml").read_text().splitlines() if not ln.startswith("compile_cache:")]
    (tmp_path / "config.yaml").write_text("\n".join(old) + "\n")
    assert load_saved_config(tmp_path) == saved
    assert load_saved_config(tmp_path).compile_cache == TrainConfig.compile_cache == "~/.cache/mnse_jax/xla"
