"""door-open-v3: pull a hinged door open by its handle (``SawyerDoorEnvV3``, reward version v2).

Random vector (3): the door body's position (``model.body("door").pos``, Meta-World's ``obj_init_pos``), with no
rejection rule; the goal is that position + (-0.3, -0.45, 0). Reset moves the door body (``SawyerState.body_pos``)
and closes the door (``doorjoint`` qpos and qvel zeroed, Meta-World's ``_set_obj_xyz(0)``). The observed object is
the ``handle`` geom: its position and, from its frame, scipy's (x, y, z, w) quaternion. The reward reads the
clipped observation (hand and handle) and the door hinge angle now; success is the handle's x within 0.08 of the
goal's.

Differences from Meta-World: the ``goal`` site is not moved (it is only drawn, never read); ``objHeight``,
``maxPullDist`` and ``target_reward`` are not kept (only the v1 reward reads them). The arm settle does not touch
the door (the handle is >= 0.2 m from the hand), so it does not depend on the random vector. The door's frame (the
``doorlockB`` safe) is welded to the world, so its collision boxes are static geoms, whose positions MJX-Warp's
kinematics never updates (only ``make_data`` sets them): they must be moved with ``body_pos``, or the door hinge
starts inside the frame and is pushed open on its own.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from mnse_jax.envs.metaworld.rewards import hamacher_product, quat_from_matrix, tolerance
from mnse_jax.envs.metaworld.task import Task, move

GOAL_OFFSET = (-0.3, -0.45, 0.0)
SUCCESS_X = 0.08
FUNNEL_RADIUS = 0.12


class DoorOpen(Task):
    """Random vector: the door body's position (3); every vector is accepted."""

    def place(self, env: Any, state: Any, rand_vec: jax.Array) -> Any:
        obj_init_pos = rand_vec
        target = obj_init_pos + jnp.asarray(GOAL_OFFSET, obj_init_pos.dtype)
        body_pos = state.body_pos.at[env.names.body("door")].set(obj_init_pos)
        qpos = state.qpos.at[env.names.joint_qpos("doorjoint")].set(0.0)
        qvel = state.qvel.at[env.names.joint_dof("doorjoint")].set(0.0)
        consts = {**state.consts, "obj_init_pos": obj_init_pos, "target_pos": target}
        return state.replace(qpos=qpos, qvel=qvel, body_pos=body_pos, consts=consts)

    def objects(self, env: Any, d: Any) -> tuple[jax.Array, jax.Array]:
        handle = env.names.geom("handle")
        return d.geom_xpos[handle], quat_from_matrix(d.geom_xmat[handle].reshape(3, 3))

    @staticmethod
    def reward_pos(obs: jax.Array, theta: jax.Array) -> tuple[jax.Array, jax.Array]:
        """``SawyerDoorEnvV3._reward_pos``: (ready to open, opened)."""
        hand = obs[:3]
        door = obs[4:7] + jnp.array([-0.05, 0.0, 0.0])
        # A funnel centred on the handle keeps the hand above a "floor" until it is close.
        radius = jnp.linalg.norm(hand[:2] - door[:2])
        outside = radius > FUNNEL_RADIUS
        floor = jnp.where(outside, 0.04 * jnp.log(jnp.where(outside, radius - FUNNEL_RADIUS, 1.0)) + 0.4, 0.0)
        above_floor = jnp.where(
            hand[2] >= floor, 1.0, tolerance(floor - hand[2], (0.0, 0.01), floor / 2.0, "long_tail")
        )
        to_grip = jnp.linalg.norm(hand - door - jnp.array([0.05, 0.03, -0.01]))
        in_place = tolerance(to_grip, (0.0, FUNNEL_RADIUS / 2.0), 0.5, "long_tail")
        ready_to_open = hamacher_product(above_floor, in_place)
        door_angle = -theta
        opened = 0.2 * (theta < -jnp.pi / 90.0) + 0.8 * tolerance(
            jnp.pi / 2.0 + jnp.pi / 6 - door_angle, (0.0, 0.5), jnp.pi / 3.0, "long_tail"
        )
        return ready_to_open, opened

    def reward(
        self, env: Any, d: Any, obs: jax.Array, action: jax.Array, consts: dict[str, jax.Array]
    ) -> tuple[jax.Array, dict[str, jax.Array]]:
        theta = d.qpos[env.names.joint_qpos("doorjoint")]
        grab = (jnp.clip(action[3], -1.0, 1.0) + 1.0) / 2.0
        ready, opened = self.reward_pos(obs, theta)
        reward = 2.0 * hamacher_product(ready, grab) + 8.0 * opened
        success = jnp.abs(obs[4] - consts["target_pos"][0]) <= SUCCESS_X
        reward = jnp.where(success, 10.0, reward)
        info = {
            "success": success.astype(jnp.float32),
            "near_object": ready,
            "grasp_success": (grab >= 0.5).astype(jnp.float32),
            "grasp_reward": grab,
            "in_place_reward": opened,
            "obj_to_target": jnp.zeros(()),
            "unscaled_reward": reward,
        }
        return reward, info

    def expert(self, obs: jax.Array) -> jax.Array:
        """``SawyerDoorOpenV3Policy``: above the handle's front edge, down beside it, then push toward it."""
        hand = obs[:3]
        door = obs[4:7] + jnp.array([-0.05, 0.0, 0.0])
        desired = jnp.where(
            jnp.linalg.norm(hand[:2] - door[:2]) > 0.12,
            door + jnp.array([0.06, 0.02, 0.2]),
            jnp.where(jnp.abs(hand[2] - door[2]) > 0.04, door + jnp.array([0.06, 0.02, 0.0]), door),
        )
        return jnp.concatenate([move(hand, desired, p=25.0), jnp.ones(1)])


DOOR_OPEN = DoorOpen(
    name="door-open",
    xml="sawyer_door_pull.xml",
    hand_init_pos=(0.0, 0.6, 0.2),
    rand_low=(0.0, 0.85, 0.15),
    rand_high=(0.1, 0.95, 0.15),
    goal_low=(-0.3, 0.4, 0.1499),
    goal_high=(-0.2, 0.5, 0.1501),
    mocap_low=(-0.5, 0.40, 0.05),
    mocap_high=(0.5, 1.0, 0.5),
)
