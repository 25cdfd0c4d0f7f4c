"""The Sawyer arm of Meta-World v3 on MJX's Warp backend: mocap XYZ control, a two-finger gripper, 39-dim obs.

``SawyerEnv(task)`` is a Brax ``Env`` whose step reproduces ``SawyerXYZEnv.step`` (Meta-World 3.1.1):

* the first three action entries, clipped to [-1, 1] and scaled by 1/100, move the mocap body (clipped to the
  task's mocap box, orientation fixed at (1, 0, 1, 0)); the fourth drives the gripper, ``ctrl = (a3, -a3)``;
* ``frame_skip = 5`` physics steps of 2.5 ms, then the kinematics at the new state;
* observation (39,): hand position, gripper opening (finger distance / 0.1, clipped to [0, 1]), the objects'
  positions and quaternions (padded to 14), the same 18 numbers of the previous step, and the goal (the
  goal-observable variant), clipped to Meta-World's observation bounds;
* reward and ``success`` from the task (``Task.reward``), in ``metrics`` with ``episode_success`` (whether the
  episode has succeeded at some step so far: the trainer's ``success_rate``); episodes never terminate (``done``
  is always 0): the 500-step time limit is the episode wrapper's.

Reset. Meta-World's reset settles the arm for 50 x 5 physics steps with the mocap at the task's initial hand
position (``_reset_hand``), then places the object(s) and goal from a random vector drawn in the task's reset box.
The settling does not depend on the random vector, so it runs once, on the host with MuJoCo, when the env is
built (``settle``); each reset then only places objects and goal (``Task.place``) and runs the kinematics. Every
per-episode quantity (moved body positions, the reward's initial positions, the previous frame) lives in
``pipeline_state`` (a ``SawyerState``), so an auto-reset swaps all of it at once.

Physics state crossing steps is only qpos, qvel, the solver's warm start, mocap and ctrl: the Warp ``Data`` is
rebuilt from them in each step, so its shared contact buffer (``naconmax`` slots for all worlds of one call)
never passes through ``vmap``, ``where`` or a scan carry. ``max_worlds`` sizes that buffer: a call over more
worlds than that drops contacts (Warp prints "narrowphase overflow").
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mnse_jax.envs.brax_base import Env, State
from mnse_jax.envs.metaworld.model import (
    FRAME_SKIP,
    MOCAP_QUAT,
    Names,
    data_template,
    load_model,
    settle,
    static_geom_shift,
)

ACTION_SCALE = 1.0 / 100
HAND_SPACE = ((-0.525, 0.348, -0.0525), (0.525, 1.025, 0.7))
"""Meta-World's ``SawyerXYZEnv._HAND_SPACE``: the observation bounds of the hand position."""
CONTACTS_PER_WORLD = 24


@struct.dataclass
class SawyerState:
    """Everything an episode carries: physics, per-episode model changes and the reward's reference values."""

    qpos: jax.Array  # (nq,)
    qvel: jax.Array  # (nv,)
    qacc_warmstart: jax.Array  # (nv,)
    mocap_pos: jax.Array  # (nmocap, 3)
    mocap_quat: jax.Array  # (nmocap, 4)
    ctrl: jax.Array  # (nu,)
    body_pos: jax.Array  # (nbody, 3): the model's body positions, which some resets move
    prev: jax.Array  # (18,): the previous step's unclipped hand/gripper/object part of the obs
    succeeded: jax.Array  # (): whether the episode has reached the task's success at some step
    consts: dict[str, jax.Array]  # per-episode values the reward reads (initial positions, target...)


class SawyerEnv(Env):
    """A Meta-World v3 task on MJX-Warp (see the module docstring); ``task`` is one of ``metaworld.TASKS``."""

    def __init__(self, task: Any, max_worlds: int = 16384) -> None:
        from mujoco import mjx

        if isinstance(max_worlds, bool) or not isinstance(max_worlds, int) or max_worlds < 1:
            raise ValueError(f"max_worlds={max_worlds!r} is not allowed; expected an int >= 1")
        self.task = task
        self.mj_model = load_model(task.xml)
        self.names = Names(self.mj_model)
        self.mx = mjx.put_model(self.mj_model, impl="warp")
        self.max_worlds = max_worlds
        self._new_data = data_template(self.mj_model, CONTACTS_PER_WORLD * max_worlds)
        self.settled = settle(self.mj_model, np.asarray(task.hand_init_pos))
        self._static_geoms, self._static_shift = static_geom_shift(self.mj_model)
        self.obs_low = np.concatenate([HAND_SPACE[0], [-1.0], np.full(14, -np.inf)] * 2 + [task.goal_low])
        self.obs_high = np.concatenate([HAND_SPACE[1], [1.0], np.full(14, np.inf)] * 2 + [task.goal_high])

    # --- physics -------------------------------------------------------------------------------------------------

    def model(self, state: SawyerState) -> Any:
        """The MJX model of this episode (its moved bodies)."""
        return self.mx.replace(body_pos=state.body_pos)

    def data(self, state: SawyerState) -> Any:
        """A Warp ``Data`` holding ``state``'s physics (kinematics not yet computed), with the collision geoms of
        bodies this episode moved in place (``static_geom_shift``)."""
        d = self._new_data()
        moved = state.body_pos - jnp.asarray(self.mj_model.body_pos, jnp.float32)  # (nbody, 3)
        shift = jnp.einsum("gbij,bj->gi", jnp.asarray(self._static_shift, jnp.float32), moved)  # (G, 3)
        return d.replace(
            geom_xpos=d.geom_xpos.at[self._static_geoms].add(shift),
            qpos=state.qpos,
            qvel=state.qvel,
            qacc_warmstart=state.qacc_warmstart,
            mocap_pos=state.mocap_pos,
            mocap_quat=state.mocap_quat,
            ctrl=state.ctrl,
        )

    def kinematics(self, state: SawyerState) -> Any:
        """``Data`` with positions and frames (xpos, xipos, xmat, site_xpos, geom_xpos/xmat) at ``state``."""
        from mujoco import mjx

        return mjx.kinematics(self.model(state), self.data(state))

    def tcp_center(self, d: Any) -> jax.Array:
        """Centre of the two fingers (3,)."""
        right, left = self.names.site("rightEndEffector"), self.names.site("leftEndEffector")
        return (d.site_xpos[right] + d.site_xpos[left]) / 2

    def body_pos(self, d: Any, name: str) -> jax.Array:
        """The body frame's world position (3,): what Meta-World's ``get_body_com`` returns (gymnasium's
        ``get_body_com`` reads ``data.body(name).xpos``, the frame origin, despite its name)."""
        return d.xpos[self.names.body(name)]

    # --- observation ---------------------------------------------------------------------------------------------

    def current(self, d: Any) -> jax.Array:
        """The 18 numbers of one frame: hand position, gripper opening, objects' position+quaternion padded to 14."""
        hand = d.xpos[self.names.body("hand")]
        fingers = d.xpos[self.names.body("rightclaw")] - d.xpos[self.names.body("leftclaw")]
        opening = jnp.clip(jnp.linalg.norm(fingers) / 0.1, 0.0, 1.0)
        pos, quat = self.task.objects(self, d)  # (3 k,), (4 k,)
        objects = jnp.concatenate([pos.reshape(-1, 3), quat.reshape(-1, 4)], axis=1).ravel()  # (7 k,)
        objects = jnp.pad(objects, (0, 14 - objects.shape[0]))
        return jnp.concatenate([hand, opening[None], objects])

    def observe(self, current: jax.Array, prev: jax.Array, goal: jax.Array) -> jax.Array:
        """The clipped (39,) observation."""
        return jnp.clip(jnp.concatenate([current, prev, goal]), self.obs_low, self.obs_high)

    def outcome(
        self, d: Any, ps: SawyerState, action: jax.Array
    ) -> tuple[jax.Array, jax.Array, jax.Array, dict[str, jax.Array]]:
        """What a step that reached ``d`` (kinematics done) from ``ps`` with ``action`` yields: the current frame
        (18,), the observation (39,), the reward and the task's info."""
        current = self.current(d)
        obs = self.observe(current, ps.prev, ps.consts["target_pos"])
        reward, info = self.task.reward(self, d, obs, action, ps.consts)
        return current, obs, reward, info

    # --- Env -----------------------------------------------------------------------------------------------------

    @property
    def observation_size(self) -> int:
        return 39

    @property
    def action_size(self) -> int:
        return 4

    @property
    def backend(self) -> str:
        return "mjx-warp"

    def settled_state(self) -> SawyerState:
        """The state every reset starts from: the settled arm, the model's own body positions."""
        s = self.settled
        f32 = lambda x: jnp.asarray(x, jnp.float32)
        return SawyerState(
            qpos=f32(s["qpos"]),
            qvel=f32(s["qvel"]),
            qacc_warmstart=f32(s["qacc_warmstart"]),
            mocap_pos=f32(s["mocap_pos"]),
            mocap_quat=f32(s["mocap_quat"]),
            ctrl=f32(s["ctrl"]),
            body_pos=f32(self.mj_model.body_pos),
            prev=jnp.zeros(18, jnp.float32),
            succeeded=jnp.zeros((), jnp.float32),
            consts={"init_tcp": f32(s["init_tcp"])},
        )

    def state_from(self, ps: SawyerState) -> State:
        """The first ``State`` of an episode whose objects are placed: its observation repeats the current frame as
        the previous one (Meta-World's reset does the same)."""
        current = self.current(self.kinematics(ps))
        ps = ps.replace(prev=current)
        zero = jnp.zeros(())
        obs = self.observe(current, current, ps.consts["target_pos"])
        metrics = {"success": zero, "episode_success": zero}
        return State(pipeline_state=ps, obs=obs, reward=zero, done=zero, metrics=metrics, info={})

    def reset_obs(self, ps: SawyerState) -> jax.Array:
        """The reset observation of placed state ``ps`` (39,)."""
        return self.state_from(ps).obs

    def reset(self, rng: jax.Array) -> State:
        """A new episode: objects and goal placed from a random vector in the task's reset box."""
        return self.state_from(self.task.place(self, self.settled_state(), self.task.sample(rng)))

    def step(self, state: State, action: jax.Array) -> State:
        """One Meta-World step: mocap move, gripper ctrl, 5 physics steps, obs, reward and success."""
        from mujoco import mjx

        ps: SawyerState = state.pipeline_state
        delta = jnp.clip(action[:3], -1.0, 1.0) * ACTION_SCALE
        mocap_pos = jnp.clip(ps.mocap_pos + delta, np.asarray(self.task.mocap_low), np.asarray(self.task.mocap_high))
        mocap_quat = jnp.broadcast_to(jnp.asarray(MOCAP_QUAT, jnp.float32), ps.mocap_quat.shape)
        ps = ps.replace(mocap_pos=mocap_pos, mocap_quat=mocap_quat, ctrl=jnp.stack([action[3], -action[3]]))
        m, d = self.model(ps), self.data(ps)
        for _ in range(FRAME_SKIP):
            d = mjx.step(m, d)
        current, obs, reward, info = self.outcome(mjx.kinematics(m, d), ps, action)
        succeeded = jnp.maximum(ps.succeeded, info["success"])
        ps = ps.replace(qpos=d.qpos, qvel=d.qvel, qacc_warmstart=d.qacc_warmstart, prev=current, succeeded=succeeded)
        metrics = {**state.metrics, "success": info["success"], "episode_success": succeeded}
        return state.replace(pipeline_state=ps, obs=obs, reward=reward, metrics=metrics)
