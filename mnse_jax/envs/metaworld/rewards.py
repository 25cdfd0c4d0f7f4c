"""Meta-World's reward helpers in JAX: ``tolerance`` (long-tail sigmoid), ``hamacher_product`` and the caging reward.

Ports of ``metaworld.utils.reward_utils`` and ``SawyerXYZEnv._gripper_caging_reward`` (Meta-World 3.1.1) to
jittable functions of arrays: the Python branches of the originals (``margin == 0``, ``caging > 0.97``) become
``jnp.where``. ``quat_from_matrix`` reproduces ``scipy.spatial.transform.Rotation.from_matrix(m).as_quat()``
(x, y, z, w order and scipy's choice of sign), which the pick-place observation uses.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

DEFAULT_VALUE_AT_MARGIN = 0.1


def long_tail(x: jax.Array, value_at_1: float) -> jax.Array:
    """dm_control's "long_tail" sigmoid: 1 at x = 0, ``value_at_1`` at |x| = 1."""
    scale = (1.0 / value_at_1 - 1.0) ** 0.5
    return 1.0 / ((x * scale) ** 2 + 1.0)


def gaussian(x: jax.Array, value_at_1: float) -> jax.Array:
    """dm_control's "gaussian" sigmoid: 1 at x = 0, ``value_at_1`` at |x| = 1."""
    scale = (-2.0 * jnp.log(value_at_1)) ** 0.5
    return jnp.exp(-0.5 * (x * scale) ** 2)


SIGMOIDS = {"long_tail": long_tail, "gaussian": gaussian}


def tolerance(
    x: jax.Array,
    bounds: tuple[float, float] | tuple[jax.Array, jax.Array] = (0.0, 0.0),
    margin: float | jax.Array = 0.0,
    sigmoid: str = "gaussian",
    value_at_margin: float = DEFAULT_VALUE_AT_MARGIN,
) -> jax.Array:
    """1 inside ``bounds``, falling off as ``sigmoid`` over ``margin`` outside (0 outside when ``margin == 0``)."""
    if sigmoid not in SIGMOIDS:
        raise ValueError(f"sigmoid={sigmoid!r} is not allowed; allowed: {', '.join(SIGMOIDS)}")
    lower, upper = bounds
    x = jnp.asarray(x)
    in_bounds = (lower <= x) & (x <= upper)
    safe_margin = jnp.where(margin == 0, 1.0, margin)
    d = jnp.where(x < lower, lower - x, x - upper) / safe_margin
    outside = jnp.where(margin == 0, 0.0, SIGMOIDS[sigmoid](d, value_at_margin))
    return jnp.where(in_bounds, 1.0, outside)


def hamacher_product(a: jax.Array, b: jax.Array) -> jax.Array:
    """The Hamacher t-norm a b / (a + b - a b), 0 where a + b = 0 (both in [0, 1])."""
    denominator = a + b - a * b
    return jnp.where(denominator > 0, a * b / jnp.where(denominator > 0, denominator, 1.0), 0.0)


def quat_from_matrix(mat: jax.Array) -> jax.Array:
    """(x, y, z, w) unit quaternion of rotation matrix ``mat`` (3, 3), as scipy's ``Rotation.from_matrix`` gives it.

    scipy picks the largest of (m00, m11, m22, trace) to build the quaternion from, then normalizes; the sign
    follows from that choice (no canonicalization), and so it does here.
    """
    m = mat
    decision = jnp.array([m[0, 0], m[1, 1], m[2, 2], m[0, 0] + m[1, 1] + m[2, 2]])
    choice = jnp.argmax(decision)
    # choice i in (0, 1, 2): q[i] = 1 - trace + 2 m_ii, q[j] = m_ji + m_ij, q[k] = m_ki + m_ik, w = m_kj - m_jk.
    q_diag = []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        q = [0.0, 0.0, 0.0, 0.0]
        q[i] = 1.0 - decision[3] + 2.0 * m[i, i]
        q[j] = m[j, i] + m[i, j]
        q[k] = m[k, i] + m[i, k]
        q[3] = m[k, j] - m[j, k]
        q_diag.append(jnp.stack(q))
    q_trace = jnp.stack([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], 1.0 + decision[3]])
    quat = jnp.stack([*q_diag, q_trace])[choice]
    return quat / jnp.linalg.norm(quat)


def gripper_caging_reward(
    action: jax.Array,
    obj_pos: jax.Array,
    *,
    left_pad: jax.Array,
    right_pad: jax.Array,
    tcp: jax.Array,
    obj_init_pos: jax.Array,
    init_tcp: jax.Array,
    obj_radius: float,
    pad_success_thresh: float,
    object_reach_radius: float,
    xz_thresh: float,
    desired_gripper_effort: float = 1.0,
    high_density: bool = False,
    medium_density: bool = False,
) -> jax.Array:
    """``SawyerXYZEnv._gripper_caging_reward``: reward for caging ``obj_pos`` between the pads and closing on it.

    ``left_pad``/``right_pad`` are the pads' body COMs now, ``tcp`` the centre of the fingers now; ``obj_init_pos``
    and ``init_tcp`` are the episode's initial object position and tcp centre.
    """
    if high_density and medium_density:
        raise ValueError("high_density and medium_density cannot both be set")
    pad_y_lr = jnp.stack([left_pad[1], right_pad[1]])
    pad_to_obj_lr = jnp.abs(pad_y_lr - obj_pos[1])
    pad_to_objinit_lr = jnp.abs(pad_y_lr - obj_init_pos[1])
    caging_lr_margin = jnp.abs(pad_to_objinit_lr - pad_success_thresh)
    caging_lr = [
        tolerance(pad_to_obj_lr[i], (obj_radius, pad_success_thresh), caging_lr_margin[i], "long_tail")
        for i in range(2)
    ]
    caging_y = hamacher_product(*caging_lr)

    xz = jnp.array([0, 2])
    caging_xz_margin = jnp.linalg.norm(obj_init_pos[xz] - init_tcp[xz]) - xz_thresh
    caging_xz = tolerance(jnp.linalg.norm(tcp[xz] - obj_pos[xz]), (0.0, xz_thresh), caging_xz_margin, "long_tail")

    gripper_closed = jnp.minimum(jnp.maximum(0.0, action[-1]), desired_gripper_effort) / desired_gripper_effort
    caging = hamacher_product(caging_y, caging_xz)
    gripping = jnp.where(caging > 0.97, gripper_closed, 0.0)
    caging_and_gripping = hamacher_product(caging, gripping)
    if high_density:
        caging_and_gripping = (caging_and_gripping + caging) / 2
    if medium_density:
        tcp_to_obj = jnp.linalg.norm(obj_pos - tcp)
        tcp_to_obj_init = jnp.linalg.norm(obj_init_pos - init_tcp)
        reach_margin = jnp.abs(tcp_to_obj_init - object_reach_radius)
        reach = tolerance(tcp_to_obj, (0.0, object_reach_radius), reach_margin, "long_tail")
        caging_and_gripping = (caging_and_gripping + reach) / 2
    return caging_and_gripping
