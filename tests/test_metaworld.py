"""Meta-World tasks on MJX-Warp against Meta-World 3.1.1 itself (fixtures in tests/data/metaworld, written by
tools/metaworld_fixtures.py with Meta-World's own pinned MuJoCo 3.3.0).

Three levels, each with its own tolerance (docs/environments.md says why):
* per-step logic: observation, reward and success computed from Meta-World's recorded states (no physics
  integration between us and them): float32 rounding only;
* physics: the recorded action sequences replayed from the recorded reset state, compared after 1, 10 and 60
  steps (two MuJoCo versions and float32 vs float64 drift apart, more so once contacts start);
* closed loop: Meta-World's scripted expert, ported to JAX, succeeds in our env about as often as in Meta-World.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("warp", reason="the Meta-World envs need the metaworld extra (warp-lang)")

import jax
import jax.numpy as jnp

from mnse_jax.envs.metaworld import TASKS, make_sawyer, parity

DATA = Path(__file__).parent / "data" / "metaworld"
NAMES = sorted(TASKS)


def fixture(name: str) -> dict[str, np.ndarray]:
    with np.load(DATA / f"{name}-v3.npz") as f:
        return dict(f)


_ENVS: dict[str, object] = {}


def env_of(name: str):  # one env (one Warp model) per task for the whole module
    if name not in _ENVS:
        _ENVS[name] = make_sawyer(name, max_worlds=64)
    return _ENVS[name]


@pytest.mark.parametrize("name", NAMES)
def test_reset_matches_metaworld(name: str) -> None:
    """Placing from Meta-World's random vector gives its reset observation, constants and moved bodies."""
    gap = parity.reset_gap(env_of(name), fixture(name))
    # The settled arm differs by up to ~3e-4 between MuJoCo 3.3.0 (float64) and 4.0.1 on Warp (float32).
    assert gap["obs"] < 2e-3 and gap["consts"] < 2e-3 and gap["body_pos"] < 1e-6, gap


@pytest.mark.parametrize("name", NAMES)
def test_step_logic_matches_metaworld(name: str) -> None:
    """Observation, reward and info from Meta-World's recorded states match its recorded ones (float32 rounding)."""
    gap = parity.logic_gap(env_of(name), fixture(name))
    assert gap["obs"] < 1e-5, gap
    assert max(v for k, v in gap.items() if k != "obs") < 1e-4, gap


@pytest.mark.parametrize("name", NAMES)
def test_step_logic_matches_metaworld_along_expert_episodes(name: str) -> None:
    """The same along Meta-World's recorded expert episodes (grasp, lift, success): the success flag never differs;
    the reward within 1e-3, as the episode constants come from our reset (its arm settle is ~3e-4 from theirs)."""
    gap = parity.expert_logic_gap(env_of(name), fixture(name))
    assert gap["success"] == 0.0 and gap["obs"] < 1e-5 and gap["reward"] < 1e-3, gap


@pytest.mark.parametrize("name", NAMES)
def test_physics_replay_tracks_metaworld(name: str) -> None:
    """Meta-World's random action sequences replayed from its reset states: hand and objects stay close."""
    err = parity.replay_drift(env_of(name), fixture(name))  # (T,), metres and quaternion units
    assert err[0] < 2e-3, err[:3]
    assert err[9] < 1e-2, err[:10]
    assert err[-1] < 5e-2, err


@pytest.mark.parametrize("name", NAMES)
def test_expert_succeeds_as_in_metaworld(name: str) -> None:
    """The scripted expert (JAX port) on Meta-World's 40 expert resets, 200 steps: success rate within 5 points."""
    env, fx = env_of(name), fixture(name)
    run = parity.expert_rollout(env, fx, steps=200)
    ours, theirs = parity.success_rates(fx, run["first_success_step"], steps=200)
    assert abs(ours - theirs) <= 0.05, (ours, theirs)
    # episode_success (what the trainer's success_rate counts) latches the first success for the rest of the episode.
    np.testing.assert_array_equal(run["episode_success"], np.maximum.accumulate(run["success"], axis=0))


def test_env_shapes_determinism_and_jit() -> None:
    """(39,) obs and 4 actions through the registry's stack; the same key gives the same episode bitwise; a jitted
    step equals an unjitted one to float32 rounding."""
    from mnse_jax.envs import make, spec

    assert spec(make("pick-place", worlds=8)) == (39, 4)
    env, key, action = env_of("pick-place"), jax.random.PRNGKey(3), jnp.array([0.3, -0.2, 0.5, 0.7])
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    first, again = step(reset(key), action), step(reset(key), action)
    for x, y in zip(jax.tree.leaves(first), jax.tree.leaves(again), strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(reset(jax.random.PRNGKey(4)).obs, reset(key).obs)  # a new object and goal
    unjitted = env.step(env.reset(key), action)
    np.testing.assert_allclose(unjitted.obs, first.obs, atol=1e-6)
    assert first.obs.shape == (39,) and first.reward.shape == () and float(first.done) == 0.0


def test_evaluation_reports_success_rate() -> None:
    """The evaluation's success_rate: 1 for the scripted expert, 0 for a policy that never moves (pick-place)."""
    from types import SimpleNamespace

    from flax import struct

    from mnse_jax.config import TrainConfig
    from mnse_jax.training.base import make_envs
    from mnse_jax.training.evaluate import make_evaluate

    config = TrainConfig.from_preset(
        "smoke", env="pick-place", actuator="none", episode_length=120, eval_episodes=4, nse_states=2, nse_samples=8
    )
    _, eval_env = make_envs(config)
    expert = jax.vmap(TASKS["pick-place"].expert)

    def mode(use_expert: jax.Array, obs: jax.Array) -> jax.Array:
        return jnp.where(use_expert, expert(obs), 0.0)

    @struct.dataclass
    class Envs:
        info: dict

    @struct.dataclass
    class Probe:  # what make_evaluate reads of a train state
        agent: jax.Array
        eval_key: jax.Array
        env_steps: jax.Array
        env_state: Envs
        obs_stats: None = None

    agent = SimpleNamespace(mode=mode, act=lambda s, obs, key: (mode(s, obs), {}))
    evaluate = jax.jit(make_evaluate(config, eval_env, agent, norm=lambda stats, obs: obs))
    for use_expert, rate in ((True, 1.0), (False, 0.0)):
        state = Probe(jnp.asarray(use_expert), jax.random.PRNGKey(0), jnp.asarray(0), Envs(info={}))
        metrics = evaluate(state)
        assert float(metrics["eval/success_rate"]) == rate, (use_expert, metrics)


def test_missing_warp_is_one_line_exit_2() -> None:
    """Without warp-lang, asking for a Meta-World env is a one-line error naming the extra, exit status 2."""
    import os
    import subprocess
    import sys

    blocker = (
        "import sys, importlib.abc, runpy\n"
        "class NoWarp(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path, target=None):\n"
        "        if name == 'warp' or name.startswith('warp.'):\n"
        "            raise ModuleNotFoundError(\"No module named 'warp'\", name='warp')\n"
        "sys.meta_path.insert(0, NoWarp())\n"
        "sys.argv = ['train', 'env=door-open']\n"
        "runpy.run_module('mnse_jax.train', run_name='__main__')\n"
    )
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", blocker], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [
        "error: env='door-open' runs on the Warp backend of MJX, which needs warp-lang: pip install -e \".[metaworld]\""
    ]
    assert proc.stdout == ""


@pytest.mark.slow
def test_train_cli_on_a_metaworld_task_logs_success(tmp_path: Path) -> None:
    """`python -m mnse_jax.train env=hammer` trains MNSE behind the table-2 actuator and logs success rates."""
    import json
    import os
    import subprocess
    import sys

    import yaml

    run = tmp_path / "run"
    args = [
        *("env=hammer", "eap=0.4", "preset=smoke", "num_envs=4", "episode_length=50", "total_steps=400"),
        *("learning_starts=200", "log_every=200", "eval_every=400", "checkpoint_every=400", "eval_episodes=2"),
        *("nse_states=2", "nse_samples=8", f"run_dir={run}"),
    ]
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run(
        [sys.executable, "-m", "mnse_jax.train", *args], capture_output=True, text=True, timeout=900, env=env
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    config = yaml.safe_load((run / "config.yaml").read_text())
    assert (config["env"], config["algo"], config["actuator"], config["episode_length"]) == (
        "hammer",
        "mnse",
        "default",
        50,
    )
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    last = records[-1]
    assert 0.0 <= last["train/success_rate"] <= 1.0 and last["train/episodes"] >= 4
    assert 0.0 <= last["eval/success_rate"] <= 1.0
    assert last["redundant_fraction"] > 0.3  # saturation at eap 0.4 on random-ish actions
