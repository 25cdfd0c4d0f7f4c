"""The off-policy trainer (SAC, MNSE, TD3, NovelD, MinRed): environment steps, replay and updates under `lax.scan`.

`make_off_policy_trainer(config)` returns the pure per-seed `Trainer` functions; one vector step acts in every
environment, stores the transitions in the replay buffer, and runs `updates_per_vector_step` gradient updates on
minibatches sampled from it.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from flax import struct

from mnse_jax.agents import registry as algorithms
from mnse_jax.config import TrainConfig
from mnse_jax.core import buffer as buffer_lib
from mnse_jax.core import normalization
from mnse_jax.core.types import Agent, Metrics, PyTree, Transition
from mnse_jax.envs import Env, spec
from mnse_jax.training.base import (
    LoopState,
    Trainer,
    discount,
    loop_fields,
    make_envs,
    observation_norm,
    run_eap,
    strong,
    summarize_chunk,
    track_episodes,
)
from mnse_jax.training.evaluate import make_evaluate


@struct.dataclass
class TrainState(LoopState):
    """Everything that evolves during off-policy training, for one seed: `LoopState` and the replay buffer."""

    buffer: buffer_lib.ReplayBuffer


def make_agent(config: TrainConfig, obs_size: int, act_size: int) -> Agent:
    """The off-policy agent of `config.algo` (its `agents/<algo>/agent.py`), sized for the environment."""
    algorithm = algorithms.get(config.algo)
    if algorithm.trainer != "off_policy":
        off = [a.name for a in algorithms.ALGORITHMS.values() if a.trainer == "off_policy"]
        raise ValueError(f"algo={config.algo!r} has no off-policy agent; allowed: {', '.join(off)}")
    return algorithm.make_agent(config, obs_size, act_size)


def make_update_agent(
    config: TrainConfig, agent: Agent
) -> Callable[[TrainState, jax.Array], tuple[TrainState, Metrics]]:
    """`update_agent(state, key)`: `updates_per_vector_step` updates on minibatches sampled from the buffer.

    `updates_per_vector_step / c` rounds of `agent.update_cycle`'s c functions in order (`update` alone, c = 1,
    unless the agent has a `cycle`), each on its own minibatch; a metric is the mean over the updates that report
    it. The structure is static, so vmapped seeds compute each function only where it runs. The update half of a
    training vector step (the benchmark also times it alone, without the physics).
    """
    norm = observation_norm(config)
    n_updates, cycle = config.updates_per_vector_step, agent.update_cycle
    if n_updates % len(cycle):
        raise ValueError(f"updates_per_vector_step={n_updates} is not a multiple of the agent's cycle ({len(cycle)})")

    def update_agent(state: TrainState, key: jax.Array) -> tuple[TrainState, Metrics]:
        def one_update(update: Callable, agent_state: PyTree, update_key: jax.Array) -> tuple[PyTree, Metrics]:
            sample_key, loss_key = jax.random.split(update_key)
            batch = buffer_lib.sample(state.buffer, sample_key, config.batch_size)
            batch = batch.replace(obs=norm(state.obs_stats, batch.obs), next_obs=norm(state.obs_stats, batch.next_obs))
            return update(agent_state, batch, loss_key)

        def round_of_cycle(agent_state: PyTree, round_keys: jax.Array) -> tuple[PyTree, tuple[Metrics, ...]]:
            out = []
            for update, update_key in zip(cycle, round_keys, strict=True):
                agent_state, m = one_update(update, agent_state, update_key)
                out.append(m)
            return agent_state, tuple(out)

        keys = jax.random.split(key, n_updates)
        rounds = keys.reshape(n_updates // len(cycle), len(cycle), *keys.shape[1:])
        unroll = max(1, config.update_unroll // len(cycle))  # update_unroll counts updates, a round is c
        agent_state, per_fn = jax.lax.scan(round_of_cycle, state.agent, rounds, unroll=unroll)
        names = dict.fromkeys(k for m in per_fn for k in m)  # in order of first appearance
        metrics = {k: jnp.mean(jnp.concatenate([m[k] for m in per_fn if k in m])) for k in names}
        new_state = state.replace(agent=agent_state, updates=state.updates + n_updates)
        return new_state, metrics

    return update_agent


def make_off_policy_trainer(config: TrainConfig, *, env: Env | None = None, eval_env: Env | None = None) -> Trainer:
    """Build the environments, the agent and the pure training functions for `config` (an off-policy algo)."""
    env, eval_env = make_envs(config, env=env, eval_env=eval_env)
    obs_size, act_size = spec(env)
    algorithm = algorithms.get(config.algo)
    agent = make_agent(config, obs_size, act_size)
    n_envs = config.num_envs
    reset_fn, step_fn = jax.vmap(jax.jit(env.reset)), jax.vmap(jax.jit(env.step))  # one wrapper trace: prefill, chunk
    step_metrics = algorithm.step_metrics
    norm = observation_norm(config)

    def init(key: jax.Array) -> TrainState:
        fields = loop_fields(key, agent, reset_fn, n_envs, obs_size)
        # One unbatched transition, only for its shapes: the buffer is shaped after it.
        action, extras = jax.eval_shape(lambda: agent.random_act(fields["agent"], fields["key"], 1))
        one = lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype)
        example = Transition(
            obs=jax.ShapeDtypeStruct((obs_size,), jnp.float32),
            action=one(action),
            reward=jax.ShapeDtypeStruct((), jnp.float32),
            discount=jax.ShapeDtypeStruct((), jnp.float32),
            next_obs=jax.ShapeDtypeStruct((obs_size,), jnp.float32),
            extras=jax.tree.map(one, extras),
        )
        return strong(TrainState(buffer=buffer_lib.init(example, config.buffer_capacity), **fields))

    def env_step(state: TrainState, key: jax.Array, random_actions: bool) -> tuple[TrainState, Metrics]:
        """Act in every environment, store the transitions, track finished episodes."""
        obs = state.env_state.obs  # (E, obs_dim)
        if random_actions:
            action, extras = agent.random_act(state.agent, key, n_envs)
        else:
            action, extras = agent.act(state.agent, norm(state.obs_stats, obs), key)
        nxt = step_fn(state.env_state, action)
        transition = Transition(
            obs=obs,
            action=action,
            reward=nxt.reward,
            discount=discount(nxt),
            next_obs=nxt.info["final_obs"],
            extras=extras,
        )
        fields, metrics = track_episodes(state, nxt)
        new_state = state.replace(
            buffer=buffer_lib.add(state.buffer, transition),
            obs_stats=normalization.update(state.obs_stats, obs) if config.normalize_obs else state.obs_stats,
            **fields,
        )
        if step_metrics is not None:  # the algorithm's own diagnostics of its action extras
            metrics.update(step_metrics(extras, config, run_eap(state, config)))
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
    return Trainer(config, env, eval_env, agent, init=init, prefill=prefill, train_chunk=train_chunk, evaluate=evaluate)
