"""The environment registry (``ENVS``: one ``EnvSpec`` per env) and ``make``, which builds an env stack by name.

``make`` builds AutoReset(Episode(Actuator(TracedOnce(base_env)))); ``spec`` gives shapes without running reset.
Physics envs come from ``brax.envs.get_environment`` (MJX by default), built only when ``make`` needs them;
``pointmass`` and ``onestep`` are the pure-JAX envs of this package. Adding an environment: its module (an
``Env``) and one ``EnvSpec`` below. Paper appendix E (table 2) fixes the actuator kind per env
(``EnvSpec.actuator``) and the EAP of the paper's experiments (``EnvSpec.paper_eap``, data only: ``make``'s
``eap`` defaults to 1, which makes every actuator the identity).
"""

from __future__ import annotations

import functools
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mnse_jax.envs.actuators import KINDS

if TYPE_CHECKING:
    from brax.envs.base import Env

BACKENDS: tuple[str, ...] = ("mjx", "generalized", "positional", "spring")


def is_eap(value: object) -> bool:
    """Whether ``value`` is an EAP: a Python (or NumPy) number in (0, 1] (``u / eap`` spans [-1/eap, 1/eap])."""
    return not isinstance(value, bool) and isinstance(value, numbers.Real) and 0.0 < float(value) <= 1.0


def check_eap_value(name: str, value: object) -> None:
    """A one-line ``ValueError`` unless ``is_eap(value)``: the EAP that ``make`` builds an actuator with (a
    compile-time constant, or the reset value of one carried in the state)."""
    if not is_eap(value):
        raise ValueError(f"{name}={value!r} is not allowed; allowed: a Python number in (0, 1]")


def _check_positive_int(name: str, value: object, allow_none: bool) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        allowed = "None or an int >= 1" if allow_none else "an int >= 1"
        raise ValueError(f"{name}={value!r} is not allowed; expected {allowed}")


@dataclass(frozen=True)
class EnvSpec:
    """What ``make`` and the configuration need to know about one environment."""

    name: str
    factory: Callable[[str, int | None], Env]
    """``(backend, worlds) -> Env``: the bare env (called by ``make`` only). ``worlds`` is the most envs one call
    steps together (``make``'s ``worlds``; only Meta-World's contact buffer reads it); toy envs ignore both."""
    actuator: str
    """Default actuator kind (``actuator="default"``), paper table 2."""
    paper_eap: float | None
    """The EAP of the paper's experiments for this env (table 2); None where the paper has none. Data only."""
    solver: tuple[int, int] | None
    """Brax's MJX solver setting ``(opt.iterations, opt.ls_iterations)`` that ``make`` keeps unless overridden;
    None: no physics solver (``solver_iterations``/``ls_iterations`` are then an error)."""
    episode_length: int = 1000
    """Time limit in env steps: what ``make`` and the configuration use when their ``episode_length`` is None."""
    fresh_reset: bool = False
    """``fresh_reset=None`` picks this: re-sample the initial state on auto-reset instead of replaying the first."""
    extra: str | None = None
    """The optional dependencies the env needs, as ``pip install -e ".[extra]"`` names them; None: none."""

    def __post_init__(self) -> None:
        if self.actuator not in KINDS:
            raise ValueError(f"{self.name}: actuator={self.actuator!r} is not one of {tuple(KINDS)}")
        if self.paper_eap is not None:
            check_eap_value(f"{self.name}: paper_eap", self.paper_eap)
        if self.solver is not None and (len(self.solver) != 2 or min(self.solver) < 1):
            raise ValueError(f"{self.name}: solver={self.solver!r} must be None or two ints >= 1")
        _check_positive_int("episode_length", self.episode_length, allow_none=False)

    @property
    def physics(self) -> bool:
        """Whether the env runs a physics solver (a Brax env)."""
        return self.solver is not None


def _brax(name: str, backend: str, worlds: int | None = None) -> Env:
    """Brax's env ``name`` on ``backend`` (``worlds`` is not used: MJX's JAX backend sizes nothing per call)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} is not one of {BACKENDS}")
    import brax.envs

    from mnse_jax.envs import brax_base  # noqa: F401 (mujoco.mjx first, its warp lines dropped)

    return brax.envs.get_environment(name, backend=backend)


def _toy(name: str) -> Env:
    """The package's pure-JAX env ``name`` (imported here: the registry itself imports no Brax)."""
    if name == "pointmass":
        from mnse_jax.envs.pointmass import PointMass

        return PointMass()
    from mnse_jax.envs.onestep import OneStep

    return OneStep()


def register(*entries: EnvSpec) -> dict[str, EnvSpec]:
    """Name -> entry, in the given order; a one-line ``ValueError`` when two entries share a name."""
    names = [e.name for e in entries]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"env names must be unique; given twice: {', '.join(twice)}")
    return {e.name: e for e in entries}


def _physics(name: str, actuator: str, paper_eap: float, solver: tuple[int, int]) -> EnvSpec:
    """The entry of Brax env ``name``, built lazily through ``brax.envs.get_environment``."""
    return EnvSpec(name, functools.partial(_brax, name), actuator, paper_eap, solver)


def _metaworld(name: str, actuator: str) -> EnvSpec:
    """The entry of Meta-World task ``name`` (MJX's Warp backend; its XML's solver; 500-step episodes; a new goal
    and object position every episode)."""

    def factory(backend: str, worlds: int | None = None) -> Env:
        if backend != "mjx":
            raise ValueError(f"backend={backend!r} is not allowed for env={name!r}; it runs on MJX (Warp): use mjx")
        from mnse_jax.envs.metaworld import make_sawyer

        return make_sawyer(name, **({} if worlds is None else {"max_worlds": worlds}))

    return EnvSpec(name, factory, actuator, 0.4, None, episode_length=500, fresh_reset=True, extra="metaworld")


ENVS: dict[str, EnvSpec] = register(
    # Solver settings are Brax's: ant.py/humanoid.py set 1/4; the others' XML sets iterations=4 and keeps
    # MuJoCo's default ls_iterations=50.
    _physics("ant", "saturation", 0.4, (1, 4)),
    _physics("halfcheetah", "saturation", 0.4, (4, 50)),
    _physics("hopper", "deadzone", 0.2, (4, 50)),
    _physics("walker2d", "deadzone", 0.2, (4, 50)),
    _physics("humanoid", "deadzone", 0.2, (1, 4)),
    # Fresh resets re-sample the goal on every auto-reset (cheap; a cached first state would give each env one
    # fixed goal for the whole run).
    EnvSpec("pointmass", lambda backend, worlds=None: _toy("pointmass"), "deadzone", None, None, fresh_reset=True),
    EnvSpec("onestep", lambda backend, worlds=None: _toy("onestep"), "none", None, None),
    # Meta-World v3 (paper table 2: saturation for pick-place and hammer, dead zone for door-open and assembly).
    _metaworld("pick-place", "saturation"),
    _metaworld("hammer", "saturation"),
    _metaworld("door-open", "deadzone"),
    _metaworld("assembly", "deadzone"),
)
METAWORLD_ENVS: tuple[str, ...] = tuple(n for n, s in ENVS.items() if s.extra == "metaworld")
ENV_NAMES: tuple[str, ...] = tuple(ENVS)
PHYSICS_ENVS: tuple[str, ...] = tuple(n for n, s in ENVS.items() if s.physics)


def get(name: str) -> EnvSpec:
    """The registry entry of ``name``; a one-line ``ValueError`` naming the allowed names otherwise."""
    if not isinstance(name, str) or name not in ENVS:
        raise ValueError(f"env={name!r} is not allowed; allowed: {', '.join(ENVS)}")
    return ENVS[name]


def resolve_actuator(env: str, actuator: str) -> str:
    """The actuator kind that ``actuator`` means for ``env``: "default" is the entry's (paper table 2)."""
    entry = get(env)
    if actuator == "default":
        return entry.actuator
    if not isinstance(actuator, str) or actuator not in KINDS:
        raise ValueError(f"actuator={actuator!r} is not allowed; allowed: {', '.join(('default', *KINDS))}")
    return actuator
