"""MNSE inside the trainer: the mechanism on a tiny dead-zone environment, seeds, resume, command line."""

from __future__ import annotations

import subprocess
import sys

import jax
import numpy as np
import pytest

from mnse_jax.agents.mnse import action_map
from mnse_jax.config import TrainConfig
from mnse_jax.runner.loop import run
from mnse_jax.training import make_trainer

# The one-step MDP s' = max(y, 0) behind a dead zone with eap 0.4: 60% of the inner action range is dead.
ONESTEP = dict(env="onestep", actuator="deadzone", eap=0.4, normalize_obs=False, total_steps=8_000)


def final(metrics, key: str) -> float:
    return float(np.asarray(metrics[key])[-1])


@pytest.fixture(scope="module")
def onestep_runs():
    out = {}
    for name, keys in (("sac", {"algo": "sac"}), ("mnse", PAPER), ("frozen", FROZEN)):
        config = TrainConfig.from_preset("smoke", **keys, **ONESTEP)
        state, metrics = jax.jit(make_trainer(config).train)(jax.random.PRNGKey(0))
        out[name] = (config, state, metrics)
    return out


FROZEN = {"algo": "mnse", "mnse.theta_lr": 0.0}  # the map held at the identity: a control that must match SAC
# The mechanism of the paper's section 5 (theta on the gap alone): with zero reward the default joint objective is
# alpha * gap on the stored inner actions, and in 8000 steps it moves the dead share only from 0.570 to 0.549
# (the paper's objective: to 0.425; docs/mnse.md, section 7).
PAPER = {"algo": "mnse", "mnse.objective": "paper", "mnse.entropy": "inner"}


def test_mnse_with_a_frozen_identity_map_matches_sac(onestep_runs):
    """theta_lr=0 keeps theta exactly at the identity, and MNSE is then SAC on the same actions (the random streams
    differ, so within seed noise): the same redundant share and next-state entropy (measured 0.5705 / -6.403 against
    SAC's 0.571 / -6.404)."""
    _, state, frozen = onestep_runs["frozen"]
    sac = onestep_runs["sac"][2]
    np.testing.assert_array_equal(state.agent.theta, action_map.init_theta(1))
    assert abs(final(frozen, "redundant_fraction") - final(sac, "redundant_fraction")) < 0.03
    assert abs(final(frozen, "eval/next_state_entropy") - final(sac, "eval/next_state_entropy")) < 0.5
    assert abs(final(frozen, "alpha") - final(sac, "alpha")) < 0.1 * final(sac, "alpha")


def test_mnse_moves_inner_actions_out_of_the_dead_zone(onestep_runs):
    """The learned map sends clearly fewer inner actions into the dead zone than the identity map would."""
    _, state, metrics = onestep_runs["mnse"]
    through_map = final(metrics, "redundant_fraction")
    through_identity = final(metrics, "inner_redundant_fraction")
    assert through_identity > 0.5  # the inner policy alone is near uniform: ~60% dead
    assert through_map < through_identity - 0.08, (through_map, through_identity)
    # The map is no longer the identity and stays a bijection onto [-1, 1].
    theta = state.agent.theta
    assert float(np.max(np.abs(action_map.slopes(theta) - 1.0))) > 0.2
    np.testing.assert_allclose(action_map.forward(theta, np.array([[-1.0], [1.0]])), [[-1.0], [1.0]], atol=1e-6)


def test_mnse_reaches_higher_next_state_entropy_than_sac(onestep_runs):
    sac = final(onestep_runs["sac"][2], "eval/next_state_entropy")
    mnse = final(onestep_runs["mnse"][2], "eval/next_state_entropy")
    assert mnse > sac + 0.5, (mnse, sac)
    # SAC through the identity: its dead-zone share stays where the near-uniform inner policy puts it.
    assert final(onestep_runs["sac"][2], "redundant_fraction") > 0.5


def test_mnse_diagnostics_are_logged(onestep_runs):
    _, _, metrics = onestep_runs["mnse"]
    for key in (
        "gap_term",
        "inv_accuracy",
        "inv_nll",
        "slope_min",
        "slope_max",
        "entropy",
        "inner_redundant_fraction",
        "eval/next_state_entropy",
    ):
        assert key in metrics, key
    assert np.all(np.asarray(metrics["gap_term"]) <= 0.0)
    assert np.all(np.asarray(metrics["slope_min"]) <= 1.0) and np.all(np.asarray(metrics["slope_max"]) >= 1.0)
    assert final(metrics, "gap_term") > float(np.asarray(metrics["gap_term"])[0])  # the gap shrinks


def test_mnse_resume_equals_uninterrupted_and_seeds_vmap(tmp_path):
    config = TrainConfig.from_preset(
        "smoke",
        algo="mnse",
        env="onestep",
        actuator="deadzone",
        eap=0.4,
        num_envs=8,
        hidden=(32, 32),
        **{"mnse.inverse_hidden": (32, 32)},
        total_steps=1_600,
        learning_starts=400,
        log_every=400,
        seeds=2,
        progress=False,
    )
    full = run(config, run_dir=tmp_path / "full")
    run(config, run_dir=tmp_path / "split", max_chunks=1)
    resumed = run(config.replace(resume=str(tmp_path / "split")))
    for a, b in zip(jax.tree.leaves(full.state), jax.tree.leaves(resumed.state), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert full.state.agent.theta.shape == (2, 1, config.mnse.mapping_bins)  # one map per seed


def test_cli_runs_mnse_on_a_tiny_environment(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mnse_jax.train",
            "algo=mnse",
            "env=pointmass",
            "preset=smoke",
            "actuator=deadzone",
            "eap=0.5",
            "total_steps=1200",
            "learning_starts=400",
            "log_every=400",
            "num_envs=8",
            "hidden=[32,32]",
            "mnse.inverse_hidden=[32,32]",
            f"run_dir={tmp_path / 'r'}",
            "progress=false",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "final eval return" in proc.stdout
    assert "gap_term" in (tmp_path / "r" / "metrics.jsonl").read_text()


def test_env_ant_eap_alone_trains_mnse():
    """`python -m mnse_jax.train env=ant eap=0.4` trains MNSE, with the control cost where the env charges it."""
    from mnse_jax.config.cli import parse_args

    config = parse_args(["env=ant", "eap=0.4"])
    assert config.algo == "mnse" and config.ctrl_cost_on == "y" and config.mnse.slope_floor == 0.1
