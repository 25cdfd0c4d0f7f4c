"""``make``: the env stack of a registered env by name; ``spec``: its shapes without running reset.

``make`` builds AutoReset(Episode(Actuator(TracedOnce(base_env)))) from the registry's entry (``envs.registry``).
"""

from __future__ import annotations

import jax

from mnse_jax.envs.action_wrappers import ActuatorWrapper, OracleMapWrapper, place_ctrl_cost
from mnse_jax.envs.brax_base import Env
from mnse_jax.envs.ctrl_cost import check_ctrl_cost_on
from mnse_jax.envs.registry import PHYSICS_ENVS, EnvSpec, _check_positive_int, check_eap_value, get, resolve_actuator
from mnse_jax.envs.wrappers import AutoResetWrapper, EpisodeWrapper, TracedOnce

__all__ = ["make", "make_pair", "spec", "traced"]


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
