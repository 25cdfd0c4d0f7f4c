"""The Brax wrappers that put an action transform in front of an env: the actuator (`ActuatorWrapper`), the oracle
map (`OracleMapWrapper`) and the control cost charged on the policy action (`CtrlCostOnU`).

Each `step` applies a pure function of `envs.actuators` or `envs.ctrl_cost` to the action or the reward; the maps
themselves import no Brax, so the configuration can read the actuator kinds without it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mnse_jax.envs import eap_state
from mnse_jax.envs.actuators import (
    OUTPUT,
    apply_actuator,
    check_eap,
    check_kind,
    oracle_map,
    redundant_mask,
)
from mnse_jax.envs.brax_base import Env, State, Wrapper
from mnse_jax.envs.ctrl_cost import METRIC, CtrlCost, check_ctrl_cost_on, cost_of, reward_correction

__all__ = ["ActuatorWrapper", "CtrlCostOnU", "OracleMapWrapper", "place_ctrl_cost"]


class ActuatorWrapper(Wrapper):
    """Applies ``apply_actuator(clip(u, -1, 1), eap, kind)`` to every action before the inner step.

    ``state.info["redundant_fraction"]`` (float32 scalar per env) is the share of action components in
    the redundant region on the last step; reset sets it to 0.0 so the pytree structure never changes.
    The inner env (and so its control cost) sees the actuator output y, i.e. the effort really applied. A state
    whose info has the key ``OUTPUT`` ("actuator_output") gets y there on the step, for a wrapper that needs it.

    ``eap_in_state=True`` makes the EAP a traced value of the env state instead of a compile-time constant:
    reset stores ``info["eap"]`` (float32 scalar, ``eap`` until someone overwrites it, as the trainer does for
    each run of an ``eaps`` sweep) and every step reads it from there (``eap_of``), so one traced program serves
    any EAP. The default (False) keeps the EAP a constant: no key in the state, the same numbers.
    """

    def __init__(self, env: Env, kind: str, eap: float, eap_in_state: bool = False) -> None:
        super().__init__(env)
        check_kind(kind)
        check_eap(eap)
        self.kind = kind
        self.eap = eap
        self.eap_in_state = bool(eap_in_state)

    def eap_of(self, state: State) -> float | jax.Array:
        """The EAP that acts on ``state``: ``info["eap"]`` with ``eap_in_state``, else the constant."""
        return eap_state.eap_of(state) if self.eap_in_state else self.eap

    def reset(self, rng: jax.Array) -> State:
        """Reset the inner env and initialise ``info["redundant_fraction"]`` to 0.0 (and ``info["eap"]``)."""
        state = self.env.reset(rng)
        state = state.replace(info={**state.info, "redundant_fraction": jnp.zeros((), jnp.float32)})
        return eap_state.with_eap(state, self.eap) if self.eap_in_state else state

    def step(self, state: State, action: jax.Array) -> State:
        """Transform the action through the actuator, step the inner env, record the redundant share."""
        eap = self.eap_of(state)
        u = jnp.clip(action, -1.0, 1.0)  # (act_dim,)
        y = apply_actuator(u, eap, self.kind)  # (act_dim,)
        frac = jnp.mean(redundant_mask(u, eap, self.kind).astype(jnp.float32), axis=-1)  # ()
        nstate = self.env.step(state, y)
        info = {**nstate.info, "redundant_fraction": frac}
        if OUTPUT in state.info:  # an outer wrapper asked for y (`CtrlCostOnU`)
            info[OUTPUT] = y
        return nstate.replace(info=info)


class OracleMapWrapper(Wrapper):
    """Puts ``oracle_map`` in front of the actuator stack: the env (and a control cost charged on u) sees u.

    The EAP is the one the actuator acts with (``info["eap"]`` in an EAP sweep, else the constant).
    """

    def __init__(self, env: Env, kind: str, eap: float, eap_in_state: bool = False) -> None:
        super().__init__(env)
        check_kind(kind)
        check_eap(eap)
        self.kind, self.eap, self.eap_in_state = kind, eap, bool(eap_in_state)

    eap_of = ActuatorWrapper.eap_of  # the same rule: info["eap"] in a sweep, else the constant

    def step(self, state: State, action: jax.Array) -> State:
        return self.env.step(state, oracle_map(jnp.clip(action, -1.0, 1.0), self.eap_of(state), self.kind))


class CtrlCostOnU(Wrapper):
    """Wraps an ``ActuatorWrapper``: the reward pays the control cost of u instead of the y the env received.

    y is the actuator's own output of the step (``info["actuator_output"]``, asked for on the way in and removed on
    the way out, so the state's pytree is the wrapped env's)."""

    def __init__(self, env: Env, cost: CtrlCost, metric: str = "reward_ctrl") -> None:
        super().__init__(env)
        self.cost, self.metric = cost, metric

    def step(self, state: State, action: jax.Array) -> State:
        """Step the actuator-wrapped env and move the control cost from y to u (same dynamics)."""
        u = jnp.clip(action, -1.0, 1.0)  # (act_dim,)
        asked = state.replace(info={**state.info, OUTPUT: jnp.zeros_like(u)})
        nstate = self.env.step(asked, action)
        info = dict(nstate.info)
        y = info.pop(OUTPUT)  # (act_dim,) what the inner env received, left by the actuator wrapper
        delta = reward_correction(u, y, self.cost)  # ()
        metrics = dict(nstate.metrics)
        if self.metric in metrics:
            metrics[self.metric] = metrics[self.metric] + delta
        return nstate.replace(reward=nstate.reward + delta, metrics=metrics, info=info)


def place_ctrl_cost(env: Env, name: str, physics: Env, ctrl_cost_on: str) -> Env:
    """``env`` (an ``ActuatorWrapper``) unchanged for "y" or an env without a control cost, else ``CtrlCostOnU``."""
    check_ctrl_cost_on(ctrl_cost_on)
    cost = cost_of(name, physics)
    if ctrl_cost_on == "y" or cost is None:
        return env
    return CtrlCostOnU(env, cost, METRIC.get(name, "reward_ctrl"))
