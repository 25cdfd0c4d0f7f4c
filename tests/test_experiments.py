"""The experiment and benchmark scripts keep working: tiny CPU runs of the comparison script, the compile
measurement and the update cost, and the Brax shim. Scripts run as `python -m experiments.x` / `benchmarks.x`
from the repository root."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks import brax_shim, update_cost
from experiments import exploration_check, plot_results
from mnse_jax.runner.provenance import PACKAGES

ROOT = Path(__file__).resolve().parents[1]  # where `python -m experiments.x` finds the packages

# The test session's persistent compilation cache (conftest.py), for the script's subprocess too.
COMPILE_CACHE = {
    "JAX_COMPILATION_CACHE_DIR": jax.config.jax_compilation_cache_dir or "",
    "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "1",
}


def test_compare_algos_runs_each_eap_into_runs_dir_with_curves(tmp_path):
    """One run of the script: two eap values, run directories under --runs-dir, curves per seed in the JSON."""
    tiny = ["preset=smoke", "learning_starts=400", "log_every=400", "eval_every=400", "num_envs=8", "hidden=[32,32]"]
    out, runs_dir, seeds = tmp_path / "out", tmp_path / "runs", 2
    xla_flags = "--xla_force_host_platform_device_count=1"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "experiments.compare_algos",
            "--out",
            str(out),
            "--runs-dir",
            str(runs_dir),
            "--env",
            "pointmass",
            "--algos",
            "sac",
            "--eap",
            "1.0,0.5",
            "--seeds",
            str(seeds),
            "--steps",
            "1200",
            *tiny,
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "XLA_FLAGS": xla_flags, **COMPILE_CACHE},
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary.keys() == {"provenance", "runs"}
    prov = summary["provenance"]
    assert prov.keys() == {"command", "date", "device", "versions", "commit", "dirty", "xla_flags"}
    assert prov["xla_flags"] == xla_flags and prov["versions"].keys() == {"python", *PACKAGES}
    assert "-m experiments.compare_algos --out" in prov["command"] and prov["device"]["platform"] == "cpu"
    assert list(summary["runs"]) == ["sac_eap1", "sac_eap0.5"]
    for name, eap in (("sac_eap1", 1.0), ("sac_eap0.5", 0.5)):
        run = summary["runs"][name]
        assert run["config"]["eap"] == eap and run["config"]["algo"] == "sac"
        assert len(run["final_eval_return"]) == seeds and run["final_eval_return_summary"]["n"] == seeds
        assert run["env_steps_per_seed"] >= 1200
        assert (runs_dir / name / "metrics.jsonl").exists() and not (out / name).exists()
        curves = run["curves"]
        keys = {"env_steps", "eval/episode_return", "eval/next_state_entropy", "eval/redundant_fraction"}
        assert curves.keys() == keys
        steps = curves["env_steps"]
        assert len(steps) >= 2 and all(a < b for a, b in itertools.pairwise(steps))
        assert steps[-1] == run["env_steps_per_seed"]
        for key in keys - {"env_steps"}:
            assert len(curves[key]) == len(steps), key
            assert all(len(per_seed) == seeds for per_seed in curves[key]), key
        assert curves["eval/episode_return"][-1] == pytest.approx(run["final_eval_return"])
        assert all(np.isfinite(v) for v in curves["eval/episode_return"][-1])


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


def test_compare_algos_rejects_a_repeated_eap(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "experiments.compare_algos", "--out", str(tmp_path), "--eap", "1,1.0"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert proc.returncode == 2 and "repeats a value" in proc.stderr
    assert not (tmp_path / "summary.json").exists()


def test_exploration_check_counts_lived_steps_and_ignores_the_actuator_at_zero_action():
    zero = [exploration_check.check("pointmass", "saturation", eap, 0.0, 4, 20, 0) for eap in (1.0, 0.4)]
    assert zero[0] == zero[1]  # u = 0 gives y = 0 through saturation at any eap
    assert zero[0]["episode_length"] == 20.0  # pointmass never terminates: every step is lived
    uniform = [exploration_check.check("pointmass", "saturation", eap, 1.0, 4, 20, 0) for eap in (1.0, 0.4)]
    assert uniform[0]["reward_per_step"] != uniform[1]["reward_per_step"]  # the actuator changes the applied action


def test_plot_results_draws_one_curve_per_bonus_coefficient(tmp_path):
    """A bonus_sweep folder: coefficient-major runs are split into one curve per coefficient."""
    records = [
        {"chunk": 1, "env_steps": 100, "critic_loss": [0.1] * 4},
        {"chunk": 2, "env_steps": 200, "eval/episode_return": [1.0, 2.0, 30.0, 40.0]},
    ]
    runs = plot_results.sweep_runs(records, [0.005, 0.5], seeds=2)
    assert runs == {
        "bonus_coef=0.005": [{"env_steps": 200, "eval/episode_return": [1.0, 2.0]}],
        "bonus_coef=0.5": [{"env_steps": 200, "eval/episode_return": [30.0, 40.0]}],
    }
    (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    summary = {"coefs": [0.005, 0.5], "config": {"seeds": 2, "algo": "minred"}}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    png = plot_results.main(tmp_path)
    assert png == tmp_path / "learning_curves.png" and png.stat().st_size > 1000


@pytest.mark.slow
@pytest.mark.perf  # counts backend compiles and reads the jit's private cache size
def test_compile_concurrency_script_on_pointmass(tmp_path):
    """The start-up measurement runs: every mode's executables agree bit for bit on the CPU, and with committed
    abstract inputs the jitted functions reuse the ahead-of-time compiles (no second backend compile)."""
    out = tmp_path / "cc.json"
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    tiny = ["env=pointmass", "preset=smoke", "num_envs=8", "hidden=[16]", "learning_starts=64", "log_every=64"]
    cmd = [sys.executable, "-m", "benchmarks.compile_concurrency", "--modes", "seq,thread,pipe"]
    cmd += ["--commit-abstract", "--reuse-check", "init,prefill,chunk,evaluate", "--json", str(out), "--", *tiny]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(out.read_text())
    assert set(report["modes"]) == {"seq", "thread", "pipe"}
    assert all(all(stages.values()) for stages in report["bitwise_equal_to_seq"].values())
    assert {name: r["backend_compiles"] for name, r in report["reuse_check"].items()} == dict.fromkeys(
        ("init", "prefill", "chunk", "evaluate"), 0
    )
    bad = subprocess.run(
        [*cmd[:3], "--modes", "seq,fast", "--", *tiny], capture_output=True, text=True, env=env, cwd=ROOT
    )
    assert bad.returncode != 0 and "allowed: seq, thread, pipe" in bad.stderr + bad.stdout


def test_update_cost_counts_mnse_above_sac(tmp_path):
    """XLA's cost analysis of the fused update: MNSE's inverse-dynamics model and theta step add FLOPs and bytes
    over SAC (small sizes; the ratio at ant sizes is in docs/performance.md)."""
    args = ["--obs", "5", "--act", "2", "--batch", "16", "--hidden", "32,32", "--out", str(tmp_path)]
    record = update_cost.main(args)
    sac, mnse = record["algos"]["sac"], record["algos"]["mnse"]
    assert sac["flops_over_base"] == 1.0 and mnse["flops"] > sac["flops"] > 0
    assert mnse["bytes_accessed"] > sac["bytes_accessed"] > 0
    written = json.loads((tmp_path / "update_cost.json").read_text())
    assert written["sizes"]["hidden"] == [32, 32]
    assert written["provenance"]["command"] == "python -m benchmarks.update_cost " + " ".join(args)


def test_update_cost_takes_overrides_and_times_in_one_process(tmp_path):
    """An `algo+key=value` entry is that algorithm with the overrides; --time-reps adds seconds per update and the
    ratio to the first entry, measured in the same process."""
    joint = "mnse+mnse.objective=joint+mnse.entropy=applied"
    args = ["--algos", f"sac,{joint}", "--obs", "5", "--act", "2", "--batch", "16", "--hidden", "32,32"]
    record = update_cost.main([*args, "--time-reps", "20", "--out", str(tmp_path)])
    sac, new = record["algos"]["sac"], record["algos"][joint]
    assert new["flops"] > sac["flops"] > 0 and sac["time_over_base"] == 1.0
    assert new["seconds_per_update"] > 0
    assert new["time_over_base"] == new["seconds_per_update"] / sac["seconds_per_update"]
    with pytest.raises(ValueError, match="is not key=value"):
        update_cost.parse_entry("mnse+objective")
