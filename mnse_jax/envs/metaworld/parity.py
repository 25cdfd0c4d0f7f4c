"""Our Meta-World envs against Meta-World's recorded fixtures (tools/metaworld_fixtures.py): the measured gaps.

Used by tests/test_metaworld.py (which asserts bounds on them) and experiments/metaworld_parity.py (which reports
them). ``fx`` is one task's fixture as a dict of arrays (``np.load``); every function returns plain numbers.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mnse_jax.envs.metaworld.sawyer import SawyerEnv, SawyerState


def recorded_state(env: SawyerEnv, fx: dict[str, np.ndarray], e: int, qpos: Any, qvel: Any, mocap_pos: Any) -> Any:
    """Our pipeline state holding Meta-World's recorded physics of episode ``e``, its moved bodies and constants
    (no solver warm start, zero ctrl: what a recorded state does not say)."""
    body_pos = np.asarray(env.mj_model.body_pos, np.float64).copy()
    for i, name in enumerate(fx["meta_reset_body_names"]):
        body_pos[env.names.body(str(name))] = fx["ep_model_body_pos"][e, i]
    consts = {ours: fx[f"ep_attr_{theirs}"][e] for ours, theirs in env.task.metaworld_attrs}
    f32 = partial(jnp.asarray, dtype=jnp.float32)
    settled = env.settled_state()
    return settled.replace(
        qpos=f32(qpos),
        qvel=f32(qvel),
        qacc_warmstart=jnp.zeros_like(settled.qacc_warmstart),
        mocap_pos=f32(mocap_pos),
        mocap_quat=f32(fx["ep_mocap_quat"][e]),
        ctrl=jnp.zeros_like(settled.ctrl),
        body_pos=f32(body_pos),
        consts={k: f32(v) for k, v in consts.items()},
    )


def _logic(env: SawyerEnv):
    """``(state, action) -> (obs, reward, info)`` of the step outcome at a recorded state, jitted."""

    @jax.jit
    def logic(state: SawyerState, action: jax.Array) -> tuple[jax.Array, jax.Array, dict[str, jax.Array]]:
        _, obs, reward, info = env.outcome(env.kinematics(state), state, action)
        return obs, reward, info

    return logic


def reset_gap(env: SawyerEnv, fx: dict[str, np.ndarray]) -> dict[str, float]:
    """Placing from Meta-World's random vectors: the largest gap of the reset obs, the constants and moved bodies."""
    obs_gap = consts_gap = body_gap = 0.0
    for e in range(len(fx["ep_rand_vec"])):
        state = env.task.place(env, env.settled_state(), jnp.asarray(fx["ep_rand_vec"][e], jnp.float32))
        obs_gap = max(obs_gap, float(np.abs(np.asarray(env.reset_obs(state)) - fx["ep_obs"][e]).max()))
        for ours, theirs in env.task.metaworld_attrs:
            consts_gap = max(consts_gap, float(np.abs(state.consts[ours] - fx[f"ep_attr_{theirs}"][e]).max()))
        for i, body in enumerate(fx["meta_reset_body_names"]):
            gap = np.abs(state.body_pos[env.names.body(str(body))] - fx["ep_model_body_pos"][e, i]).max()
            body_gap = max(body_gap, float(gap))
    return {"obs": obs_gap, "consts": consts_gap, "body_pos": body_gap}


def logic_gap(env: SawyerEnv, fx: dict[str, np.ndarray]) -> dict[str, float]:
    """From each of Meta-World's recorded states: the largest gap of our obs, reward and every info value (relative
    to max(1, |Meta-World's value|) for reward and info)."""
    logic = _logic(env)
    gaps: dict[str, float] = {"obs": 0.0, "reward": 0.0}
    n_episodes, n_steps = fx["step_reward"].shape
    for e in range(n_episodes):
        for t in range(n_steps):
            prev = fx["ep_obs"][e, :18] if t == 0 else fx["step_obs"][e, t - 1, :18]
            state = recorded_state(env, fx, e, fx["step_qpos"][e, t], fx["step_qvel"][e, t], fx["step_mocap_pos"][e, t])
            obs, reward, info = logic(state.replace(prev=jnp.asarray(prev, jnp.float32)), fx["step_action"][e, t])
            gaps["obs"] = max(gaps["obs"], float(np.abs(np.asarray(obs) - fx["step_obs"][e, t]).max()))
            for key, ours in (("reward", reward), *((f"info/{k}", v) for k, v in info.items())):
                theirs = fx["step_reward"][e, t] if key == "reward" else fx[f"step_info_{key[5:]}"][e, t]
                gap = abs(float(ours) - float(theirs)) / max(1.0, abs(float(theirs)))
                gaps[key] = max(gaps.get(key, 0.0), gap)
    return gaps


def expert_logic_gap(env: SawyerEnv, fx: dict[str, np.ndarray]) -> dict[str, float]:
    """Along Meta-World's two recorded 500-step expert episodes (grasps, lifts, successes: branches that random
    actions never reach): the largest gap of our obs, reward (relative to max(1, |reward|)) and success flag, from
    each recorded state after the first. The episode constants are ours (the reset from the same random vector)."""
    logic = _logic(env)
    gaps = {"obs": 0.0, "reward": 0.0, "success": 0.0}
    full, steps = fx["expert_full_reward"].shape
    f32 = partial(jnp.asarray, dtype=jnp.float32)
    for f in range(full):
        placed = env.task.place(env, env.settled_state(), f32(fx["expert_rand_vec"][f]))
        for t in range(1, steps):
            state = placed.replace(
                qpos=f32(fx["expert_full_qpos"][f, t]),
                qvel=f32(fx["expert_full_qvel"][f, t]),
                mocap_pos=f32(fx["expert_full_mocap_pos"][f, t]),
                prev=f32(fx["expert_full_obs"][f, t - 1, :18]),
            )
            obs, reward, info = logic(state, fx["expert_full_action"][f, t])
            success = info["success"]
            theirs = float(fx["expert_full_reward"][f, t])
            gaps["obs"] = max(gaps["obs"], float(np.abs(np.asarray(obs) - fx["expert_full_obs"][f, t]).max()))
            gaps["reward"] = max(gaps["reward"], abs(float(reward) - theirs) / max(1.0, abs(theirs)))
            gaps["success"] = max(gaps["success"], abs(float(success) - float(fx["expert_full_success"][f, t])))
    return gaps


def replay_drift(env: SawyerEnv, fx: dict[str, np.ndarray]) -> np.ndarray:
    """Meta-World's random action sequences replayed from its reset states: (T,) the largest gap of the hand,
    gripper and object part of the observation after each step, over episodes."""
    n_episodes = len(fx["ep_rand_vec"])
    states = [
        recorded_state(env, fx, e, fx["ep_qpos"][e], fx["ep_qvel"][e], fx["ep_mocap_pos"][e]) for e in range(n_episodes)
    ]
    state0 = jax.vmap(env.state_from)(jax.tree.map(lambda *x: jnp.stack(x), *states))
    actions = jnp.asarray(np.swapaxes(fx["step_action"], 0, 1), jnp.float32)  # (T, E, 4)

    def body(s: Any, a: jax.Array) -> tuple[Any, jax.Array]:
        s = jax.vmap(env.step)(s, a)
        return s, s.obs

    _, obs = jax.jit(lambda s, a: jax.lax.scan(body, s, a))(state0, actions)
    gap = np.abs(np.swapaxes(np.asarray(obs), 0, 1)[..., :18] - fx["step_obs"][..., :18])  # (E, T, 18)
    return gap.max(axis=(0, 2))


def expert_rollout(env: SawyerEnv, fx: dict[str, np.ndarray], steps: int) -> dict[str, np.ndarray]:
    """The scripted expert on Meta-World's expert resets for ``steps`` steps: per step and episode the success flag
    and the latched ``episode_success`` (each (steps, N)), and our first success step per episode (-1: none)."""
    rand = jnp.asarray(fx["expert_rand_vec"], jnp.float32)
    state0 = jax.vmap(lambda r: env.state_from(env.task.place(env, env.settled_state(), r)))(rand)

    def body(s: Any, _: None) -> tuple[Any, tuple[jax.Array, jax.Array]]:
        s = jax.vmap(env.step)(s, jax.vmap(env.task.expert)(s.obs))
        return s, (s.metrics["success"], s.metrics["episode_success"])

    _, (success, latched) = jax.jit(lambda s: jax.lax.scan(body, s, None, length=steps))(state0)
    success = np.asarray(success)
    first = np.where(success.max(axis=0) > 0, success.argmax(axis=0), -1)
    return {"success": success, "episode_success": np.asarray(latched), "first_success_step": first}


def success_rates(fx: dict[str, np.ndarray], ours_first: np.ndarray, steps: int) -> tuple[float, float]:
    """(ours, Meta-World's) fraction of expert episodes that succeed within ``steps`` steps."""
    theirs_first = fx["expert_first_success_step"]
    return float(np.mean(ours_first >= 0)), float(np.mean((theirs_first >= 0) & (theirs_first < steps)))
