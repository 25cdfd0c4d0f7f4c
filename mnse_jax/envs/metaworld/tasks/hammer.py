"""hammer-v3: grasp a hammer and drive a nail into a box with it (``SawyerHammerEnvV3``, reward version v2).

Random vector: the hammer's position (3; z is always 0), no rejection rule. The box (holding the nail on its slide
joint and the ``goal`` site) is not randomized: Meta-World's reset sets ``model.body("box").pos`` to its XML value,
(0.24, 0.85, 0), and the goal is the ``goal`` site's position then (0.24, 0.74, 0.11), read here from the kinematics
of the placed state. The hammer is moved by its free joint's position only (velocities zeroed); its orientation
stays what the arm settle left (the hammer falls and rests on the table while the arm settles; the arm, 0.2 m away
in y, never touches it, so the settle does not depend on the random vector).

Observed objects: the ``hammer`` and ``nail_link`` body frames and their ``xquat`` (MuJoCo's w, x, y, z order, as
Meta-World reads ``data.body(...).xquat``). The v2 reward reads only the observation, the pads and tcp centre (the
base class's caging reward, current positions) and the ``NailSlideJoint`` position (success: the nail driven in
more than 0.09); the ``HammerHead``/``HammerHandle`` geoms, the ``nailHead`` site and the constants ``heightTarget``,
``maxHammerDist`` and the like belong to the v1 reward, which is not ported. ``grasp_success`` is the threshold
``grasp_reward >= 0.5`` here (no contact forces), so it is in the info; ``obj_to_target`` is always 0 as in
Meta-World.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from mnse_jax.envs.metaworld.rewards import tolerance
from mnse_jax.envs.metaworld.task import Task, arm_caging_reward, move, set_free_joint_pos, snap_x_to_hand

HAMMER_HANDLE_LENGTH = 0.14
BOX_POS = (0.24, 0.85, 0.0)
"""``reset_model`` sets the box body here (its XML position)."""
HEAD_OFFSET = (0.16, 0.06, 0.0)
"""The hammer head's position relative to the hammer body, as the v2 reward approximates it."""
NAIL_DRIVEN = 0.09
"""Success: the nail's slide joint beyond this."""


class Hammer(Task):
    """Random vector: the hammer position (3); every vector is valid."""

    def place(self, env: Any, state: Any, rand_vec: jax.Array) -> Any:
        body_pos = state.body_pos.at[env.names.body("box")].set(jnp.asarray(BOX_POS, state.body_pos.dtype))
        state = set_free_joint_pos(env, state.replace(body_pos=body_pos), "hammerbody", rand_vec)
        target = env.kinematics(state).site_xpos[env.names.site("goal")]  # the box is static: not moved by physics
        return state.replace(consts={**state.consts, "obj_init_pos": rand_vec, "target_pos": target})

    def objects(self, env: Any, d: Any) -> tuple[jax.Array, jax.Array]:
        hammer, nail = env.names.body("hammer"), env.names.body("nail_link")
        return jnp.concatenate([d.xpos[hammer], d.xpos[nail]]), jnp.concatenate([d.xquat[hammer], d.xquat[nail]])

    def reward(
        self, env: Any, d: Any, obs: jax.Array, action: jax.Array, consts: dict[str, jax.Array]
    ) -> tuple[jax.Array, dict[str, jax.Array]]:
        hand, hammer = obs[:3], obs[4:7]
        hammer_head = hammer + jnp.asarray(HEAD_OFFSET)
        hammer_threshed = snap_x_to_hand(hammer, hand, HAMMER_HANDLE_LENGTH / 2)
        # _reward_quat: the hammer lying flat has quaternion (1, 0, 0, 0).
        reward_quat = jnp.maximum(1.0 - jnp.linalg.norm(obs[7:11] - jnp.array([1.0, 0.0, 0.0, 0.0])) / 0.4, 0.0)
        reward_grab = arm_caging_reward(
            env,
            d,
            action,
            hammer_threshed,
            consts,
            obj_radius=0.015,
            pad_success_thresh=0.02,
            object_reach_radius=0.01,
            xz_thresh=0.01,
            high_density=True,
        )
        # _reward_pos: 0.1 for lifting the head at all, 0.9 for bringing it to the goal.
        head_to_goal = jnp.linalg.norm(consts["target_pos"] - hammer_head)
        lifted = (hammer_head[2] > 0.02).astype(jnp.float32)
        reward_in_place = 0.1 * lifted + 0.9 * tolerance(head_to_goal, (0.0, 0.02), 0.2, "long_tail")
        reward = (2.0 * reward_grab + 6.0 * reward_in_place) * reward_quat
        success = d.qpos[env.names.joint_qpos("NailSlideJoint")] > NAIL_DRIVEN
        reward = jnp.where(success & (reward > 5.0), 10.0, reward)
        info = {
            "success": success.astype(jnp.float32),
            "near_object": reward_quat,
            "grasp_success": (reward_grab >= 0.5).astype(jnp.float32),
            "grasp_reward": reward_grab,
            "in_place_reward": reward_in_place,
            "obj_to_target": jnp.zeros(()),
            "unscaled_reward": reward,
        }
        return reward, info

    def expert(self, obs: jax.Array) -> jax.Array:
        """``SawyerHammerV3Policy``: above the handle, down, grip, swing over to the nail's plane, push to the nail."""
        hand = obs[:3]
        puck = obs[4:7] + jnp.array([-0.04, 0.0, -0.01])
        goal = jnp.array([0.24, 0.71, 0.11]) + jnp.array([-0.19, 0.0, 0.05])
        xz = jnp.array([0, 2])
        far_xy = jnp.linalg.norm(hand[:2] - puck[:2]) > 0.04
        desired = jnp.where(
            far_xy,
            puck + jnp.array([0.0, 0.0, 0.1]),
            jnp.where(
                (jnp.abs(hand[2] - puck[2]) > 0.05) & (puck[2] < 0.03),
                puck + jnp.array([0.0, 0.0, 0.03]),
                jnp.where(
                    jnp.linalg.norm(hand[xz] - goal[xz]) > 0.02,
                    jnp.stack([goal[0], hand[1], goal[2]]),
                    goal,
                ),
            ),
        )
        grab = jnp.where(far_xy | (jnp.abs(hand[2] - puck[2]) > 0.1), 0.0, 0.8)
        return jnp.concatenate([move(hand, desired, p=10.0), grab[None]])


HAMMER = Hammer(
    name="hammer",
    xml="sawyer_hammer.xml",
    hand_init_pos=(0.0, 0.4, 0.2),
    rand_low=(-0.1, 0.4, 0.0),
    rand_high=(0.1, 0.5, 0.0),
    goal_low=(0.2399, 0.7399, 0.109),
    goal_high=(0.2401, 0.7401, 0.111),
    mocap_low=(-0.5, 0.40, 0.05),
    mocap_high=(0.5, 1.0, 0.5),
)
