"""A trained policy without the training state: `load_policy(RUN_DIR)` and the exported `policy.msgpack`.

The policy is the agent's own `mode` (deterministic) and `act` (stochastic) functions, so the action is exactly what
the trainer gives the environment (for MNSE the inner policy composed with the learned map f_theta; the actuator
nonlinearity is part of the environment). Only the agent-state leaves those two functions read are loaded (found by
tracing them), with the observation statistics and the evaluation key and step: a checkpoint is read by orbax's
partial restore, which leaves the replay buffer and the environment states on disk.

`policy.msgpack` (written by the host loop at the end of every run) holds the same leaves for every run of the
directory, the run's `config.yaml` text and the sizes, as `flax.serialization` msgpack: it loads without the
checkpoint or the training code's state.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

from mnse_jax.agents import registry as algorithms
from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.core import normalization
from mnse_jax.core.types import Agent

EXPORT_FILE = "policy.msgpack"
FORMAT = "mnse_jax.policy/1"
_EXTRA = ("obs_stats/count", "obs_stats/mean", "obs_stats/m2", "eval_key", "env_steps")

Leaves = dict[str, np.ndarray]  # "agent/sac/policy/params/..." -> array with the run axis first


def _name(path: tuple[Any, ...]) -> str:
    """A key path as orbax names it in a checkpoint ("agent/sac/policy/params/MLP_0/Dense_0/bias")."""
    parts = []
    for p in path:
        for attr in ("name", "key", "idx"):
            if hasattr(p, attr):
                parts.append(str(getattr(p, attr)))
                break
    return "/".join(parts)


def _agent(config: TrainConfig, obs_size: int, act_size: int) -> Agent:
    """The config's agent, sized for its environment (the same type for every algorithm)."""
    return algorithms.get(config.algo).make_agent(config, obs_size, act_size)


def policy_leaf_names(agent: Agent, obs_size: int) -> tuple[list[str], Any]:
    """The agent-state leaves `mode` and `act` read (by tracing both), and the abstract agent state."""
    abstract = jax.eval_shape(agent.init, jax.random.PRNGKey(0))
    flat = jax.tree_util.tree_flatten_with_path(abstract)[0]
    treedef = jax.tree.structure(abstract)
    obs = jax.ShapeDtypeStruct((1, obs_size), jnp.float32)
    key = jax.ShapeDtypeStruct((2,), jnp.uint32)
    used: set[int] = set()
    for fn in (lambda s, o, k: agent.mode(s, o), lambda s, o, k: agent.act(s, o, k)[0]):
        traced = jax.make_jaxpr(lambda leaves, o, k, fn=fn: fn(jax.tree.unflatten(treedef, leaves), o, k))
        jaxpr = traced([leaf for _, leaf in flat], obs, key).jaxpr
        read = {id(v) for eqn in jaxpr.eqns for v in eqn.invars} | {id(v) for v in jaxpr.outvars}
        used |= {i for i, v in enumerate(jaxpr.invars[: len(flat)]) if id(v) in read}
    paths = [p for p, _ in flat]
    return [f"agent/{_name(paths[i])}" for i in sorted(used)], abstract


@dataclass(frozen=True)
class Policy:
    """`policy(obs, key=None) -> action`: a run's policy on raw observations (obs_size,) or (B, obs_size).

    `key=None` is the deterministic policy that evaluation runs; a key samples the stochastic one. The action is the
    environment action in [-1, 1] (before the env's actuator). `eval_key` and `env_steps` are the run's, so
    `episode_keys` gives the keys of the episodes its last evaluation ran.
    """

    config: TrainConfig
    run: int  # the run's index in the directory (seed = config.run_seeds[run])
    obs_size: int
    act_size: int
    leaves: Leaves  # this run's leaves (no run axis)
    mode_fn: Callable[..., jax.Array]
    act_fn: Callable[..., jax.Array]

    def __call__(self, obs: jax.Array, key: jax.Array | None = None) -> jax.Array:
        obs = jnp.asarray(obs, jnp.float32)
        batch = obs[None] if obs.ndim == 1 else obs
        out = self.mode_fn(self.leaves, batch) if key is None else self.act_fn(self.leaves, batch, key)
        return out[0] if obs.ndim == 1 else out

    @property
    def seed(self) -> int:
        return self.config.run_seeds[self.run]

    def episode_keys(self, n: int | None = None) -> jax.Array:
        """The reset keys of the run's last evaluation (`training.evaluate`): the first `n` of `eval_episodes`."""
        base = jax.random.fold_in(jnp.asarray(self.leaves["eval_key"]), jnp.asarray(self.leaves["env_steps"]))
        return jax.random.split(base, self.config.eval_episodes)[:n]


def build_policy(config: TrainConfig, obs_size: int, act_size: int, runs: Leaves, run: int) -> Policy:
    """A `Policy` of run `run` from leaves with the run axis first (as a checkpoint or the export holds them)."""
    agent = _agent(config, obs_size, act_size)
    names, abstract = policy_leaf_names(agent, obs_size)
    missing = [n for n in [*names, *_EXTRA] if n not in runs]
    if missing:
        raise ConfigError(f"the saved policy lacks {missing[0]} (+{len(missing) - 1} more): another version's run")
    flat = jax.tree_util.tree_flatten_with_path(abstract)[0]
    paths = [f"agent/{_name(p)}" for p, _ in flat]
    treedef = jax.tree.structure(abstract)
    leaves = {n: np.asarray(runs[n][run]) for n in [*names, *_EXTRA]}
    shapes = {f"agent/{_name(p)}": tuple(x.shape) for p, x in flat}
    bad = next((n for n in names if leaves[n].shape != shapes[n]), None)
    if bad is not None:
        raise ConfigError(
            f"the saved {bad} has shape {leaves[bad].shape}, the run's config.yaml gives {shapes[bad]}: another "
            "version's or configuration's run"
        )

    def state_and_obs(leaves: Leaves, obs: jax.Array) -> tuple[Any, jax.Array]:
        state = jax.tree.unflatten(treedef, [leaves.get(p) for p in paths])
        stats = normalization.RunningStats(*(leaves[f"obs_stats/{k}"] for k in ("count", "mean", "m2")))
        return state, normalization.normalize(stats, obs, config.normalize_obs)  # any clip is the networks'

    @jax.jit
    def mode_fn(leaves: Leaves, obs: jax.Array) -> jax.Array:
        return agent.mode(*state_and_obs(leaves, obs))

    @jax.jit
    def act_fn(leaves: Leaves, obs: jax.Array, key: jax.Array) -> jax.Array:
        state, normed = state_and_obs(leaves, obs)
        return agent.act(state, normed, key)[0]

    return Policy(config, run, obs_size, act_size, leaves, mode_fn, act_fn)


# --------------------------------------------------------------------------------------------- the exported file
def export_bytes(config_yaml: str, obs_size: int, act_size: int, runs: Leaves) -> bytes:
    """`policy.msgpack`'s bytes: the format tag, the config text, the sizes and the leaves (run axis first)."""
    record = {"format": FORMAT, "config": config_yaml, "obs_size": obs_size, "act_size": act_size}
    return serialization.msgpack_serialize({**record, "leaves": {k: np.asarray(v) for k, v in runs.items()}})


def read_export(path: str | Path) -> tuple[str, int, int, Leaves]:
    """(config text, obs_size, act_size, leaves) of a `policy.msgpack`; ConfigError for another format."""
    try:
        record = serialization.msgpack_restore(Path(path).read_bytes())
    except (OSError, ValueError) as err:
        raise ConfigError(f"{path} does not read as a policy file ({err})") from err
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        got = record.get("format") if isinstance(record, dict) else None
        raise ConfigError(f"{path} is not a {FORMAT} file (format {got!r}); it was written by another version")
    return record["config"], int(record["obs_size"]), int(record["act_size"]), dict(record["leaves"])


def pick_run(config: TrainConfig, seed: int | None) -> int:
    """The index of the run with seed `seed` (None: the first run); ConfigError naming the seeds otherwise."""
    if seed is None:
        return 0
    if seed not in config.run_seeds:
        raise ConfigError(f"seed={seed} is not a seed of this run; allowed: {sorted(set(config.run_seeds))}")
    return config.run_seeds.index(seed)
