"""Where the control cost is charged: on the actuator output y (the env's own behaviour) or on the policy action u.

Every physics env of the registry charges ``w * sum(c(action)^2)`` on the action it receives, which behind an
``ActuatorWrapper`` is the actuator output y. ``ctrl_cost_on="u"`` keeps the dynamics (the env still receives y)
and replaces that term by the same formula on the commanded action u = clip(policy action, -1, 1):

    reward_u = reward_y + cost(y) - cost(u).

Brax 0.14.2's terms (``brax/envs/<env>.py``, ``step``): ant ``0.5 * sum(a^2)``; halfcheetah ``0.1 * sum(a^2)``;
hopper and walker2d ``1e-3 * sum(a^2)``; humanoid ``0.1 * sum(a'^2)`` on the action rescaled to the actuators'
ctrl_range, a' = (a + 1) (hi - lo) / 2 + lo (hi = -lo = 0.4 for every motor). pointmass and onestep have no
control cost: the option is accepted there and changes nothing. docs/environments.md gives the evidence.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp

if TYPE_CHECKING:
    from brax.envs.base import Env

CTRL_COST_ON: tuple[str, ...] = ("y", "u")
RESCALED: tuple[str, ...] = ("humanoid",)  # envs whose cost is on the action rescaled to ctrl_range
# The env's metric that reports -cost, per env (corrected too, so logged reward parts stay consistent).
METRIC: dict[str, str] = {"humanoid": "reward_quadctrl"}


class CtrlCost(NamedTuple):
    """cost(a) = weight * sum(((a + 1) (hi - lo) / 2 + lo)^2); lo = -1, hi = 1 is the plain sum of squares."""

    weight: float
    lo: jax.Array | float = -1.0  # (act_dim,) or scalar
    hi: jax.Array | float = 1.0


def check_ctrl_cost_on(value: str) -> None:
    """Raise ValueError unless ``value`` is one of CTRL_COST_ON."""
    if not isinstance(value, str) or value not in CTRL_COST_ON:
        raise ValueError(f"ctrl_cost_on={value!r} is not one of {CTRL_COST_ON}")


def ctrl_cost(action: jax.Array, cost: CtrlCost) -> jax.Array:
    """The env's control cost of ``action`` (..., act_dim). (...,)."""
    scaled = (action + 1.0) * (cost.hi - cost.lo) * 0.5 + cost.lo
    return cost.weight * jnp.sum(jnp.square(scaled), axis=-1)


def reward_correction(u: jax.Array, y: jax.Array, cost: CtrlCost) -> jax.Array:
    """reward_u - reward_y = cost(y) - cost(u). (...,)."""
    return ctrl_cost(y, cost) - ctrl_cost(u, cost)


def cost_of(name: str, env: Env) -> CtrlCost | None:
    """The control cost of the unwrapped Brax env ``env`` named ``name``, read from the instance; None if none."""
    weight = getattr(env, "_ctrl_cost_weight", None)
    if weight is None:
        return None
    if name in RESCALED:
        rng = env.sys.actuator.ctrl_range  # (act_dim, 2)
        return CtrlCost(float(weight), jnp.asarray(rng[:, 0]), jnp.asarray(rng[:, 1]))
    return CtrlCost(float(weight))
