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
    """Four settings (ant y/u, halfcheetah y, hopper's dead zone) x seven methods, each with its own keys; every
    configuration's keys build a valid TrainConfig."""
    from mnse_jax.config.cli import parse_args

    assert len(mnse_saturation.CONFIGS) == 4 * 7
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
    assert out.read_text().count("\n") == 4 and json.loads(out.with_suffix(".json").read_text())["at_steps"] == 170000
    cmd = [sys.executable, "-m", "experiments.objective_table", "--at-steps", "10", f"sac={pilot / 'ant_u_sac'}"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 2 and "no evaluation at or before env step 10" in proc.stderr
