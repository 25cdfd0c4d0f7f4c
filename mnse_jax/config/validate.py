"""Validation of a `TrainConfig`'s top-level keys and of how its sections fit the algorithm (`validate`).

`TrainConfig.__post_init__` calls `validate(self)`; this module sits below `train_config` (it never imports it), so
its functions take the configuration as `Any`.
"""

from __future__ import annotations

import math
import os
from typing import Any

from mnse_jax.agents import registry as algorithms
from mnse_jax.agents.registry import ALGO_NAMES, SECTIONS, section_fields
from mnse_jax.config.checks import (
    ConfigError,
    allowed,
    check_bounds,
    check_numbers,
    nonlinear_actuators,
    positive,
    widths,
)
from mnse_jax.config.presets import PRESETS, preset_algos

MAX_STEPS = 2**31 - 2**20  # env_steps and updates are int32 counters of the compiled program
SEED_MAX = 2**32 - 1  # jax.random.PRNGKey keeps 32 bits of a seed (without x64): a larger one aliases a smaller
LOGGERS = ("jsonl", "tensorboard")
DISTRIBUTED = ("auto", "off")
NAME_MAX = 255  # bytes of one file or folder name (Linux, macOS)


def choices() -> dict[str, tuple[str, ...]]:
    """Each top-level key with a fixed set of values -> those values, read from where each is declared (the env and
    algorithm registries, the actuators, the control cost, the networks): validation, its errors and `--help` read
    this, so a new env, backend, actuator kind or activation needs no edit here."""
    from mnse_jax.core.networks import ACTIVATIONS  # late imports: jax and flax, not needed to read a config
    from mnse_jax.envs.actuators import ACTUATORS
    from mnse_jax.envs.ctrl_cost import CTRL_COST_ON
    from mnse_jax.envs.registry import BACKENDS, ENV_NAMES

    return {
        "env": ENV_NAMES,
        "actuator": ("default", *ACTUATORS),
        "algo": ALGO_NAMES,
        "backend": BACKENDS,
        "activation": tuple(ACTIVATIONS),
        "logger": LOGGERS,
        "ctrl_cost_on": CTRL_COST_ON,
        "preset": tuple(PRESETS),
        "distributed": DISTRIBUTED,
    }


def unused_section_error(key: str, algo: str) -> ConfigError:
    """The one-line error for a key of a section that `algo` does not read."""
    sections = algorithms.get(algo).sections
    return ConfigError(
        f"{key} is a {key.partition('.')[0]} setting; algo={algo} does not use it "
        f"(sections of {algo}: {', '.join(sections) or 'none'})"
    )


def _check_eaps(c: Any) -> None:
    """`eaps`: a non-empty list of values in (0, 1], and the only sweep key that is set."""
    from mnse_jax.envs.registry import is_eap  # late import: envs.actuators imports jax

    if not c.eaps or not all(is_eap(v) for v in c.eaps):
        raise ConfigError(f"eaps={list(c.eaps)!r} is invalid; allowed: a non-empty list of numbers in (0, 1]")
    for key in algorithms.get(c.algo).sweeps:
        section, _, name = key.partition(".")
        if getattr(getattr(c, section), name) is not None:
            raise ConfigError(f"eaps and {key} are both set; allowed: one sweep key at a time")


def _check_timeouts(c: Any) -> None:
    """`connect_timeout_s` and `stall_timeout_s` (null allowed): finite numbers of seconds > 0."""
    for name, allow_null in (("connect_timeout_s", False), ("stall_timeout_s", True)):
        value = getattr(c, name)
        if value is None and allow_null:
            continue
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
            null = "null (off) or " if allow_null else ""
            raise ConfigError(f"{name}={value!r} is invalid; allowed: {null}a finite number of seconds > 0")


def _check_paths(c: Any) -> None:
    """`run_dir` and `resume`: no control character (a newline is a typing slip, not a folder name), each component
    within the file system's NAME_MAX; a leading `~` is the home directory (as the shell would give it)."""
    for name in ("run_dir", "resume"):
        value = getattr(c, name)
        if value is None:
            continue
        if not isinstance(value, str) or not value or any(ord(ch) < 32 or ord(ch) == 127 for ch in value):
            raise ConfigError(f"{name}={value!r} is invalid; allowed: a non-empty path without control characters")
        long = next((part for part in value.split("/") if len(part.encode()) > NAME_MAX), None)
        if long is not None:
            raise ConfigError(
                f"{name}={value[:60]!r}... has a component of {len(long.encode())} bytes; allowed: <= {NAME_MAX} "
                "bytes per folder name"
            )
        if value.startswith("~"):
            object.__setattr__(c, name, os.path.expanduser(value))


def follow_env(values: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """``values`` (a config as a dict) with ``episode_length`` reset to None (the env's) where ``changes`` picks
    another env and leaves ``episode_length`` alone, if it was the replaced env's own time limit."""
    from mnse_jax.envs import registry

    env = changes.get("env")
    if env is None or env == values["env"] or "episode_length" in changes:
        return values
    if values["episode_length"] == registry.get(values["env"]).episode_length:
        return {**values, "episode_length": None}
    return values


def validate(c: Any, bounds: dict[str, tuple[Any, str]] | None = None) -> None:
    """Raise ConfigError (one line) for the first value outside what is allowed; ``episode_length=None`` becomes the
    env's time limit. `bounds` is the table of upper bounds (`train_config.UPPER_BOUNDS`): the keys' own first, the
    derived quantities' (``total_env_steps``, ...) once every key is known to be valid."""
    bounds = bounds or {}
    from mnse_jax.envs import registry, resolve_actuator  # late import: envs.actuators imports jax

    if isinstance(c.total_steps, int) and c.total_steps > MAX_STEPS:
        raise ConfigError(f"total_steps={c.total_steps} is out of range; allowed: <= {MAX_STEPS} per seed")
    check_numbers(c, bounds={"seed": SEED_MAX})  # NaN, inf, overflowing integers: before anything computes
    derived = {k for k, v in bounds.items() if isinstance(v[0], str) or isinstance(getattr(type(c), k, None), property)}
    check_bounds(c, {k: v for k, v in bounds.items() if k not in derived})  # the keys' own bounds
    if isinstance(c.seed, int) and isinstance(c.seeds, int) and c.seed + c.seeds - 1 > SEED_MAX:
        raise ConfigError(
            f"seed={c.seed} with seeds={c.seeds} is out of range; allowed: seed + seeds - 1 <= {SEED_MAX}"
        )
    for key, options in choices().items():
        allowed(key, getattr(c, key), options)
    if c.oracle_map and resolve_actuator(c.env, c.actuator) == "none":
        raise ConfigError(f"oracle_map=True needs an actuator nonlinearity; allowed: actuator={nonlinear_actuators()}")
    _check_timeouts(c)
    if c.devices is not None and (isinstance(c.devices, bool) or not isinstance(c.devices, int) or c.devices < 1):
        raise ConfigError(f"devices={c.devices!r} is invalid; allowed: null (all local devices) or an integer >= 1")
    if not registry.is_eap(c.eap):
        raise ConfigError(f"eap={c.eap!r} is out of range; allowed: 0 < eap <= 1")
    if c.eaps is not None:
        _check_eaps(c)
    if c.episode_length is None:  # the env's own time limit, written into the config (and config.yaml)
        object.__setattr__(c, "episode_length", registry.get(c.env).episode_length)
    if c.env in registry.METAWORLD_ENVS:
        from mnse_jax.envs.metaworld import require_warp

        try:
            require_warp(c.env)
        except ValueError as e:
            raise ConfigError(str(e)) from None
    for name in ("episode_length", "seeds", "num_envs", "total_steps", "log_every", "eval_every", "eval_episodes"):
        positive(name, getattr(c, name))
    for name in ("checkpoint_every", "batch_size", "buffer_size", "update_unroll"):
        positive(name, getattr(c, name))
    for name in ("nse_states",):
        positive(name, getattr(c, name))
    for name in ("learning_starts", "seed"):
        positive(name, getattr(c, name), zero_ok=True)
    _check_paths(c)
    if c.compile_cache is not None and not c.compile_cache.strip():
        raise ConfigError(f"compile_cache={c.compile_cache!r} is invalid; allowed: a directory path or null")
    for name in ("solver_iterations", "ls_iterations"):
        if getattr(c, name) is not None:
            positive(name, getattr(c, name))
    for name in ("actor_lr", "critic_lr", "updates_per_step", "reward_scale"):
        positive(name, getattr(c, name))
    if not 0.0 <= c.gamma <= 1.0:
        raise ConfigError(f"gamma={c.gamma!r} is out of range; allowed: 0 <= gamma <= 1")
    if not 0.0 < c.tau <= 1.0:
        raise ConfigError(f"tau={c.tau!r} is out of range; allowed: 0 < tau <= 1")
    widths("hidden", c.hidden)
    if c.nse_samples < 4:
        raise ConfigError(f"nse_samples={c.nse_samples!r} is out of range; allowed: >= 4 (kNN with k=3)")
    fits = preset_algos(c.preset)
    if c.algo not in fits:
        raise ConfigError(f"preset={c.preset!r} does not fit algo={c.algo!r}; allowed with it: {', '.join(fits)}")
    used = algorithms.get(c.algo).sections
    for name, cls in SECTIONS.items():
        section = getattr(c, name)
        if name in used:
            section.fit(c)
            continue
        default = cls()
        changed = next((f for f in section_fields(name) if getattr(section, f) != getattr(default, f)), None)
        if changed is not None:
            raise unused_section_error(f"{name}.{changed}", c.algo)
    if c.on_policy:  # no replay buffer, no minibatch drawn from one
        check_bounds(c, {k: v for k, v in bounds.items() if k in derived and not isinstance(v[0], str)})
        return
    ups = c.num_envs * c.updates_per_step
    if abs(ups - round(ups)) > 1e-9 or round(ups) < 1:
        raise ConfigError(
            f"updates_per_step={c.updates_per_step!r} with num_envs={c.num_envs} gives {ups:g} updates per "
            "vector step; allowed: num_envs * updates_per_step a positive integer"
        )
    if c.learning_starts >= c.total_steps:
        raise ConfigError(
            f"learning_starts={c.learning_starts} leaves no training within total_steps={c.total_steps}; "
            "allowed: learning_starts < total_steps"
        )
    check_bounds(c, {k: v for k, v in bounds.items() if k in derived})  # total_env_steps, ...: every key is valid
