"""Nonlinear actuators (saturation, deadzone) and the wrapper that puts them in front of an env.

Paper section 6.1, Eq. 14: the policy action ``u`` in [-1, 1] is stretched to ``x = u / eap`` in
[-1/eap, 1/eap] and passed through a nonlinearity whose output ``y`` spans [-1, 1] again. Exactly a
fraction ``eap`` (Effective Action Proportion) of ``u``'s range changes ``y``; the rest is redundant
(many ``u`` give the same ``y``), which is what makes policy entropy a poor proxy for next-state entropy.

Each kind is one ``ActuatorKind`` entry of ``KINDS`` (its forward map, redundant region, oracle map and slope,
linear pieces); the module's functions read the entry, so a new kind is one entry (docs/extending.md). All
functions are pure and jit/vmap/grad friendly; ``eap`` may be a Python number (validated) or a traced array (not
validated). ``kind`` must always be a static string.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from dataclasses import dataclass, fields

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State, Wrapper

from mnse_jax.envs import eap_state

Eap = float | jax.Array
OUTPUT = "actuator_output"  # the info key where ``ActuatorWrapper.step`` leaves y when the state has it
Interval = tuple[float, float]


def check_eap(eap: float | jax.Array) -> None:
    """Raise ValueError when a static (Python/NumPy) ``eap`` is outside (0, 1]; traced values pass."""
    if isinstance(eap, bool):
        raise ValueError(f"eap={eap!r} is a bool; expected a number in (0, 1]")
    if isinstance(eap, numbers.Real | np.ndarray | np.generic):
        values = np.asarray(eap, dtype=np.float64)
        if not np.all((values > 0.0) & (values <= 1.0)):
            raise ValueError(f"eap={eap!r} is outside (0, 1]")


def _stretch(u: jax.Array, eap: float | jax.Array) -> jax.Array:
    """x = u / eap: [-1, 1] -> [-1/eap, 1/eap]."""
    check_eap(eap)
    return jnp.asarray(u) / eap


def saturation(u: jax.Array, eap: float | jax.Array) -> jax.Array:
    """y = clip(u / eap, -1, 1); the derivative is exactly 0 where |u / eap| > 1 and 1 elsewhere."""
    x = _stretch(u, eap)
    one = jnp.ones_like(x)
    # Written with strict where's (not jnp.clip) so that grad == 0 exactly on the redundant set
    # {|x| > 1} and == 1 on its closure's complement, boundaries included (jnp.clip gives 0.5 at ties).
    return jnp.where(x > 1.0, one, jnp.where(x < -1.0, -one, x))


def deadzone(u: jax.Array, eap: float | jax.Array) -> jax.Array:
    """y = x - high if x >= high, 0 if |x| < high, x + high if x <= -high; x = u/eap, high = 1/eap - 1."""
    x = _stretch(u, eap)
    high = 1.0 / eap - 1.0
    low = -high
    return jnp.where(x >= high, x - high, jnp.where(x <= low, x - low, jnp.zeros_like(x)))


@dataclass(frozen=True)
class ActuatorKind:
    """The parts of one actuator nonlinearity; ``KINDS`` holds one per kind. Every part is required (a kind missing
    one is a TypeError where it is defined), so no function of this module can fall through to another kind's
    behaviour. ``u`` is the policy action in [-1, 1], ``e`` the policy range, ``eap`` already validated."""

    forward: Callable[[jax.Array, Eap], jax.Array]
    """y = forward(u, eap), the actuator output that the env receives."""
    redundant: Callable[[jax.Array, Eap], jax.Array]
    """Bool mask of the open region where dy/du = 0 (``redundant_mask``)."""
    oracle: Callable[[jax.Array, Eap], jax.Array]
    """u = oracle(e, eap) with forward(u) = e on [-1, 1] (``oracle_map``)."""
    oracle_log_slope: Callable[[float], float]
    """ln |d oracle / de| (``oracle_log_slope``); y's slope in u on its linear pieces is its negative."""
    pieces: Callable[[float], tuple[list[Interval], list[Interval]]]
    """(the u-intervals where y is linear in u, the u-intervals that y maps to one value), tiling [-1, 1]."""

    def __post_init__(self) -> None:
        for f in fields(self):
            if not callable(getattr(self, f.name)):
                raise TypeError(f"actuator kind part {f.name}={getattr(self, f.name)!r} is not callable")


def _no_redundancy(u: jax.Array, eap: Eap) -> jax.Array:
    return jnp.zeros(jnp.shape(u), dtype=bool)


def _log_eap(eap: float) -> float:
    return float(np.log(eap))


KINDS: dict[str, ActuatorKind] = {
    "none": ActuatorKind(
        forward=lambda u, eap: u,
        redundant=_no_redundancy,
        oracle=lambda e, eap: e,
        oracle_log_slope=lambda eap: 0.0,
        pieces=lambda eap: ([(-1.0, 1.0)], []),
    ),
    "saturation": ActuatorKind(
        forward=saturation,
        redundant=lambda u, eap: jnp.abs(u / eap) > 1.0,
        oracle=lambda e, eap: eap * e,
        oracle_log_slope=_log_eap,
        pieces=lambda eap: ([(-eap, eap)], [(-1.0, -eap), (eap, 1.0)]),
    ),
    "deadzone": ActuatorKind(
        forward=deadzone,
        redundant=lambda u, eap: jnp.abs(u / eap) < 1.0 / eap - 1.0,
        oracle=lambda e, eap: jnp.sign(e) * (1.0 - eap + eap * jnp.abs(e)),
        oracle_log_slope=_log_eap,
        pieces=lambda eap: ([(-1.0, -(1.0 - eap)), (1.0 - eap, 1.0)], [(-(1.0 - eap), 1.0 - eap)]),
    ),
}
ACTUATORS: tuple[str, ...] = tuple(KINDS)


def check_kind(kind: str) -> None:
    """Raise ValueError when ``kind`` is not one of the kinds in ``KINDS``."""
    if not isinstance(kind, str) or kind not in KINDS:
        raise ValueError(f"actuator kind={kind!r} is not one of {tuple(KINDS)}")


def redundant_mask(u: jax.Array, eap: float | jax.Array, kind: str) -> jax.Array:
    """True where component ``u`` lies in the redundant (zero-derivative) region of the actuator.

    The region is open (saturated: |x| > 1; dead zone: |x| < high), so at eap=1 nothing is redundant,
    not even u = +-1, and the mask equals ``grad(apply_actuator) == 0`` everywhere.
    """
    check_kind(kind)
    check_eap(eap)
    return KINDS[kind].redundant(jnp.asarray(u), eap)


def apply_actuator(u: jax.Array, eap: float | jax.Array, kind: str) -> jax.Array:
    """The actuator output y of ``kind`` (``KINDS``); "none" is the identity (``eap`` still validated)."""
    check_kind(kind)
    check_eap(eap)
    return KINDS[kind].forward(jnp.asarray(u), eap)


def oracle_map(e: jax.Array, eap: float | jax.Array, kind: str) -> jax.Array:
    """The known map of the policy range [-1, 1] onto the actuator's effective inputs, so that y = e exactly.

    saturation: u = eap * e (|u| <= eap, where y = u / eap); dead zone: u = sign(e) (1 - eap + eap |e|), which
    skips the dead band |u| < 1 - eap (y = e there too); none: the identity. The ceiling that an ideal
    redundancy-removing map can reach (an oracle baseline: `oracle_map=true`).
    """
    check_kind(kind)
    return KINDS[kind].oracle(jnp.asarray(e), eap)


def oracle_log_slope(eap: float, kind: str) -> float:
    """ln |d oracle_map / de| per action dimension, the oracle map's slope onto the actuator's effective range.

    The oracle map is linear on each side with slope eap for both nonlinearities (saturation: u = eap e; dead zone:
    u = sign(e)(1 - eap + eap |e|)), so the value is ln eap; "none" gives 0. A policy whose applied-action entropy
    is H + |A| ln eap puts the same noise on the actuator's effective range as the oracle's policy with entropy H:
    SAC's target entropy shifted by ``|A| * oracle_log_slope`` is the noise-matched control
    (``sac.target_entropy_shift=actuator``).
    """
    check_kind(kind)
    check_eap(eap)
    return KINDS[kind].oracle_log_slope(eap)


def linear_pieces(eap: float, kind: str) -> tuple[list[Interval], list[Interval]]:
    """(u-intervals where y is linear in u with slope exp(-oracle_log_slope), u-intervals mapped to one value)."""
    check_kind(kind)
    check_eap(eap)
    return KINDS[kind].pieces(eap)


class ActuatorWrapper(Wrapper):
    """Applies ``apply_actuator(clip(u, -1, 1), eap, kind)`` to every action before the inner step.

    ``state.info["redundant_fraction"]`` (float32 scalar per env) is the share of action components in
    the redundant region on the last step; reset sets it to 0.0 so the pytree structure never changes.
    The inner env (and so its control cost) sees the actuator output y, i.e. the effort really applied. A state
    whose info has the key ``OUTPUT`` ("actuator_output") gets y there on the step, for a wrapper that needs it.

    ``eap_in_state=True`` makes the EAP a traced value of the env state instead of a compile-time constant:
    reset stores ``info["eap"]`` (float32 scalar, ``eap`` until someone overwrites it, as the trainer does for
    each run of an ``eaps`` sweep) and every step reads it from there (``eap_of``), so one traced program serves
    any EAP. The default (False) keeps the constant and today's pytree and numbers exactly.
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
