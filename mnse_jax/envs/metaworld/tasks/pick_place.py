"""pick-place-v3: grasp a puck and carry it to a goal in the air (``SawyerPickPlaceEnvV3``, reward version v2)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from mnse_jax.envs.metaworld.rewards import hamacher_product, quat_from_matrix, tolerance
from mnse_jax.envs.metaworld.task import Task, move, set_free_joint_pos

TARGET_RADIUS = 0.05


class PickPlace(Task):
    """Random vector: object position (3) then goal (3); rejected where they are < 0.15 apart in x-y."""

    def valid(self, rand_vec: jax.Array) -> jax.Array:
        return jnp.linalg.norm(rand_vec[:2] - rand_vec[3:5]) >= 0.15

    def place(self, env: Any, state: Any, rand_vec: jax.Array) -> Any:
        obj_init_pos, target = rand_vec[:3], rand_vec[3:]
        state = set_free_joint_pos(env, state, "obj", obj_init_pos)
        return state.replace(consts={**state.consts, "obj_init_pos": obj_init_pos, "target_pos": target})

    def objects(self, env: Any, d: Any) -> tuple[jax.Array, jax.Array]:
        xmat = d.geom_xmat[env.names.geom("objGeom")].reshape(3, 3)
        return env.body_pos(d, "obj"), quat_from_matrix(xmat)

    def caging(self, env: Any, d: Any, action: jax.Array, obj: jax.Array, consts: dict[str, jax.Array]) -> jax.Array:
        """``SawyerPickPlaceEnvV3._gripper_caging_reward`` (its own version, not the base class's)."""
        pad_success_margin, x_z_success_margin, obj_radius = 0.05, 0.005, 0.015
        tcp = env.tcp_center(d)
        left_pad, right_pad = env.body_pos(d, "leftpad"), env.body_pos(d, "rightpad")
        # Meta-World's init_left_pad/init_right_pad are live views of the pads' positions: the current ones.
        right_margin = jnp.abs(jnp.abs(obj[1] - right_pad[1]) - pad_success_margin)
        left_margin = jnp.abs(jnp.abs(obj[1] - left_pad[1]) - pad_success_margin)
        bounds = (obj_radius, pad_success_margin)
        right = tolerance(obj[1] - right_pad[1], bounds, right_margin, "long_tail")
        left = tolerance(left_pad[1] - obj[1], bounds, left_margin, "long_tail")
        y_caging = hamacher_product(left, right)
        xz = jnp.array([0, 2])
        tcp_obj_xz = jnp.linalg.norm(tcp[xz] - obj[xz])
        xz_margin = jnp.linalg.norm(consts["obj_init_pos"][xz] - consts["init_tcp"][xz]) - x_z_success_margin
        x_z_caging = tolerance(tcp_obj_xz, (0.0, x_z_success_margin), xz_margin, "long_tail")
        gripper_closed = jnp.minimum(jnp.maximum(0.0, action[-1]), 1.0)
        caging = hamacher_product(y_caging, x_z_caging)
        gripping = jnp.where(caging > 0.97, gripper_closed, 0.0)
        return (hamacher_product(caging, gripping) + caging) / 2

    def reward(
        self, env: Any, d: Any, obs: jax.Array, action: jax.Array, consts: dict[str, jax.Array]
    ) -> tuple[jax.Array, dict[str, jax.Array]]:
        tcp, obj, tcp_opened, target = env.tcp_center(d), obs[4:7], obs[3], consts["target_pos"]
        obj_to_target = jnp.linalg.norm(obj - target)
        tcp_to_obj = jnp.linalg.norm(obj - tcp)
        in_place_margin = jnp.linalg.norm(consts["obj_init_pos"] - target)
        in_place = tolerance(obj_to_target, (0.0, TARGET_RADIUS), in_place_margin, "long_tail")
        object_grasped = self.caging(env, d, action, obj, consts)
        reward = hamacher_product(object_grasped, in_place)
        lifted = (tcp_to_obj < 0.02) & (tcp_opened > 0) & (obj[2] - 0.01 > consts["obj_init_pos"][2])
        reward = jnp.where(lifted, reward + 1.0 + 5.0 * in_place, reward)
        reward = jnp.where(obj_to_target < TARGET_RADIUS, 10.0, reward)
        info = {
            "success": (obj_to_target <= 0.07).astype(jnp.float32),
            "near_object": (tcp_to_obj <= 0.03).astype(jnp.float32),
            "grasp_reward": object_grasped,
            "in_place_reward": in_place,
            "obj_to_target": obj_to_target,
            "unscaled_reward": reward,
        }
        return reward, info

    def expert(self, obs: jax.Array) -> jax.Array:
        """``SawyerPickPlaceV3Policy``: above the puck, down, close the gripper, carry to the goal."""
        hand, opening, puck, goal = obs[:3], obs[3], obs[4:7], obs[36:39]
        target = puck + jnp.array([-0.005, 0.0, 0.0])
        desired = jnp.where(
            jnp.linalg.norm(hand[:2] - target[:2]) > 0.02,
            target + jnp.array([0.0, 0.0, 0.1]),
            jnp.where(
                (jnp.abs(hand[2] - target[2]) > 0.05) & (target[2] < 0.04),
                target + jnp.array([0.0, 0.0, 0.03]),
                jnp.where(opening > 0.73, hand, goal),
            ),
        )
        grab = jnp.where(jnp.linalg.norm(hand - puck) < 0.07, 1.0, 0.0)
        return jnp.concatenate([move(hand, desired, p=10.0), grab[None]])


PICK_PLACE = PickPlace(
    name="pick-place",
    xml="sawyer_pick_place_v3.xml",
    hand_init_pos=(0.0, 0.6, 0.2),
    rand_low=(-0.1, 0.6, 0.02, -0.1, 0.8, 0.05),
    rand_high=(0.1, 0.7, 0.02, 0.1, 0.9, 0.3),
    goal_low=(-0.1, 0.8, 0.05),
    goal_high=(0.1, 0.9, 0.3),
    mocap_low=(-0.5, 0.40, 0.05),
    mocap_high=(0.5, 1.0, 0.5),
)
