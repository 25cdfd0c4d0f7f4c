"""The EAP as a traced value of an env state: the one place that names its `state.info` key.

An env built with ``eap_in_state=True`` (an ``eaps`` sweep) keeps its EAP in the state instead of as a compile-time
constant, so one traced program serves every EAP of the sweep. Everything that reads or sets that value goes
through these accessors; no other module spells the key.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

_KEY = "eap"


def has_eap(state: Any) -> bool:
    """Whether `state` (an env state, batched or not) carries its EAP (an env built with ``eap_in_state=True``)."""
    return _KEY in state.info


def eap_of(state: Any) -> jax.Array:
    """The EAP that `state` carries: float32, one per env of a batched state (a () scalar for one env)."""
    if not has_eap(state):
        raise ValueError("this env state carries no EAP; allowed: an env built with eap_in_state=True (eaps set)")
    return state.info[_KEY]


def with_eap(state: Any, eap: float | jax.Array) -> Any:
    """`state` carrying EAP `eap` (a number, a () scalar, or one value per env), broadcast to the EAP's shape in
    `state`; a state that carries none yet (an actuator's reset) gets it as a float32 scalar."""
    shape = eap_of(state).shape if has_eap(state) else ()
    value = jnp.broadcast_to(jnp.asarray(eap, jnp.float32), shape)
    return state.replace(info={**state.info, _KEY: value})
