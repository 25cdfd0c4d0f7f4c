"""Host-side model work for the Sawyer envs: loading the XML, name lookups, the arm settle, static geoms.

Everything here runs once per env, with MuJoCo's C library or numpy, when ``SawyerEnv`` is built.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

ASSETS = Path(__file__).parent / "assets"
FRAME_SKIP = 5
MOCAP_QUAT = (1.0, 0.0, 1.0, 0.0)
WELD_DATA = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0)
"""``reset_mocap_welds``: the mocap weld's anchor, relative pose and torque scale (the first 11 of 12 entries)."""
SETTLE_STEPS = 50
NJMAX = 128
"""Constraint rows per world (contacts with an elliptic cone, the mocap weld, joint limits)."""


class Names:
    """Name -> id lookups on a MuJoCo model (ids are Python ints, fixed when the env is built)."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model

    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(self.model, kind, name)
        if i < 0:
            raise ValueError(f"{kind.name} {name!r} not found in the model")
        return int(i)

    def body(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_BODY, name)

    def site(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_SITE, name)

    def geom(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_GEOM, name)

    def joint_qpos(self, name: str) -> int:
        """qpos address of joint ``name``."""
        return int(self.model.jnt_qposadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, name)])

    def joint_dof(self, name: str) -> int:
        """qvel address of joint ``name``."""
        return int(self.model.jnt_dofadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, name)])


def load_model(xml: str) -> mujoco.MjModel:
    """The task's MuJoCo model with Meta-World's mocap weld setting (``reset_mocap_welds``)."""
    model = mujoco.MjModel.from_xml_path(str(ASSETS / "sawyer_xyz" / xml))
    for i in range(model.neq):
        if model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
            model.eq_data[i, : len(WELD_DATA)] = WELD_DATA
    return model


def settle(model: mujoco.MjModel, hand_init_pos: np.ndarray) -> dict[str, np.ndarray]:
    """``_reset_hand`` on the host: 50 x 5 steps from the model's initial state with the mocap held at the hand's
    initial position and the gripper open; the state afterwards, and the finger/pad positions as Meta-World reads
    it right after (the tcp centre from the last step's kinematics, before a forward pass)."""
    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    names = Names(model)
    for _ in range(SETTLE_STEPS):
        data.mocap_pos[0] = hand_init_pos
        data.mocap_quat[0] = MOCAP_QUAT
        data.ctrl[:] = (-1.0, 1.0)
        mujoco.mj_step(model, data, nstep=FRAME_SKIP)
        mujoco.mj_rnePostConstraint(model, data)
    tcp = (data.site_xpos[names.site("rightEndEffector")] + data.site_xpos[names.site("leftEndEffector")]) / 2
    return {
        "qpos": data.qpos.copy(),
        "qvel": data.qvel.copy(),
        "qacc_warmstart": data.qacc_warmstart.copy(),
        "mocap_pos": data.mocap_pos.copy(),
        "mocap_quat": data.mocap_quat.copy(),
        "ctrl": data.ctrl.copy(),
        "init_tcp": tcp,
    }


def static_geom_shift(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """The geoms on bodies welded to the world (not mocap), and the map from a change of ``body_pos`` to their
    change of world position: (G,) ids and (G, nbody, 3, 3) with ``shift_g = sum_b A[g, b] (body_pos - body_pos0)_b``.

    MJX-Warp computes these geoms' frames once, in ``make_data``, and its kinematics never updates them; a reset
    that moves such a body (door-open's door, assembly's peg) must move its collision geoms too. Body rotations are
    never changed, so the map is linear: each ancestor's offset, rotated by its parent's fixed frame.
    """
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    static = [
        g
        for g in range(model.ngeom)
        if model.body_weldid[model.geom_bodyid[g]] == 0
        and model.body_mocapid[model.body_rootid[model.geom_bodyid[g]]] < 0
    ]
    shift = np.zeros((len(static), model.nbody, 3, 3))
    for i, g in enumerate(static):
        b = int(model.geom_bodyid[g])
        while b != 0:
            shift[i, b] = data.xmat[model.body_parentid[b]].reshape(3, 3)
            b = int(model.body_parentid[b])
    return np.asarray(static, np.int32), shift


def data_template(model: mujoco.MjModel, naconmax: int) -> Any:
    """A Warp ``Data`` builder: large uniform buffers (the contact slots) become ``jnp.full`` at trace time instead
    of multi-megabyte constants in the program."""
    from mujoco import mjx

    template = mjx.make_data(model, impl="warp", naconmax=naconmax, njmax=NJMAX)
    leaves, treedef = jax.tree.flatten(template)
    host = [np.asarray(x) for x in leaves]
    uniform = [x.size > 4096 and bool(np.all(x == x.flat[0])) for x in host]

    def build() -> Any:
        new = [
            jnp.full(x.shape, x.flat[0], x.dtype) if u else jnp.asarray(x) for x, u in zip(host, uniform, strict=True)
        ]
        return jax.tree.unflatten(treedef, new)

    return build
