"""``make``: build AutoReset(Episode(Actuator(base_env))) by name; ``spec``: shapes without running reset.

Physics envs come from ``brax.envs.get_environment`` (MJX by default); ``pointmass`` and ``onestep`` are
the pure-JAX envs of this package. Paper appendix E (table 2) fixes the actuator kind per env
(``DEFAULT_ACTUATOR``); the EAP is left to the caller (eap = 1 makes every actuator the identity).
"""

from __future__ import annotations

import numbers

import brax.envs
import jax
from brax.envs.base import Env

from mnse_jax.envs.actuators import ACTUATORS, ActuatorWrapper, check_eap
from mnse_jax.envs.ctrl_cost import check_ctrl_cost_on, place_ctrl_cost
from mnse_jax.envs.onestep import OneStep
from mnse_jax.envs.pointmass import PointMass
from mnse_jax.envs.wrappers import AutoResetWrapper, EpisodeWrapper, TracedOnce

PHYSICS_ENVS: tuple[str, ...] = ("ant", "halfcheetah", "hopper", "walker2d", "humanoid")
ENV_NAMES: tuple[str, ...] = (*PHYSICS_ENVS, "pointmass", "onestep")
DEFAULT_ACTUATOR: dict[str, str] = {
    "ant": "saturation",
    "halfcheetah": "saturation",
    "hopper": "deadzone",
    "walker2d": "deadzone",
    "humanoid": "deadzone",
    "pointmass": "deadzone",
    "onestep": "none",
}
# fresh_reset=None picks this: re-sample the goal on every auto-reset of pointmass (cheap, and a cached
# first state would give each env one fixed goal for the whole run); brax's cached reset elsewhere.
DEFAULT_FRESH_RESET: dict[str, bool] = {
    **dict.fromkeys(PHYSICS_ENVS, False),
    "pointmass": True,
    "onestep": False,
}
BACKENDS: tuple[str, ...] = ("mjx", "generalized", "positional", "spring")


def _check_positive_int(name: str, value: object, allow_none: bool) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        allowed = "None or an int >= 1" if allow_none else "an int >= 1"
        raise ValueError(f"{name}={value!r} is not allowed; expected {allowed}")


def make(
    name: str,
    *,
    actuator: str = "default",
    eap: float = 1.0,
    backend: str = "mjx",
    episode_length: int = 1000,
    solver_iterations: int | None = None,
    ls_iterations: int | None = None,
    auto_reset: bool = True,
    fresh_reset: bool | None = None,
    base: Env | None = None,
    ctrl_cost_on: str = "y",
) -> Env:
    """Return AutoReset(Episode(Actuator(TracedOnce(base)))) for env ``name`` (no AutoReset if ``auto_reset=False``).

    ``actuator="default"`` takes ``DEFAULT_ACTUATOR[name]``; ``solver_iterations``/``ls_iterations``
    override MJX's ``opt.iterations``/``opt.ls_iterations`` (None keeps brax's per-env setting; physics
    envs only). ``backend`` is ignored by pointmass/onestep. ``fresh_reset`` (None: per-env default)
    re-samples the initial state on auto-reset instead of replaying the cached first one. ``base``: the
    ``TracedOnce`` layer of another stack (``traced(other)``) to build on, so both share one trace of the physics;
    it fixes the physics, so ``backend`` and the solver settings must then be left at their defaults
    (``make_pair`` builds such a pair). ``ctrl_cost_on``: "y" (the env's control cost on the actuator output) or
    "u" (the same cost on the policy action; ``envs.ctrl_cost``).
    """
    if not isinstance(name, str) or name not in ENV_NAMES:
        raise ValueError(f"env name={name!r} is not one of {ENV_NAMES}")
    if actuator == "default":
        actuator = DEFAULT_ACTUATOR[name]
    if not isinstance(actuator, str) or actuator not in ACTUATORS:
        raise ValueError(f"actuator={actuator!r} is not one of {('default', *ACTUATORS)}")
    check_eap(eap)
    check_ctrl_cost_on(ctrl_cost_on)
    if isinstance(eap, bool) or not isinstance(eap, numbers.Real):
        raise ValueError(f"eap={eap!r} must be a Python number in (0, 1]")
    _check_positive_int("episode_length", episode_length, allow_none=False)
    _check_positive_int("solver_iterations", solver_iterations, allow_none=True)
    _check_positive_int("ls_iterations", ls_iterations, allow_none=True)
    if not isinstance(auto_reset, bool):
        raise ValueError(f"auto_reset={auto_reset!r} must be a bool")
    if fresh_reset is None:
        fresh_reset = DEFAULT_FRESH_RESET[name]
    if not isinstance(fresh_reset, bool):
        raise ValueError(f"fresh_reset={fresh_reset!r} must be None or a bool")

    if base is None:
        base = _make_base(name, backend, solver_iterations, ls_iterations)
    elif not isinstance(base, TracedOnce):
        raise ValueError(f"base={type(base).__name__} is not allowed; expected a TracedOnce env (traced(other_env))")
    elif (backend, solver_iterations, ls_iterations) != ("mjx", None, None):
        raise ValueError(
            f"backend={backend!r}, solver_iterations={solver_iterations!r}, ls_iterations={ls_iterations!r} with "
            "base=...: the base env fixes the physics; leave them at their defaults"
        )
    env = place_ctrl_cost(ActuatorWrapper(base, actuator, float(eap)), name, base.env, ctrl_cost_on)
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
    physics = ("backend", "solver_iterations", "ls_iterations")
    eval_kwargs = {k: v for k, v in kwargs.items() if k not in physics}
    return env, make(name, auto_reset=False, base=traced(env), **eval_kwargs)


def traced(env: Env) -> TracedOnce:
    """The ``TracedOnce`` layer of a stack that ``make`` built."""
    while not isinstance(env, TracedOnce):
        if not hasattr(env, "env"):
            raise ValueError(f"{type(env).__name__} has no TracedOnce layer; build it with mnse_jax.envs.make")
        env = env.env
    return env


def _make_base(name: str, backend: str, solver_iterations: int | None, ls_iterations: int | None) -> TracedOnce:
    """The physics (or toy) env with its solver overrides, wrapped in ``TracedOnce``."""
    if name in PHYSICS_ENVS:
        if backend not in BACKENDS:
            raise ValueError(f"backend={backend!r} is not one of {BACKENDS}")
        env = brax.envs.get_environment(name, backend=backend)
        overrides = {}
        if solver_iterations is not None:
            overrides["opt.iterations"] = int(solver_iterations)
        if ls_iterations is not None:
            overrides["opt.ls_iterations"] = int(ls_iterations)
        if overrides:
            env.sys = env.sys.tree_replace(overrides)
    else:
        if solver_iterations is not None or ls_iterations is not None:
            raise ValueError(
                f"solver_iterations={solver_iterations!r}, ls_iterations={ls_iterations!r}: {name} has no "
                f"physics solver; pass None (solver options apply to {PHYSICS_ENVS})"
            )
        env = PointMass() if name == "pointmass" else OneStep()
    return TracedOnce(env)


def spec(env: Env) -> tuple[int, int]:
    """(obs_size, action_size) from ``jax.eval_shape`` of reset: traces only, never runs the physics.

    Never use brax's ``env.observation_size`` for MJX envs: it runs an unjitted reset (~37 s for ant).
    """
    state = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    return int(state.obs.shape[-1]), int(env.action_size)
