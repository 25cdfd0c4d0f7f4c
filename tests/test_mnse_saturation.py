"""experiments.mnse_saturation at CPU size: one configuration per process, its summary merged into summary.json."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from experiments import metaworld, mnse_saturation

ROOT = Path(__file__).resolve().parents[1]  # where `python -m experiments.x` finds the packages


def test_configurations_cover_the_grid():
    """Four settings (ant y/u, halfcheetah y, hopper's dead zone) x the methods, each with its own keys; every
    configuration's keys build a valid TrainConfig."""
    from mnse_jax.config.cli import parse_args

    assert len(mnse_saturation.CONFIGS) == 4 * len(mnse_saturation.METHODS)
    assert set(mnse_saturation.TABLE_METHODS) - {"sac_noise"} <= set(mnse_saturation.METHODS)
    args = mnse_saturation.config_args("ant_u_mnse_paper", seeds=5, steps=1_000_000)
    assert {"env=ant", "eap=0.4", "ctrl_cost_on=u", "seeds=5", "mnse.theta_estimator=paper"} <= set(args)
    assert "ctrl_cost_on=y" in mnse_saturation.config_args("halfcheetah_y_sac", seeds=1, steps=10)
    assert {"algo=sac", "oracle_map=true"} <= set(mnse_saturation.config_args("ant_u_sac_oracle", seeds=1, steps=10))
    joint = set(mnse_saturation.config_args("hopper_dz_mnse_joint", seeds=1, steps=10))
    assert {"env=hopper", "actuator=deadzone", "eap=0.2", "mnse.objective=joint", "mnse.entropy=applied"} <= joint
    for name in ("hopper_dz_mnse", "ant_u_mnse_paper"):  # Algorithm 1 as the table's gap-only rows ran it
        assert {"mnse.objective=paper", "mnse.entropy=inner"} <= set(mnse_saturation.config_args(name, 1, 10))
    for name in ("ant_u_sac_oracle", "hopper_dz_mnse_joint", "ant_y_mnse_frozen", "halfcheetah_y_mnse_joint_inner"):
        parse_args(mnse_saturation.config_args(name, seeds=1, steps=100_000))


def test_cheaper_model_configurations_are_joint_mnse_with_one_key_changed():
    """The approximations' configurations differ from `mnse_joint` by their one key, and each builds a TrainConfig
    whose MNSE section carries it (a default-valued key would make the verdict compare joint MNSE with itself)."""
    from mnse_jax.config.cli import parse_args

    joint = mnse_saturation.config_args("ant_u_mnse_joint", seeds=16, steps=1_000_000)
    expected = {"every4": ("model_every", 4), "bf16": ("model_dtype", "bfloat16"), "small": ("inverse_hidden", (128,))}
    for suffix, (key, value) in expected.items():
        args = mnse_saturation.config_args(f"ant_u_mnse_joint_{suffix}", seeds=16, steps=1_000_000)
        assert args[: len(joint)] == joint and len(args) == len(joint) + 1
        config = parse_args(args)
        assert getattr(config.mnse, key) == value != getattr(parse_args(joint).mnse, key)


def test_metaworld_configurations_and_list():
    """experiments.metaworld: pick-place behind saturation, door-open behind a dead zone, SAC and MNSE; `--list`
    prints the names through the shared command line."""
    assert sorted(metaworld.CONFIGS) == ["door-open_mnse", "door-open_sac", "pick-place_mnse", "pick-place_sac"]
    args = set(metaworld.config_args("door-open_mnse", seeds=5, steps=1_000_000))
    assert {"env=door-open", "actuator=deadzone", "eap=0.4", "seeds=5", "mnse.theta_estimator=model"} <= args
    proc = subprocess.run([sys.executable, "-m", "experiments.metaworld", "--list"], cwd=ROOT, capture_output=True)
    assert proc.returncode == 0 and proc.stdout.decode().split() == sorted(metaworld.CONFIGS)


@pytest.mark.slow
def test_two_configurations_merge_into_one_summary(tmp_path):
    """Each call trains one configuration (pointmass in place of ant) and adds it to the same summary.json."""
    tiny = ["--env", "pointmass", "--seeds", "2", "--steps", "3000", "learning_starts=1000", "num_envs=16"]
    tiny += ["log_every=1000", "eval_every=1000", "hidden=[32,32]", "eval_episodes=4", "nse_samples=16"]
    for config in ("ant_u_mnse", "ant_u_sac"):
        cmd = [sys.executable, "-m", "experiments.mnse_saturation", "--out", str(tmp_path), "--config", config]
        proc = subprocess.run([*cmd, *tiny], cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
    runs = json.loads((tmp_path / "summary.json").read_text())["runs"]
    assert set(runs) == {"ant_u_mnse", "ant_u_sac"}
    mnse, sac = runs["ant_u_mnse"], runs["ant_u_sac"]
    assert len(mnse["final_eval_return"]) == 2 and len(sac["final_eval_return"]) == 2
    assert mnse["config"]["ctrl_cost_on"] == "u" and mnse["config"]["mnse"]["theta_estimator"] == "model"
    assert mnse["slope_min"] is not None and sac["slope_min"] is None  # the map's slopes are MNSE's alone
    assert (tmp_path / "ant_u_mnse" / "metrics.jsonl").is_file()


def test_objective_table_reads_runs_at_a_common_step(tmp_path):
    """experiments.objective_table on the committed CPU pilot: the last evaluation at or before the step, its chunk's
    diagnostics, SAC's applied entropy from its policy entropy; a run without such an evaluation is one error line."""
    from experiments import objective_table

    pilot = ROOT / "results" / "mnse_saturation_cpu_pilot"
    out = tmp_path / "table.md"
    rows = objective_table.main(
        ["--at-steps", "170000", "--out", str(out), f"sac={pilot / 'ant_u_sac'}", f"mnse={pilot / 'ant_u_mnse'}"]
    )
    assert rows["sac"]["env_steps"] == rows["mnse"]["env_steps"] == 161792
    np.testing.assert_allclose(rows["sac"]["eval/episode_return"], [77.805, 71.845], atol=1e-3)
    assert rows["sac"]["applied_entropy"] == rows["sac"]["entropy"] and rows["sac"]["slope_min"] is None
    assert min(rows["mnse"]["slope_min"]) < 0.2 < 5 < max(rows["mnse"]["slope_max"])
    assert rows["mnse"]["applied_entropy"] is None  # the pilot's MNSE predates the metric: not its inner entropy
    table = out.read_text()
    assert table.count("\n") == 6 and json.loads(out.with_suffix(".json").read_text())["at_steps"] == 170000
    assert "[low, high] = the range over seeds" in table and "| sac | 161792 | 74.8 [71.8, 77.8] |" in table
    cmd = [sys.executable, "-m", "experiments.objective_table", "--at-steps", "10", f"sac={pilot / 'ant_u_sac'}"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 2 and "no evaluation at or before env step 10" in proc.stderr


def fake_run(run_dir: Path, seeds: int, steps: list[int], shift: float) -> None:
    """A run folder whose metrics.jsonl has a training row and an evaluation (returns base + shift) per step."""
    run_dir.mkdir(parents=True)
    base = np.linspace(100.0, 130.0, seeds)
    with (run_dir / "metrics.jsonl").open("w") as f:
        for i, step in enumerate(steps):
            f.write(json.dumps({"env_steps": step - 1, "alpha": [0.1] * seeds, "entropy": [-8.0] * seeds}) + "\n")
            ret = (base + shift + 10 * i).tolist()
            f.write(json.dumps({"env_steps": step, "eval/episode_return": ret}) + "\n")


def test_table_plan_lists_runs_times_and_skips(tmp_path, monkeypatch, capsys):
    """--plan trains nothing: every method of the table with its folder, status and estimated times (GPU from the
    recorded 16-seed, 1M-step H200 runs, linear in seeds x steps); a complete folder is marked so and left out of
    the total; a method METHODS lacks is skipped with a note."""
    monkeypatch.delitem(mnse_saturation.METHODS, "sac_noise", raising=False)
    fake_run(tmp_path / "ant_u_sac", seeds=16, steps=[500_000, 1_000_000, 1_001_088], shift=0.0)
    fake_run(tmp_path / "ant_u_mnse", seeds=16, steps=[500_000], shift=0.0)  # stopped early: to run again
    mnse_saturation.main(["--table", "ant_u", "--plan", "--out", str(tmp_path)])
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines() if line.strip()}
    assert "complete" in lines["sac"] and "ant_u_sac " in lines["sac"] and "5 min" in lines["sac"]  # 298 s
    assert "to run" in lines["mnse"] and "to run" in lines["mnse_q"] and "7 min" in lines["mnse_joint"]  # 417 s
    assert "skipped: METHODS has no 'sac_noise'" in lines["sac_noise"]
    assert mnse_saturation.estimate_s("sac_oracle", "gpu", 16, 1_000_000) == 298.0
    assert mnse_saturation.estimate_s("mnse_q", "gpu", 8, 500_000) == pytest.approx(417.0 / 4)
    assert mnse_saturation.estimate_s("sac", "cpu", 2, 202_240) == pytest.approx(30.4 * 60)
    five_mnse = 5 * 417.0  # mnse, mnse_joint, mnse_q, mnse_frozen and sac_oracle (298 s) are still to run
    assert f"GPU ~{(five_mnse - 417.0 + 298.0) / 60:.0f} min" in lines["still"]
    assert not any(p.name.endswith("_table.md") for p in tmp_path.iterdir())
    for bad, message in [
        (["--table", "ant_u", "--config", "ant_u_sac"], "allowed: one of them"),
        (["--plan"], "--plan needs --table SETTING"),
        (["--table", "ant_u", "--plan", "--seeds", "0"], "--seeds 0: allowed: a positive integer"),
    ]:
        with pytest.raises(SystemExit) as exit_info:
            mnse_saturation.main(bad)
        assert exit_info.value.code == 2 and message in capsys.readouterr().err.splitlines()[-1]


def test_table_from_complete_runs_writes_verdicts(tmp_path, monkeypatch, capsys):
    """--table with every run folder complete trains nothing and writes the table: the diagnostics, each method's
    endpoints and the planned comparisons' verdicts (a big shift beats, a copy is level); a missing run's
    comparisons are listed as not compared."""
    monkeypatch.delitem(mnse_saturation.METHODS, "sac_noise", raising=False)
    monkeypatch.setattr(mnse_saturation, "TABLE_REPS", 200)
    shifts = {"sac": 0.0, "sac_oracle": 900.0, "mnse": 0.0, "mnse_joint": 500.0, "mnse_q": 500.0, "mnse_frozen": 0.0}
    for method, shift in shifts.items():
        fake_run(tmp_path / f"ant_u_{method}", seeds=8, steps=[1000, 2000, 3000], shift=shift)
    argv = ["--table", "ant_u", "--out", str(tmp_path), "--seeds", "8", "--steps", "3000", "--at-steps", "2000"]
    mnse_saturation.main(argv)
    out = capsys.readouterr().out
    assert "sac: complete" in out and "skipped: METHODS has no 'sac_noise'" in out
    result = json.loads((tmp_path / "ant_u_table.json").read_text())
    words = {(r["a"], r["b"]): r["verdict"] for r in result["comparisons"] if r["endpoint"] == "at"}
    assert words == {
        ("mnse_joint", "sac"): "beats",
        ("mnse_joint", "mnse_q"): "level",
        ("mnse_joint", "mnse_frozen"): "beats",
        ("mnse", "sac"): "level",
        ("sac_oracle", "sac"): "beats",
    }
    assert result["family_size"] == 5 * 3 and result["skipped_comparisons"] == ["sac_noise:sac"]
    assert all(r["steps_a"] == [2000] for r in result["comparisons"] if r["endpoint"] == "at")
    table = (tmp_path / "ant_u_table.md").read_text()
    assert "Not compared (a run is missing): sac_noise:sac." in table and "range over seeds" in table
    assert result["diagnostics"]["sac"]["env_steps"] == 2000


@pytest.mark.slow
def test_table_trains_the_missing_run_then_writes_the_table(tmp_path, monkeypatch, capsys):
    """--table trains only the run whose folder is missing (pointmass in place of ant, with the table's keys) and
    writes the table from it and the complete ones."""
    monkeypatch.setattr(mnse_saturation, "TABLE_METHODS", ("sac", "mnse_joint"))
    monkeypatch.setattr(mnse_saturation, "TABLE_COMPARISONS", (("mnse_joint", "sac"),))
    monkeypatch.setattr(mnse_saturation, "TABLE_REPS", 200)
    fake_run(tmp_path / "ant_u_mnse_joint", seeds=2, steps=[1000, 2000, 3000], shift=0.0)
    argv = ["--table", "ant_u", "--out", str(tmp_path), "--env", "pointmass", "--seeds", "2", "--steps", "3000"]
    argv += ["--at-steps", "2500", "learning_starts=1000", "num_envs=16", "log_every=1000", "eval_every=1000"]
    argv += ["hidden=[32,32]", "eval_episodes=4", "nse_samples=16"]
    mnse_saturation.main(argv)
    assert "mnse_joint: complete" in capsys.readouterr().out
    assert mnse_saturation.run_complete(tmp_path / "ant_u_sac", seeds=2, steps=3000)
    config = (tmp_path / "ant_u_sac" / "config.yaml").read_text()
    assert "seed: 100" in config and "ctrl_cost_on: u" in config  # the table's keys, then the overrides
    result = json.loads((tmp_path / "ant_u_table.json").read_text())
    assert [r["endpoint"] for r in result["comparisons"]] == ["last3", "all", "at"]
    assert set(json.loads((tmp_path / "summary.json").read_text())["runs"]) == {"ant_u_sac"}
