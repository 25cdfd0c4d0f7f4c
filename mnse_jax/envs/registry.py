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

import brax.envs
import jax
from brax.envs.base import Env

from mnse_jax.envs.actuators import KINDS, ActuatorWrapper, OracleMapWrapper
from mnse_jax.envs.ctrl_cost import check_ctrl_cost_on, place_ctrl_cost
from mnse_jax.envs.onestep import OneStep
from mnse_jax.envs.pointmass import PointMass
from mnse_jax.envs.wrappers import AutoResetWrapper, EpisodeWrapper, TracedOnce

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
    return brax.envs.get_environment(name, backend=backend)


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
    EnvSpec("pointmass", lambda backend, worlds=None: PointMass(), "deadzone", None, None, fresh_reset=True),
    EnvSpec("onestep", lambda backend, worlds=None: OneStep(), "none", None, None),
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


def make(
    name: str,
    *,
    actuator: str = "default",
    eap: float = 1.0,
    backend: str = "mjx",
    episode_length: int | None = None,
    solver_iterations: int | None = None,
    ls_iterations: int | None = None,
    auto_reset: bool = True,
    fresh_reset: bool | None = None,
    base: Env | None = None,
    ctrl_cost_on: str = "y",
    eap_in_state: bool = False,
    worlds: int | None = None,
    oracle_map: bool = False,
) -> Env:
    """Return AutoReset(Episode(Actuator(TracedOnce(base)))) for env ``name`` (no AutoReset if ``auto_reset=False``).

    ``actuator="default"`` takes the entry's (``resolve_actuator``), ``episode_length=None`` the entry's time limit;
    ``solver_iterations``/``ls_iterations``
    override MJX's ``opt.iterations``/``opt.ls_iterations`` (None keeps brax's per-env setting; physics
    envs only). ``backend`` is ignored by pointmass/onestep. ``fresh_reset`` (None: the entry's)
    re-samples the initial state on auto-reset instead of replaying the cached first one. ``base``: the
    ``TracedOnce`` layer of another stack (``traced(other)``) to build on, so both share one trace of the physics;
    it fixes the physics, so ``backend`` and the solver settings must then be left at their defaults
    (``make_pair`` builds such a pair). ``ctrl_cost_on``: "y" (the env's control cost on the actuator output) or
    "u" (the same cost on the policy action; ``envs.ctrl_cost``). ``eap_in_state``: the actuator reads its EAP
    from ``state.info["eap"]`` (set to ``eap`` at reset; a traced value, see ``ActuatorWrapper``). ``worlds``: the
    most envs one call steps together, for the Meta-World envs (it sizes Warp's contact buffer; None: 16384).
    ``oracle_map``: put ``actuators.oracle_map`` (the policy range onto the actuator's effective inputs) in front.
    """
    entry = get(name)
    actuator = resolve_actuator(name, actuator)
    check_eap_value("eap", eap)
    check_ctrl_cost_on(ctrl_cost_on)
    _check_positive_int("episode_length", episode_length, allow_none=True)
    _check_positive_int("worlds", worlds, allow_none=True)
    if episode_length is None:
        episode_length = entry.episode_length
    _check_positive_int("solver_iterations", solver_iterations, allow_none=True)
    _check_positive_int("ls_iterations", ls_iterations, allow_none=True)
    if not isinstance(auto_reset, bool):
        raise ValueError(f"auto_reset={auto_reset!r} must be a bool")
    if fresh_reset is None:
        fresh_reset = entry.fresh_reset
    if not isinstance(fresh_reset, bool):
        raise ValueError(f"fresh_reset={fresh_reset!r} must be None or a bool")

    if base is None:
        base = _make_base(entry, backend, solver_iterations, ls_iterations, worlds)
    elif not isinstance(base, TracedOnce):
        raise ValueError(f"base={type(base).__name__} is not allowed; expected a TracedOnce env (traced(other_env))")
    elif (backend, solver_iterations, ls_iterations, worlds) != ("mjx", None, None, None):
        raise ValueError(
            f"backend={backend!r}, solver_iterations={solver_iterations!r}, ls_iterations={ls_iterations!r}, "
            f"worlds={worlds!r} with base=...: the base env fixes the physics; leave them at their defaults"
        )
    env = place_ctrl_cost(ActuatorWrapper(base, actuator, float(eap), eap_in_state), name, base.env, ctrl_cost_on)
    if oracle_map:
        if actuator == "none":
            raise ValueError(f"oracle_map=True needs an actuator nonlinearity; {name} has actuator='none'")
        env = OracleMapWrapper(env, actuator, float(eap), eap_in_state)
    env = EpisodeWrapper(env, episode_length, action_repeat=1)
    if auto_reset:
        env = AutoResetWrapper(env, fresh_reset=fresh_reset)
    return env


def make_pair(name: str, **kwargs: object) -> tuple[Env, Env]:
    """The auto-resetting training env and the evaluation env (no auto-reset) of ``make(name, **kwargs)``, built on
    one ``TracedOnce`` physics env so that tracing the MJX reset and step happens once for both."""
    if "auto_reset" in kwargs or "base" in kwargs:
        bad = "auto_reset" if "auto_reset" in kwargs else "base"
        raise ValueError(f"{bad}={kwargs[bad]!r} is not allowed in make_pair: it builds both stacks on a new base")
    env = make(name, **kwargs)
    physics = ("backend", "solver_iterations", "ls_iterations", "worlds")
    eval_kwargs = {k: v for k, v in kwargs.items() if k not in physics}
    return env, make(name, auto_reset=False, base=traced(env), **eval_kwargs)


def traced(env: Env) -> TracedOnce:
    """The ``TracedOnce`` layer of a stack that ``make`` built."""
    while not isinstance(env, TracedOnce):
        if not hasattr(env, "env"):
            raise ValueError(f"{type(env).__name__} has no TracedOnce layer; build it with mnse_jax.envs.make")
        env = env.env
    return env


def _make_base(
    entry: EnvSpec, backend: str, solver_iterations: int | None, ls_iterations: int | None, worlds: int | None
) -> TracedOnce:
    """The entry's bare env with its solver overrides, wrapped in ``TracedOnce``."""
    if not entry.physics and (solver_iterations is not None or ls_iterations is not None):
        raise ValueError(
            f"solver_iterations={solver_iterations!r}, ls_iterations={ls_iterations!r}: {entry.name} takes no "
            f"solver options; pass None (they apply to {PHYSICS_ENVS})"
        )
    env = entry.factory(backend, worlds)
    overrides = {}
    if solver_iterations is not None:
        overrides["opt.iterations"] = int(solver_iterations)
    if ls_iterations is not None:
        overrides["opt.ls_iterations"] = int(ls_iterations)
    if overrides:
        env.sys = env.sys.tree_replace(overrides)
    return TracedOnce(env)


def spec(env: Env) -> tuple[int, int]:
    """(obs_size, action_size) from ``jax.eval_shape`` of reset: traces only, never runs the physics.

    Never use brax's ``env.observation_size`` for MJX envs: it runs an unjitted reset (slow: docs/performance.md).
    """
    state = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    return int(state.obs.shape[-1]), int(env.action_size)
