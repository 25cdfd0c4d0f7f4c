"""mnse_jax.runner.provenance: the same keys in every result file; the commit and dirty flag of the checkout, None
outside one; the command as typed or as given."""

from __future__ import annotations

import shlex
import shutil
import subprocess
import sys
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import jax
import pytest

from mnse_jax.runner import provenance as prov_lib
from mnse_jax.runner.provenance import git_state, provenance

ROOT = Path(__file__).resolve().parents[1]
KEYS = {"command", "date", "device", "versions", "commit", "dirty", "xla_flags"}
needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, check=True).stdout.strip()


def test_keys_versions_device_and_xla_flags(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=1")
    monkeypatch.delenv(prov_lib.COMMIT_ENV, raising=False)
    record = provenance(["python", "-m", "benchmarks.update_cost", "--out", "a b"])
    assert record.keys() == KEYS
    assert record["command"] == "python -m benchmarks.update_cost --out 'a b'"  # quoted: pastes back into a shell
    assert record["xla_flags"] == "--xla_force_host_platform_device_count=1"
    names = {"python", "jax", "jaxlib", "brax", "mujoco", "mujoco_mjx", "flax", "optax", "orbax_checkpoint"}
    assert record["versions"].keys() == names
    assert record["versions"]["orbax_checkpoint"] == metadata.version("orbax-checkpoint")
    assert record["versions"]["jax"] == jax.__version__ == metadata.version("jax")
    assert record["versions"]["mujoco_mjx"] == metadata.version("mujoco-mjx")
    assert record["versions"]["python"] == ".".join(map(str, sys.version_info[:3]))
    first = jax.devices()[0]
    assert record["device"] == {"kind": first.device_kind, "platform": first.platform}
    date = datetime.fromisoformat(record["date"])
    assert date.tzinfo is not None and date.utcoffset().total_seconds() == 0
    assert abs((datetime.now(UTC) - date).total_seconds()) < 60
    monkeypatch.delenv("XLA_FLAGS")
    assert provenance()["xla_flags"] is None


def test_default_command_is_the_process_command_line():
    assert provenance()["command"] == shlex.join(sys.orig_argv)


@needs_git
def test_commit_is_the_checkouts_head():
    if not (ROOT / ".git").exists():
        pytest.skip("the package is not in a git checkout here")
    record = provenance()
    assert record["commit"] == git(ROOT, "rev-parse", "HEAD")
    assert record["dirty"] is bool(git(ROOT, "status", "--porcelain"))


@needs_git
def test_dirty_flag_flips_in_a_scratch_repository(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    git(repo, "init", "-q")
    (repo / "a.txt").write_text("one\n")
    git(repo, "add", "a.txt")
    git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    head = git(repo, "rev-parse", "HEAD")
    assert git_state(repo) == {"commit": head, "dirty": False}
    (repo / "a.txt").write_text("two\n")  # a tracked change
    assert git_state(repo) == {"commit": head, "dirty": True}
    git(repo, "checkout", "-q", "a.txt")
    assert git_state(repo)["dirty"] is False
    (repo / "new.txt").write_text("x\n")  # an untracked file counts as a difference too
    assert git_state(repo)["dirty"] is True


def test_outside_a_git_checkout_commit_and_dirty_are_none(tmp_path, monkeypatch):
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path))  # git must not find a repository above tmp_path
    monkeypatch.delenv(prov_lib.COMMIT_ENV, raising=False)
    assert git_state(tmp_path) == {"commit": None, "dirty": None}
    monkeypatch.setattr(prov_lib, "ROOT", tmp_path)
    record = provenance()
    assert record.keys() == KEYS and record["commit"] is None and record["dirty"] is None
    monkeypatch.setenv("PATH", str(tmp_path))  # no git at all
    assert git_state(ROOT) == {"commit": None, "dirty": None}


def test_a_named_commit_wins_over_the_checkout(tmp_path, monkeypatch):
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path))
    monkeypatch.setattr(prov_lib, "ROOT", tmp_path)
    monkeypatch.setenv(prov_lib.COMMIT_ENV, "0123abc")
    record = provenance()
    assert record["commit"] == "0123abc" and record["dirty"] is None
