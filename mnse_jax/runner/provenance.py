"""How and where a result file was made: one record with the same keys for every script that writes results.

    from mnse_jax.runner.provenance import provenance
    summary = {"provenance": provenance(), ...}

Keys: `command` (the command line), `date` (UTC, ISO 8601), `device` (JAX's default device: kind and platform),
`versions` (python and the packages a result depends on; None where one is not installed), `commit` and `dirty`
(the checkout of this package; None outside a git checkout), `xla_flags` (the `XLA_FLAGS` environment variable).
"""

from __future__ import annotations

import os
import platform
import shlex
import subprocess
import sys
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]  # the checkout that holds this package
# Key in `versions` -> distribution name.
PACKAGES = {
    "jax": "jax",
    "jaxlib": "jaxlib",
    "brax": "brax",
    "mujoco": "mujoco",
    "mujoco_mjx": "mujoco-mjx",
    "flax": "flax",
    "optax": "optax",
    "orbax_checkpoint": "orbax-checkpoint",
}
# A copy of the tree without its git metadata (e.g. on a device host) can name its commit here.
COMMIT_ENV = "MNSE_COMMIT"


def versions() -> dict[str, str | None]:
    """Python's version and each package's installed version (None where it is not installed)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for key, dist in PACKAGES.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = None
    return out


def git_state(root: Path = ROOT) -> dict[str, Any]:
    """{"commit": HEAD, "dirty": whether the working tree differs from it} of the checkout at `root`.

    Both are None where `root` is not in a git checkout (or git is not installed).
    """

    def git(*cmd: str) -> str:
        return subprocess.run(
            ["git", "-C", str(root), *cmd], capture_output=True, text=True, check=True, timeout=30
        ).stdout

    try:
        commit = git("rev-parse", "HEAD").strip()
        dirty = bool(git("status", "--porcelain").strip())
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": dirty}


def device() -> dict[str, str]:
    """JAX's default device: its kind (e.g. "NVIDIA H100 80GB HBM3", "cpu") and platform ("gpu", "cpu")."""
    import jax

    first = jax.devices()[0]
    return {"kind": str(first.device_kind), "platform": str(first.platform)}


def provenance(argv: list[str] | None = None) -> dict[str, Any]:
    """The record of how and where a result is being made (keys in the module docstring).

    `argv` is the full command (e.g. `["python", "-m", "benchmarks.throughput", "--quick"]`) where a script's
    `main(argv)` is called from Python; by default the command line this process was started with.
    """
    command = sys.orig_argv if argv is None else argv
    git = git_state(ROOT)
    named = os.environ.get(COMMIT_ENV)
    if named and named != git["commit"]:  # the dirty flag of another commit's checkout says nothing
        git = {"commit": named, "dirty": None}
    return {
        "command": shlex.join(command),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "device": device(),
        "versions": versions(),
        "commit": git["commit"],
        "dirty": git["dirty"],
        "xla_flags": os.environ.get("XLA_FLAGS"),
    }
