"""The compiled training program: environment steps and gradient updates under `lax.scan`.

`make_trainer(config)` returns pure, per-seed functions. The host (see `mnse_jax.run`) jits them, vmaps them over
seeds and only sees whole chunks; `Trainer.train(key)` is the whole run as one pure function, so
`jax.jit(jax.vmap(trainer.train))(keys)` trains many seeds in one program.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State
from flax import struct

from mnse_jax import algorithms, normalization
from mnse_jax import buffer as buffer_lib
from mnse_jax.agents import make_agent
from mnse_jax.config import TrainConfig
from mnse_jax.entropy import knn_entropy
from mnse_jax.envs import make as make_env
from mnse_jax.envs import make_pair as make_env_pair
from mnse_jax.envs import spec
from mnse_jax.types import Agent, Metrics, PyTree, Transition


@struct.dataclass
class TrainState:
    """Everything that evolves during training, for one seed."""

    agent: PyTree
    buffer: buffer_lib.ReplayBuffer
    env_state: State  # batched over num_envs
    obs_stats: normalization.RunningStats
    key: jax.Array
    eval_key: jax.Array  # fixed: evaluation never consumes the training key
    env_steps: jax.Array  # () int32
    updates: jax.Array  # () int32
    episode_return: jax.Array  # (num_envs,) return of the running episode of each environment


@dataclass(frozen=True)
class Trainer:
    """Pure per-seed functions of one configuration."""

    config: TrainConfig
    env: Env
    eval_env: Env
    agent: Agent
    obs_size: int
    act_size: int
    init: Callable[[jax.Array], TrainState]
    """key -> initial state (networks, empty buffer, reset environments)."""
    prefill: Callable[[TrainState], TrainState]
    """`config.prefill_steps` vector steps of uniform random actions, no updates."""
    train_chunk: Callable[[TrainState], tuple[TrainState, Metrics]]
    """`config.steps_per_chunk` vector steps, each followed by `updates_per_vector_step` updates."""
    evaluate: Callable[[TrainState], Metrics]
    """Deterministic policy on `eval_episodes` fresh episodes."""
    train: Callable[[jax.Array], tuple[TrainState, Metrics]]
    """The whole run: init, prefill, every chunk, each followed by an evaluation; metrics stacked over chunks."""


def _strong(tree: PyTree) -> PyTree:
    """Drop weak types so a state restored from disk has exactly the same avals (no retrace)."""
    return jax.tree.map(lambda x: jnp.asarray(x, dtype=jnp.result_type(x)), tree)


def _mean_over_finished(total: jax.Array, count: jax.Array) -> jax.Array:
    return jnp.where(count > 0, total / jnp.maximum(count, 1), jnp.nan)


def make_envs(config: TrainConfig, *, env: Env | None = None, eval_env: Env | None = None) -> tuple[Env, Env]:
    """The auto-resetting training env and the evaluation env (no auto-reset) of `config`, unless given."""
    env_kwargs: dict[str, Any] = dict(
        actuator=config.actuator,
        eap=config.eap,
        backend=config.backend,
        episode_length=config.episode_length,
        solver_iterations=config.solver_iterations,
        ls_iterations=config.ls_iterations,
    )
    if env is None and eval_env is None:  # one trace of the physics for both (envs.TracedOnce)
        return make_env_pair(config.env, **env_kwargs)
    env = env or make_env(config.env, **env_kwargs)
    eval_env = eval_env or make_env(config.env, auto_reset=False, **env_kwargs)
    return env, eval_env


def make_evaluate(
    config: TrainConfig, eval_env: Env, agent: Agent, norm: Callable[[normalization.RunningStats, jax.Array], jax.Array]
) -> Callable[[Any], Metrics]:
    """`evaluate(state)`: deterministic returns and the next-state entropy, for any algorithm's train state.

    `state` needs `agent`, `obs_stats`, `eval_key` and `env_steps`; `norm(stats, raw obs)` is what the policy sees.
    `eval_env` may also be an auto-resetting env: an episode's steps after its first `done` are masked out, and the
    next-state entropy reads the true next observation (`info["final_obs"]`).
    """

    # Jitted once, so every call site below reuses one Python trace of the wrapper stack per state shape (vmap
    # batches the traced program). The MJX code inside is traced once for this and the training env by their shared
    # envs.TracedOnce layer, where `make_pair` built them; these jits also cover an env given without one. XLA still
    # compiles each call site.
    eval_reset, eval_step = jax.jit(eval_env.reset), jax.jit(eval_env.step)

    def next_state_entropy(state: Any, starts: State, sample_key: jax.Array) -> jax.Array:
        """kNN estimate of H(S_t+1 | S_t = s, pi) (Definition 4.1), averaged over the fixed start states s."""

        n_states, n_samples = config.nse_states, config.nse_samples
        tiled = jax.tree.map(lambda x: jnp.broadcast_to(x[:, None], (n_states, n_samples, *x.shape[1:])), starts)

        def sample_actions(obs: jax.Array, key: jax.Array) -> jax.Array:
            return agent.act(state.agent, norm(state.obs_stats, obs), key)[0]  # (K, A)

        keys = jax.random.split(jax.random.fold_in(sample_key, state.env_steps), n_states)
        actions = jax.vmap(sample_actions)(tiled.obs, keys)  # (S, K, A)
        # One vmap over all S * K copies: batching the MJX step once more per nested vmap level is what its
        # tracing costs (attempt 16), and the copies are independent.
        flat = jax.tree.map(lambda x: jnp.reshape(x, (n_states * n_samples, *x.shape[2:])), (tiled, actions))
        nxt = jax.vmap(eval_step)(*flat)
        next_obs = nxt.info.get("final_obs", nxt.obs)  # (S * K, obs): before any auto-reset
        next_obs = jnp.reshape(next_obs, (n_states, n_samples, -1))
        return jnp.mean(jax.vmap(lambda x: knn_entropy(x, k=3, min_dist=1e-6))(next_obs))

    def evaluate(state: Any) -> Metrics:
        eval_keys = jax.random.split(jax.random.fold_in(state.eval_key, state.env_steps), config.eval_episodes)
        probe_key, sample_key = jax.random.split(jax.random.fold_in(state.eval_key, 7))
        probe_keys = jax.random.split(probe_key, config.nse_states)  # the same start states every call
        # One reset for the evaluation episodes and the entropy's start states: each reset call site is another
        # copy of the MJX code for XLA to compile.
        reset = jax.vmap(eval_reset)(jnp.concatenate([eval_keys, probe_keys]))
        env_state = jax.tree.map(lambda x: x[: config.eval_episodes], reset)
        starts = jax.tree.map(lambda x: x[config.eval_episodes :], reset)

        def body(carry: tuple[State, jax.Array, jax.Array], _: None) -> tuple[Any, jax.Array]:
            env_state, alive, total = carry
            action = agent.mode(state.agent, norm(state.obs_stats, env_state.obs))
            nxt = jax.vmap(eval_step)(env_state, action)
            total = total + alive * nxt.reward
            redundant = jnp.sum(alive * nxt.info["redundant_fraction"])
            return (nxt, alive * (1.0 - nxt.done), total), jnp.stack([redundant, jnp.sum(alive)])

        alive = jnp.ones((config.eval_episodes,))
        (_, _, total), per_step = jax.lax.scan(
            body, (env_state, alive, jnp.zeros_like(alive)), None, length=config.episode_length
        )
        counts = jnp.sum(per_step, axis=0)
        return {
            "eval/episode_return": jnp.mean(total),
            "eval/episode_return_std": jnp.std(total),
            "eval/episode_length": counts[1] / config.eval_episodes,
            "eval/redundant_fraction": counts[0] / jnp.maximum(counts[1], 1.0),
            "eval/next_state_entropy": next_state_entropy(state, starts, sample_key),
        }

    return evaluate


def summarize_chunk(state: Any, metrics: Metrics) -> Metrics:
    """Per-chunk means of per-step metrics; the return over the episodes that finished in the chunk; counters."""
    finished = jnp.sum(metrics.pop("finished_episodes"))
    summary = {k: jnp.mean(v) for k, v in metrics.items() if k != "finished_return"}
    summary["train/episode_return"] = _mean_over_finished(jnp.sum(metrics["finished_return"]), finished)
    summary["train/episodes"] = finished
    summary["env_steps"] = state.env_steps
    summary["updates"] = state.updates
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


def observation_norm(config: TrainConfig) -> Callable[[normalization.RunningStats, jax.Array], jax.Array]:
    """`norm(stats, raw obs)`: what the off-policy agents see (the running normalization, if `normalize_obs`)."""

    def norm(stats: normalization.RunningStats, obs: jax.Array) -> jax.Array:
        return normalization.normalize(stats, obs, config.normalize_obs)

    return norm


def make_update_agent(
    config: TrainConfig, agent: Agent
) -> Callable[[TrainState, jax.Array], tuple[TrainState, Metrics]]:
    """`update_agent(state, key)`: `updates_per_vector_step` updates on minibatches sampled from the buffer.

    The update half of a training vector step (the benchmark also times it alone, without the physics).
    """
    norm = observation_norm(config)

    def update_agent(state: TrainState, key: jax.Array) -> tuple[TrainState, Metrics]:
        def one_update(agent_state: PyTree, update_key: jax.Array) -> tuple[PyTree, Metrics]:
            sample_key, loss_key = jax.random.split(update_key)
            batch = buffer_lib.sample(state.buffer, sample_key, config.batch_size)
            batch = batch.replace(obs=norm(state.obs_stats, batch.obs), next_obs=norm(state.obs_stats, batch.next_obs))
            return agent.update(agent_state, batch, loss_key)

        keys = jax.random.split(key, config.updates_per_vector_step)
        agent_state, metrics = jax.lax.scan(one_update, state.agent, keys, unroll=config.update_unroll)
        new_state = state.replace(agent=agent_state, updates=state.updates + config.updates_per_vector_step)
        return new_state, jax.tree.map(jnp.mean, metrics)

    return update_agent


def make_trainer(config: TrainConfig, *, env: Env | None = None, eval_env: Env | None = None) -> Trainer:
    """Build the environment, the agent and the pure training functions for `config`."""
    if config.algo == "ppo":  # on-policy: its own rollout/epoch program, the same Trainer interface
        from mnse_jax.training.on_policy import make_ppo_trainer

        return make_ppo_trainer(config, env=env, eval_env=eval_env)
    env, eval_env = make_envs(config, env=env, eval_env=eval_env)
    obs_size, act_size = spec(env)
    agent = make_agent(config, obs_size, act_size)
    n_envs = config.num_envs
    reset_fn, step_fn = jax.vmap(jax.jit(env.reset)), jax.vmap(jax.jit(env.step))  # one wrapper trace: prefill, chunk
    algorithm = algorithms.get(config.algo)
    step_metrics = algorithm.load("step_metrics") if algorithm.step_metrics else None

    norm = observation_norm(config)

    def init(key: jax.Array) -> TrainState:
        agent_key, env_key, eval_key, key = jax.random.split(key, 4)
        agent_state = agent.init(agent_key)
        env_state = reset_fn(jax.random.split(env_key, n_envs))
        # One unbatched transition, only for its shapes: the buffer is shaped after it.
        action, extras = jax.eval_shape(lambda: agent.random_act(agent_state, key, 1))
        one = lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype)
        example = Transition(
            obs=jax.ShapeDtypeStruct((obs_size,), jnp.float32),
            action=one(action),
            reward=jax.ShapeDtypeStruct((), jnp.float32),
            discount=jax.ShapeDtypeStruct((), jnp.float32),
            next_obs=jax.ShapeDtypeStruct((obs_size,), jnp.float32),
            extras=jax.tree.map(one, extras),
        )
        state = TrainState(
            agent=agent_state,
            buffer=buffer_lib.init(example, config.buffer_capacity),
            env_state=env_state,
            obs_stats=normalization.init(obs_size),
            key=key,
            eval_key=eval_key,
            env_steps=jnp.zeros((), jnp.int32),
            updates=jnp.zeros((), jnp.int32),
            episode_return=jnp.zeros((n_envs,), jnp.float32),
        )
        return _strong(state)

    def env_step(state: TrainState, key: jax.Array, random_actions: bool) -> tuple[TrainState, Metrics]:
        """Act in every environment, store the transitions, track finished episodes."""
        obs = state.env_state.obs  # (E, obs_dim)
        if random_actions:
            action, extras = agent.random_act(state.agent, key, n_envs)
        else:
            action, extras = agent.act(state.agent, norm(state.obs_stats, obs), key)
        nxt = step_fn(state.env_state, action)
        done, truncation = nxt.done, nxt.info["truncation"]  # (E,), (E,)
        transition = Transition(
            obs=obs,
            action=action,
            reward=nxt.reward,
            discount=1.0 - done * (1.0 - truncation),
            next_obs=nxt.info["final_obs"],
            extras=extras,
        )
        returns = state.episode_return + nxt.reward
        stats = normalization.update(state.obs_stats, obs) if config.normalize_obs else state.obs_stats
        new_state = state.replace(
            buffer=buffer_lib.add(state.buffer, transition),
            env_state=nxt,
            obs_stats=stats,
            env_steps=state.env_steps + n_envs,
            episode_return=jnp.where(done > 0, 0.0, returns),
        )
        metrics = {
            "finished_return": jnp.sum(jnp.where(done > 0, returns, 0.0)),
            "finished_episodes": jnp.sum(done),
            "redundant_fraction": jnp.mean(nxt.info["redundant_fraction"]),
        }
        if step_metrics is not None:  # the algorithm's own diagnostics of its action extras
            metrics.update(step_metrics(extras, config))
        return new_state, metrics

    update_agent = make_update_agent(config, agent)

    def prefill(state: TrainState) -> TrainState:
        def body(state: TrainState, _: None) -> tuple[TrainState, None]:
            key, act_key = jax.random.split(state.key)
            state, _ = env_step(state.replace(key=key), act_key, random_actions=True)
            return state, None

        state, _ = jax.lax.scan(body, state, None, length=config.prefill_steps)
        return state

    def train_chunk(state: TrainState) -> tuple[TrainState, Metrics]:
        def body(state: TrainState, _: None) -> tuple[TrainState, Metrics]:
            key, act_key, update_key = jax.random.split(state.key, 3)
            state, env_metrics = env_step(state.replace(key=key), act_key, random_actions=False)
            state, update_metrics = update_agent(state, update_key)
            return state, {**env_metrics, **update_metrics}

        state, metrics = jax.lax.scan(body, state, None, length=config.steps_per_chunk)
        return state, summarize_chunk(state, metrics)

    evaluate = make_evaluate(config, eval_env, agent, norm)

    def train(key: jax.Array) -> tuple[TrainState, Metrics]:
        return scan_chunks(prefill(init(key)), train_chunk, evaluate, config.num_chunks)

    return Trainer(
        config=config,
        env=env,
        eval_env=eval_env,
        agent=agent,
        obs_size=obs_size,
        act_size=act_size,
        init=init,
        prefill=prefill,
        train_chunk=train_chunk,
        evaluate=evaluate,
        train=train,
    )
