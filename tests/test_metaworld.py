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

from mnse_jax.envs.metaworld import TASKS, make_sawyer
from mnse_jax.envs.metaworld.sawyer import SawyerState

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


def recorded_state(env, fx: dict[str, np.ndarray], e: int, qpos, qvel, mocap_pos, prev) -> SawyerState:
    """Our pipeline state holding Meta-World's recorded physics of episode ``e``, its moved bodies and constants."""
    body_pos = np.asarray(env.mj_model.body_pos, np.float64).copy()
    for i, name in enumerate(fx["meta_reset_body_names"]):
        body_pos[env.names.body(str(name))] = fx["ep_model_body_pos"][e, i]
    consts = {ours: fx[f"ep_attr_{theirs}"][e] for ours, theirs in env.task.metaworld_attrs}
    f32 = lambda x: jnp.asarray(x, jnp.float32)
    return SawyerState(
        qpos=f32(qpos),
        qvel=f32(qvel),
        qacc_warmstart=jnp.zeros(env.mj_model.nv, jnp.float32),
        mocap_pos=f32(mocap_pos),
        mocap_quat=f32(fx["ep_mocap_quat"][e]),
        ctrl=jnp.zeros(env.mj_model.nu, jnp.float32),
        body_pos=f32(body_pos),
        prev=f32(prev),
        succeeded=jnp.zeros((), jnp.float32),
        consts={k: f32(v) for k, v in consts.items()},
    )


@pytest.mark.parametrize("name", NAMES)
def test_reset_matches_metaworld(name: str) -> None:
    """Placing from Meta-World's random vector gives its reset observation and model changes."""
    env, fx = env_of(name), fixture(name)
    for e in range(len(fx["ep_rand_vec"])):
        state = env.task.place(env, env.settled_state(), jnp.asarray(fx["ep_rand_vec"][e], jnp.float32))
        obs = np.asarray(env.reset_obs(state))
        # The settled arm differs by up to ~1e-3 between MuJoCo 3.3.0 (float64) and 4.0.1 on Warp (float32).
        np.testing.assert_allclose(obs, fx["ep_obs"][e], atol=2e-3, err_msg=f"{name} episode {e}")
        for ours, theirs in env.task.metaworld_attrs:
            np.testing.assert_allclose(state.consts[ours], fx[f"ep_attr_{theirs}"][e], atol=2e-3, err_msg=ours)
        for i, body in enumerate(fx["meta_reset_body_names"]):
            np.testing.assert_allclose(state.body_pos[env.names.body(str(body))], fx["ep_model_body_pos"][e, i], 1e-6)


@pytest.mark.parametrize("name", NAMES)
def test_step_logic_matches_metaworld(name: str) -> None:
    """Observation, reward and info from Meta-World's recorded states match its recorded ones (float32 rounding)."""
    env, fx = env_of(name), fixture(name)
    E, T = fx["step_reward"].shape

    def logic(state: SawyerState, action: jax.Array):
        d = env.kinematics(state)
        current = env.current(d)
        obs = env.observe(current, state.prev, state.consts["target_pos"])
        reward, info = env.task.reward(env, d, obs, action, state.consts)
        return obs, reward, info

    logic = jax.jit(logic)
    for e in range(E):
        for t in range(T):
            prev = fx["ep_obs"][e, :18] if t == 0 else fx["step_obs"][e, t - 1, :18]
            state = recorded_state(
                env, fx, e, fx["step_qpos"][e, t], fx["step_qvel"][e, t], fx["step_mocap_pos"][e, t], prev
            )
            obs, reward, info = logic(state, jnp.asarray(fx["step_action"][e, t], jnp.float32))
            where = f"{name} episode {e} step {t}"
            np.testing.assert_allclose(obs, fx["step_obs"][e, t], atol=1e-5, err_msg=where)
            np.testing.assert_allclose(reward, fx["step_reward"][e, t], rtol=1e-4, atol=1e-4, err_msg=where)
            for key, value in info.items():
                np.testing.assert_allclose(
                    value, fx[f"step_info_{key}"][e, t], rtol=1e-4, atol=1e-4, err_msg=f"{where} {key}"
                )


@pytest.mark.parametrize("name", NAMES)
def test_physics_replay_tracks_metaworld(name: str) -> None:
    """Meta-World's random action sequences replayed from its reset states: hand and objects stay close."""
    env, fx = env_of(name), fixture(name)
    E, T = fx["step_reward"].shape
    states = [
        recorded_state(env, fx, e, fx["ep_qpos"][e], fx["ep_qvel"][e], fx["ep_mocap_pos"][e], fx["ep_obs"][e, :18])
        for e in range(E)
    ]
    batch = jax.tree.map(lambda *x: jnp.stack(x), *states)
    state0 = jax.vmap(env.state_from)(batch)
    actions = jnp.asarray(np.swapaxes(fx["step_action"], 0, 1), jnp.float32)  # (T, E, 4)

    def body(s, a):
        s = jax.vmap(env.step)(s, a)
        return s, s.obs

    _, obs = jax.jit(lambda s, a: jax.lax.scan(body, s, a))(state0, actions)
    err = np.abs(np.swapaxes(np.asarray(obs), 0, 1)[..., :18] - fx["step_obs"][..., :18]).max(axis=(0, 2))  # (T,)
    # Hand, gripper and object after 1, 10 and T steps (metres and quaternion units).
    assert err[0] < 2e-3, err[:3]
    assert err[9] < 1e-2, err[:10]
    assert err[T - 1] < 5e-2, err


@pytest.mark.parametrize("name", NAMES)
def test_expert_succeeds_as_in_metaworld(name: str) -> None:
    """The scripted expert (JAX port) on Meta-World's 40 expert resets, 200 steps: success rate within 10 points."""
    env, fx = env_of(name), fixture(name)
    steps = 200
    first = fx["expert_first_success_step"]
    theirs = float(np.mean((first >= 0) & (first < steps)))
    rand = jnp.asarray(fx["expert_rand_vec"], jnp.float32)
    state0 = jax.vmap(lambda r: env.state_from(env.task.place(env, env.settled_state(), r)))(rand)

    def body(s, _):
        s = jax.vmap(env.step)(s, jax.vmap(env.task.expert)(s.obs))
        return s, s.metrics["success"]

    _, success = jax.jit(lambda s: jax.lax.scan(body, s, None, length=steps))(state0)
    ours = float(np.mean(np.asarray(success).max(axis=0) > 0))
    assert abs(ours - theirs) <= 0.10, (ours, theirs)
