"""The experiment scripts keep working: tiny CPU runs of the comparison script, and the Brax shim."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
sys.path.insert(0, str(EXPERIMENTS))

import brax_shim  # noqa: E402


def test_compare_algos_writes_summary_per_algorithm(tmp_path):
    tiny = ["preset=smoke", "learning_starts=400", "log_every=400", "num_envs=8", "hidden=[32,32]"]
    proc = subprocess.run(
        [
            sys.executable,
            str(EXPERIMENTS / "compare_algos.py"),
            "--out",
            str(tmp_path),
            "--env",
            "pointmass",
            "--algos",
            "sac",
            "--seeds",
            "2",
            "--steps",
            "1200",
            *tiny,
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert {"command", "date", "device", "versions"} <= summary.keys()
    sac = summary["runs"]["sac"]
    assert len(sac["final_eval_return"]) == 2 and sac["final_eval_return_summary"]["n"] == 2
    assert sac["env_steps_per_seed"] >= 1200 and (tmp_path / "sac" / "metrics.jsonl").exists()


def test_brax_shim_replicates_over_devices():
    value = {"w": jnp.arange(6.0).reshape(2, 3), "step": jnp.asarray(3)}
    replicated = brax_shim._device_put_replicated(value, jax.devices())
    n = len(jax.devices())
    assert replicated["w"].shape == (n, 2, 3) and replicated["step"].shape == (n,)
    np.testing.assert_array_equal(replicated["w"][0], value["w"])


def test_brax_shim_install_is_idempotent():
    brax_shim.install()
    assert hasattr(jax, "device_put_replicated")
    assert brax_shim.install() is False  # present now: nothing to patch a second time
