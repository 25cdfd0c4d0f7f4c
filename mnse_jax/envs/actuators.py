"""Nonlinear actuators (saturation, deadzone) as pure maps; `envs.action_wrappers.ActuatorWrapper` puts one in front
of an env.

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
