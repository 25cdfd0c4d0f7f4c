"""assembly-v3: grasp a round nut by its wrench handle and drop it over a peg (``SawyerNutAssemblyEnvV3``, reward
version v2).

Random vector: nut position (3) then goal (3). The nut's box is a single point, (0, 0.6, 0.02), so only the goal
(the top of the peg) is random; Meta-World's reject rule (nut and goal closer than 0.1 in x-y) never fires there
(goal y >= 0.75) but is kept in ``valid``. Reset moves the nut's free joint to the nut position and the ``peg``
body to 5 cm below the goal (a row of ``SawyerState.body_pos``).

The observed object is the nut's ``RoundNut-8`` site (the middle of the wrench handle) with the ``RoundNut`` body's
quaternion (MuJoCo's w, x, y, z ``xquat``); the reward also reads the ``RoundNut`` site (the ring's centre), the
pads and the tcp, all current (after the step's kinematics).

Differences from Meta-World:

* its reset also sets the ``pegTop`` site's local position to the goal (a site of the peg, so its world position
  becomes ``peg + goal``); sites are not part of ``SawyerState`` and nothing reads that site (the goal observed
  and rewarded is ``_target_pos``), so it stays at the XML's (0, 0, 0.05) above the peg;
* the arm settle runs once with the peg at its XML position, Meta-World's with the peg already at the episode's
  position (from the first of its two ``reset_model`` calls): the peg (y >= 0.75) never touches the arm or the
  nut (ring within y < 0.67) during the settle, so the settled state is the same.

The peg is welded to the world, and MJX-Warp computes such static geoms' frames once, in ``make_data``, from the
XML: the moved peg collides where it is only if the env writes those frames from ``SawyerState.body_pos``.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mnse_jax.envs.metaworld.rewards import tolerance
from mnse_jax.envs.metaworld.task import Task, arm_caging_reward, move, set_free_joint_pos, snap_x_to_hand

WRENCH_HANDLE_LENGTH = 0.02
PEG_BELOW_GOAL = (0.0, 0.0, 0.05)
IDEAL_QUAT = (0.707, 0.0, 0.0, 0.707)
"""The laid-down wrench's quaternion (w, x, y, z) as Meta-World approximates it."""


def reward_quat(obs: jax.Array) -> jax.Array:
    """``_reward_quat``: 1 minus the distance of the observed nut quaternion from the laid-down one / 0.4, >= 0."""
    error = jnp.linalg.norm(obs[7:11] - jnp.asarray(IDEAL_QUAT))
    return jnp.maximum(1.0 - error / 0.4, 0.0)


def reward_pos(wrench_center: jax.Array, target: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``_reward_pos``: the in-place reward (a 3D funnel centred on the peg) and success (nut ring centred within
    2 cm of the peg in x-y and below its top)."""
    pos_error = target - wrench_center
    radius = jnp.linalg.norm(pos_error[:2])
    success = (radius < 0.02) & (pos_error[2] > 0.0)
    threshold = jnp.where(success, 0.02, 0.01)
    above = radius > threshold
    target_height = jnp.where(above, 0.02 * jnp.log(jnp.where(above, radius - threshold, 1.0)) + 0.2, 0.0)
    pos_error = pos_error.at[2].set(target_height - wrench_center[2])
    scale = jnp.array([1.0, 1.0, 3.0])
    lifted = (wrench_center[2] > 0.02) | (radius < threshold)
    placed = tolerance(jnp.linalg.norm(pos_error * scale), (0.0, 0.02), 0.4, "long_tail")
    return 0.1 * lifted.astype(jnp.float32) + 0.9 * placed, success


class Assembly(Task):
    """Random vector: nut position (3) then goal (3); rejected where they are < 0.1 apart in x-y (never, here)."""

    def valid(self, rand_vec: jax.Array) -> jax.Array:
        return jnp.linalg.norm(rand_vec[:2] - rand_vec[3:5]) >= 0.1

    def place(self, env: Any, state: Any, rand_vec: jax.Array) -> Any:
        obj_init_pos, target = rand_vec[:3], rand_vec[3:]
        state = set_free_joint_pos(env, state, "RoundNut", obj_init_pos)
        body_pos = state.body_pos.at[env.names.body("peg")].set(target - jnp.asarray(PEG_BELOW_GOAL))
        consts = {**state.consts, "obj_init_pos": obj_init_pos, "target_pos": target}
        return state.replace(body_pos=body_pos, consts=consts)

    def objects(self, env: Any, d: Any) -> tuple[jax.Array, jax.Array]:
        return d.site_xpos[env.names.site("RoundNut-8")], d.xquat[env.names.body("RoundNut")]

    def reward(
        self, env: Any, d: Any, obs: jax.Array, action: jax.Array, consts: dict[str, jax.Array]
    ) -> tuple[jax.Array, dict[str, jax.Array]]:
        hand, wrench = obs[:3], obs[4:7]
        wrench_center = d.site_xpos[env.names.site("RoundNut")]
        wrench_threshed = snap_x_to_hand(wrench, hand, WRENCH_HANDLE_LENGTH / 2.0)
        quat = reward_quat(obs)
        grab = arm_caging_reward(
            env,
            d,
            action,
            wrench_threshed,
            consts,
            obj_radius=0.015,
            pad_success_thresh=0.02,
            object_reach_radius=0.01,
            xz_thresh=0.01,
            medium_density=True,
        )
        in_place, success = reward_pos(wrench_center, consts["target_pos"])
        reward = jnp.where(success, 10.0, (2.0 * grab + 6.0 * in_place) * quat)
        info = {
            "success": success.astype(jnp.float32),
            "near_object": quat,
            "grasp_success": (grab >= 0.5).astype(jnp.float32),
            "grasp_reward": grab,
            "in_place_reward": in_place,
            "obj_to_target": jnp.zeros(()),
            "unscaled_reward": reward,
        }
        return reward, info

    def expert(self, obs: jax.Array) -> jax.Array:
        """``SawyerAssemblyV3Policy``: above the handle, down, grab, up to the peg's plane, over the peg, drop."""
        hand, wrench, peg = obs[:3], obs[4:7], obs[36:39]
        pos_wrench = wrench + jnp.array([-0.02, 0.0, 0.0])
        pos_peg = peg + jnp.array([0.12, 0.0, 0.14])
        off_wrench = jnp.linalg.norm(hand[:2] - pos_wrench[:2]) > 0.02
        desired = jnp.where(
            off_wrench,
            pos_wrench + jnp.array([0.0, 0.0, 0.1]),
            jnp.where(
                jnp.linalg.norm(hand[:2] - pos_peg[:2]) <= 0.02,
                pos_peg + jnp.array([0.0, 0.0, -0.2]),
                jnp.where(
                    jnp.abs(hand[2] - pos_wrench[2]) > 0.05,
                    pos_wrench + jnp.array([0.0, 0.0, 0.03]),
                    jnp.where(
                        jnp.abs(hand[2] - pos_peg[2]) > 0.04,
                        jnp.stack([hand[0], hand[1], pos_peg[2]]),
                        pos_peg,
                    ),
                ),
            ),
        )
        grab = jnp.where(off_wrench | (jnp.abs(hand[2] - pos_wrench[2]) > 0.12), 0.0, 0.6)
        return jnp.concatenate([move(hand, desired, p=10.0), grab[None]])


ASSEMBLY = Assembly(
    name="assembly",
    xml="sawyer_assembly_peg.xml",
    # Meta-World's hand_init_pos is float32: (0, 0.6, 0.2) rounded to float32.
    hand_init_pos=tuple(float(x) for x in np.asarray((0.0, 0.6, 0.2), np.float32)),
    rand_low=(0.0, 0.6, 0.02, -0.1, 0.75, 0.1),
    rand_high=(0.0, 0.6, 0.02, 0.1, 0.85, 0.1),
    goal_low=(-0.1, 0.75, 0.1),
    goal_high=(0.1, 0.85, 0.1),
    mocap_low=(-0.5, 0.40, 0.05),
    mocap_high=(0.5, 1.0, 0.5),
)
