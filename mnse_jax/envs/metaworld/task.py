"""What a Meta-World task supplies to ``SawyerEnv``: its model, reset box, placement, objects and reward."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mnse_jax.envs.metaworld.rewards import gripper_caging_reward

RESAMPLES = 16
"""Candidates drawn per reset where a task rejects some random vectors (``Task.valid``); the first valid one is
used. Meta-World redraws until one is valid; with these tasks' rules the chance that all 16 fail is below 1e-9."""


@dataclass(frozen=True)
class Task:
    """One Meta-World v3 task; subclasses implement ``place``, ``objects`` and ``reward`` (pure JAX).

    Boxes are Meta-World's: ``rand_low``/``rand_high`` its ``_random_reset_space`` (the random vector of a reset),
    ``goal_low``/``goal_high`` its ``goal_space`` (also the goal's observation bounds), ``mocap_low``/``mocap_high``
    the mocap clip box (Meta-World's ``hand_low``/``hand_high`` unless the task sets mocap bounds).
    """

    name: str
    xml: str
    hand_init_pos: tuple[float, float, float]
    rand_low: tuple[float, ...]
    rand_high: tuple[float, ...]
    goal_low: tuple[float, float, float]
    goal_high: tuple[float, float, float]
    mocap_low: tuple[float, float, float]
    mocap_high: tuple[float, float, float]
    max_path_length: int = 500
    metaworld_attrs: tuple[tuple[str, str], ...] = (
        ("obj_init_pos", "obj_init_pos"),
        ("target_pos", "_target_pos"),
        ("init_tcp", "init_tcp"),
    )
    """``(consts key, Meta-World attribute)``: the per-episode values ``place`` sets and the attribute of Meta-World's
    env each mirrors (the parity tests compare them)."""

    def valid(self, rand_vec: jax.Array) -> jax.Array:
        """Whether Meta-World's reset accepts ``rand_vec`` (a () bool); every vector unless a task says otherwise."""
        return jnp.asarray(True)

    def sample(self, key: jax.Array) -> jax.Array:
        """A random vector, uniform in the reset box, redrawn (``RESAMPLES`` candidates) where ``valid`` rejects it."""
        low, high = np.asarray(self.rand_low, np.float32), np.asarray(self.rand_high, np.float32)
        candidates = jax.random.uniform(key, (RESAMPLES, low.size), minval=low, maxval=high)
        ok = jax.vmap(self.valid)(candidates)
        return candidates[jnp.argmax(ok)]  # the first valid one (the first of all if none is)

    def place(self, env: Any, state: Any, rand_vec: jax.Array) -> Any:
        """``state`` (the settled arm) with objects and goal placed from ``rand_vec``; sets ``consts["target_pos"]``
        and whatever else ``reward`` reads."""
        raise NotImplementedError

    def objects(self, env: Any, d: Any) -> tuple[jax.Array, jax.Array]:
        """The observed objects: positions (3 k,) and quaternions (4 k,), k <= 2."""
        raise NotImplementedError

    def reward(
        self, env: Any, d: Any, obs: jax.Array, action: jax.Array, consts: dict[str, jax.Array]
    ) -> tuple[jax.Array, dict[str, jax.Array]]:
        """Meta-World's v2 dense reward of the step that reached ``d`` (kinematics done), and its info (floats,
        ``success`` among them)."""
        raise NotImplementedError

    def expert(self, obs: jax.Array) -> jax.Array:
        """Meta-World's scripted policy for the task (``metaworld.policies``), in JAX: (39,) obs -> (4,) action."""
        raise NotImplementedError


def move(from_xyz: jax.Array, to_xyz: jax.Array, p: float) -> jax.Array:
    """``metaworld.policies.policy.move``: a proportional step toward ``to_xyz`` (the env clips it to [-1, 1])."""
    return p * (to_xyz - from_xyz)


def arm_caging_reward(
    env: Any, d: Any, action: jax.Array, obj: jax.Array, consts: dict[str, jax.Array], **params: Any
) -> jax.Array:
    """``gripper_caging_reward`` of ``obj`` with the pads and fingers read from ``d`` and the episode's initial
    object and tcp positions from ``consts``; ``params`` are the task's radii, thresholds and density flags."""
    return gripper_caging_reward(
        action,
        obj,
        left_pad=env.body_pos(d, "leftpad"),
        right_pad=env.body_pos(d, "rightpad"),
        tcp=env.tcp_center(d),
        obj_init_pos=consts["obj_init_pos"],
        init_tcp=consts["init_tcp"],
        **params,
    )


def snap_x_to_hand(obj: jax.Array, hand: jax.Array, half_length: float) -> jax.Array:
    """``obj`` with its x set to the hand's where they are within ``half_length``: the caging reward treats the object
    as a sphere, and a long handle (hammer, wrench) counts as caged anywhere along it."""
    return obj.at[0].set(jnp.where(jnp.abs(obj[0] - hand[0]) < half_length, hand[0], obj[0]))


def set_free_joint_pos(env: Any, state: Any, body: str, pos: jax.Array) -> Any:
    """``_set_obj_xyz`` generalized: the free joint of ``body`` (named or not) at ``pos``, its 6 velocities zeroed
    and its quaternion kept (Meta-World hard-codes qpos[9:12] / qvel[9:15], this joint's addresses)."""
    model = env.mj_model
    joint = int(model.body_jntadr[env.names.body(body)])
    if joint < 0 or model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_FREE:
        raise ValueError(f"body {body!r} has no free joint")
    qadr, vadr = int(model.jnt_qposadr[joint]), int(model.jnt_dofadr[joint])
    qpos = state.qpos.at[qadr : qadr + 3].set(pos)
    qvel = state.qvel.at[vadr : vadr + 6].set(0.0)
    return state.replace(qpos=qpos, qvel=qvel)
