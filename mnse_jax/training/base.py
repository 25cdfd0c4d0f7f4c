"""What every trainer shares: the `Trainer` interface, the state fields of the env loop, one env step's episode
bookkeeping, the environment pair, observation normalization and the chunk scan.

A trainer is pure per-seed functions of one configuration (`Trainer`); the off-policy trainer
(`training.off_policy`) and the on-policy one (`training.on_policy`) build one each, and the host loop
(`runner.loop`) jits them, vmaps them over seeds and only sees whole chunks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from mnse_jax.config import TrainConfig
from mnse_jax.core import normalization
from mnse_jax.core.types import Agent, Metrics, PyTree
from mnse_jax.envs import Env, State
from mnse_jax.envs import make as make_env
from mnse_jax.envs import make_pair as make_env_pair
from mnse_jax.envs.eap_state import eap_of, has_eap
from mnse_jax.training.guard import finite_report

Norm = Callable[[normalization.RunningStats, jax.Array], jax.Array]
"""`norm(stats, raw obs)`: the observation the policy sees."""


@struct.dataclass
class LoopState:
    """The fields of a train state that the env loop, the evaluation and the chunk summary read, for one seed.

    A trainer's state subclasses it and adds its own fields after these.
    """

    agent: PyTree

    env_state: State  # batched over num_envs
    obs_stats: normalization.RunningStats
    key: jax.Array
    eval_key: jax.Array  # fixed: evaluation never consumes the training key
    env_steps: jax.Array  # () int32
    updates: jax.Array  # () int32, gradient steps
    episode_return: jax.Array  # (num_envs,) undiscounted, unscaled return of the running episode of each env


@dataclass(frozen=True, eq=False)
class Trainer:
    """Pure per-seed functions of one configuration, generic over the train state (hashed by identity)."""

    config: TrainConfig
    env: Env
    eval_env: Env
    agent: Agent
    init: Callable[[jax.Array], Any]
    """key -> initial state (networks, reset environments, and the trainer's own fields)."""
    prefill: Callable[[Any], Any]
    """Off-policy: `config.prefill_steps` vector steps of uniform random actions, no updates; on-policy: identity."""
    train_chunk: Callable[[Any], tuple[Any, Metrics]]
    """`config.steps_per_chunk` vector steps and the updates between them; per-chunk metrics."""
    evaluate: Callable[[Any], Metrics]
    """Deterministic policy on `eval_episodes` fresh episodes, and the next-state entropy."""

    def train(self, key: jax.Array) -> tuple[Any, Metrics]:
        """The whole run: init, prefill, every chunk, each followed by an evaluation; metrics stacked over chunks.

        Pure, so `jax.jit(jax.vmap(trainer.train))(keys)` trains many seeds in one program.
        """
        return scan_chunks(self.prefill(self.init(key)), self.train_chunk, self.evaluate, self.config.num_chunks)


def strong(tree: PyTree) -> PyTree:
    """Drop weak types so a state restored from disk has exactly the same avals (no retrace)."""
    return jax.tree.map(lambda x: jnp.asarray(x, dtype=jnp.result_type(x)), tree)


def loop_fields(
    key: jax.Array, agent: Agent, reset: Callable[[jax.Array], State], num_envs: int, obs_size: int
) -> dict[str, Any]:
    """The initial `LoopState` fields: a fresh agent, `num_envs` reset environments, zero counters.

    `reset` is batched over keys. The training key is the last of four splits of `key`, as it always was.
    """
    agent_key, env_key, eval_key, key = jax.random.split(key, 4)
    return dict(
        agent=agent.init(agent_key),
        env_state=reset(jax.random.split(env_key, num_envs)),
        obs_stats=normalization.init(obs_size),
        key=key,
        eval_key=eval_key,
        env_steps=jnp.zeros((), jnp.int32),
        updates=jnp.zeros((), jnp.int32),
        episode_return=jnp.zeros((num_envs,), jnp.float32),
    )


def track_episodes(state: LoopState, nxt: State) -> tuple[dict[str, Any], Metrics]:
    """One vector env step's bookkeeping: the new `LoopState` fields and the step's episode metrics.

    The fields are the stepped env state, `env_steps` counted up by the number of envs and each env's running
    return, reset where its episode ended. The metrics are the summed return and the number of the episodes that
    ended in this step (`summarize_chunk` averages them per chunk) and the mean redundant-action fraction; for
    tasks with a success flag also the number of ended episodes that succeeded at some step.
    """
    done = nxt.done  # (E,)
    returns = state.episode_return + nxt.reward  # (E,)
    fields = dict(
        env_state=nxt,
        env_steps=state.env_steps + done.shape[0],
        episode_return=jnp.where(done > 0, 0.0, returns),
    )
    metrics = {
        "finished_return": jnp.sum(jnp.where(done > 0, returns, 0.0)),
        "finished_episodes": jnp.sum(done),
        "redundant_fraction": jnp.mean(nxt.info["redundant_fraction"]),
    }
    if "episode_success" in nxt.metrics:  # tasks with a success flag (Meta-World): episodes that ever succeeded
        metrics["finished_success"] = jnp.sum(jnp.where(done > 0, nxt.metrics["episode_success"], 0.0))
    return fields, metrics


def discount(nxt: State) -> jax.Array:
    """(E,) 0 where the step terminated an episode, 1 otherwise (a time-limit truncation keeps 1)."""
    return 1.0 - nxt.done * (1.0 - nxt.info["truncation"])


def worlds(config: TrainConfig) -> int:
    """The most envs one call of the compiled program steps together: every run's training envs, evaluation
    episodes plus entropy start states, or entropy samples (it sizes the Meta-World envs' contact buffer)."""
    per_run = max(config.num_envs, config.eval_episodes + config.nse_states, config.nse_states * config.nse_samples)
    return config.num_runs * per_run


def env_kwargs(config: TrainConfig, n_worlds: int | None) -> dict[str, Any]:
    """The `envs.make` keywords of `config`'s environment (what every stack of the run is built with)."""
    return dict(
        actuator=config.actuator,
        eap=config.eap,
        backend=config.backend,
        episode_length=config.episode_length,
        solver_iterations=config.solver_iterations,
        ls_iterations=config.ls_iterations,
        ctrl_cost_on=config.ctrl_cost_on,
        worlds=n_worlds,
        eap_in_state=config.eaps is not None,  # an EAP sweep: each run's EAP is a traced value of its env states
        oracle_map=config.oracle_map,
    )


def make_envs(config: TrainConfig, *, env: Env | None = None, eval_env: Env | None = None) -> tuple[Env, Env]:
    """The auto-resetting training env and the evaluation env (no auto-reset) of `config`, unless given."""
    kwargs = env_kwargs(config, worlds(config))
    if env is None and eval_env is None:  # one trace of the physics for both (envs.TracedOnce)
        return make_env_pair(config.env, **kwargs)
    env = env or make_env(config.env, **kwargs)
    eval_env = eval_env or make_env(config.env, auto_reset=False, **kwargs)
    return env, eval_env


def run_eap(state: LoopState, config: TrainConfig) -> float | jax.Array:
    """The EAP of this run: the constant `config.eap`, or (num_envs, 1) from the env states in an `eaps` sweep."""
    return eap_of(state.env_state)[:, None] if has_eap(state.env_state) else config.eap


def observation_norm(config: TrainConfig) -> Norm:
    """`norm(stats, raw obs)`: what the off-policy agents see (the running normalization, if `normalize_obs`)."""

    def norm(stats: normalization.RunningStats, obs: jax.Array) -> jax.Array:
        return normalization.normalize(stats, obs, config.normalize_obs)

    return norm


def _mean_over_finished(total: jax.Array, count: jax.Array) -> jax.Array:
    return jnp.where(count > 0, total / jnp.maximum(count, 1), jnp.nan)


def summarize_chunk(state: LoopState, metrics: Metrics) -> Metrics:
    """Per-chunk means of per-step metrics; the return over the episodes that finished in the chunk; counters."""
    finished = jnp.sum(metrics.pop("finished_episodes"))
    succeeded = metrics.pop("finished_success", None)
    summary = {k: jnp.mean(v) for k, v in metrics.items() if k != "finished_return"}
    summary["train/episode_return"] = _mean_over_finished(jnp.sum(metrics["finished_return"]), finished)
    if succeeded is not None:
        summary["train/success_rate"] = _mean_over_finished(jnp.sum(succeeded), finished)
    summary["train/episodes"] = finished
    summary["env_steps"] = state.env_steps
    summary["updates"] = state.updates
    summary.update(finite_report(summary, state))  # NaN / inf flags of this chunk (training.guard)
    return summary


def scan_chunks(
    state: PyTree,
    train_chunk: Callable[[PyTree], tuple[PyTree, Metrics]],
    evaluate: Callable[[PyTree], Metrics],
    num_chunks: int,
) -> tuple[PyTree, Metrics]:
    """Every chunk followed by an evaluation, under one scan: metrics stacked over chunks."""

    def chunk_and_eval(state: PyTree, _: jax.Array) -> tuple[PyTree, Metrics]:
        state, metrics = train_chunk(state)
        return state, {**metrics, **evaluate(state)}

    return jax.lax.scan(chunk_and_eval, state, jnp.arange(num_chunks))
