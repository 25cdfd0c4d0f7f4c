"""The on-policy trainer: vectorized rollouts, the agent's advantage estimate and minibatch epochs, under `lax.scan`.

`make_on_policy_trainer(config)` returns a `Trainer` like the off-policy one (`training.make_trainer` dispatches here
for an algorithm whose registry line says `on_policy`), so the host loop (metrics, evaluation, checkpoints, resume,
vmapped seeds) and the env-step episode bookkeeping (`base.track_episodes`) are shared. Everything algorithm-specific
comes from the agent, an `OnPolicyAgent` (`core.types`): one iteration is `agent.unroll_length` steps of `num_envs`
environments, the values `agent.value` and the advantages `agent.advantages` of that rollout, then `agent.epochs`
passes of `agent.minibatches` minibatch steps (`agent.update`) over the shuffled rollout; one chunk is
`config.steps_per_chunk / agent.unroll_length` iterations. `prefill` is the identity (nothing to collect before
learning).

Normalization follows Stable-Baselines3's VecNormalize: running observation statistics updated with each step's
observations before they are normalized (any clip of the normalized observation is the agent's networks'); with
`agent.normalize_reward`, rewards divided by the running std of the per-env discounted return (clipped to +-10). The
rollout stores normalized observations, so the minibatch epochs see exactly what the policy acted on. docs/ppo.md
explains PPO's choices.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from mnse_jax.agents import registry as algorithms
from mnse_jax.config import TrainConfig
from mnse_jax.core import normalization
from mnse_jax.core.types import Metrics, OnPolicyAgent, PyTree, Transition
from mnse_jax.envs import Env, spec
from mnse_jax.training.base import (
    LoopState,
    Trainer,
    discount,
    loop_fields,
    make_envs,
    observation_norm,
    strong,
    summarize_chunk,
    track_episodes,
)
from mnse_jax.training.evaluate import make_evaluate

REWARD_CLIP = 10.0  # VecNormalize's clip_reward


@struct.dataclass
class OnPolicyTrainState(LoopState):
    """Everything that evolves during on-policy training, for one seed: `LoopState` and the reward normalization's
    statistics."""

    return_stats: normalization.RunningStats  # (1,)-dim statistics of the discounted return (reward scaling)
    discounted_return: jax.Array  # (num_envs,) running discounted return of each env, reset at episode ends


@dataclass(frozen=True)
class OnPolicyTrainer(Trainer):
    """`Trainer` plus one rollout, for inspection and tests."""

    rollout: Callable[[OnPolicyTrainState], tuple[OnPolicyTrainState, Transition]]
    """One rollout, leaves (unroll_length, num_envs, ...), extras with values, advantages and returns."""


def make_on_policy_agent(config: TrainConfig, obs_size: int, act_size: int) -> OnPolicyAgent:
    """The on-policy agent of `config.algo`, sized for the environment; a one-line ValueError for any other."""
    algorithm = algorithms.get(config.algo)
    if algorithm.trainer != "on_policy":
        on = [a.name for a in algorithms.ALGORITHMS.values() if a.trainer == "on_policy"]
        raise ValueError(f"algo={config.algo!r} has no on-policy agent; allowed: {', '.join(on)}")
    agent = algorithm.make_agent(config, obs_size, act_size)
    if not isinstance(agent, OnPolicyAgent):
        raise ValueError(f"algo={config.algo!r}: make_agent returned a {type(agent).__name__}; allowed: OnPolicyAgent")
    unroll = algorithm.unroll_length(config)
    if agent.unroll_length != unroll:
        raise ValueError(
            f"algo={config.algo!r}: agent.unroll_length={agent.unroll_length} differs from its registry line's "
            f"rollout length {unroll}; allowed: the same value"
        )
    if (config.num_envs * unroll) % agent.minibatches:
        raise ValueError(
            f"algo={config.algo!r}: agent.minibatches={agent.minibatches} does not divide num_envs * unroll_length "
            f"= {config.num_envs * unroll}; allowed: a divisor"
        )
    return agent


def make_on_policy_trainer(
    config: TrainConfig, *, env: Env | None = None, eval_env: Env | None = None
) -> OnPolicyTrainer:
    """Build the environments, the agent and the pure training functions for `config` (an on-policy algo)."""
    env, eval_env = make_envs(config, env=env, eval_env=eval_env)
    obs_size, act_size = spec(env)
    agent = make_on_policy_agent(config, obs_size, act_size)
    n_envs, unroll, n_batches = config.num_envs, agent.unroll_length, agent.minibatches
    rollout_size = n_envs * unroll
    minibatch = rollout_size // n_batches
    iterations = config.steps_per_chunk // unroll
    reset_fn, step_fn = jax.vmap(env.reset), jax.vmap(env.step)
    norm = observation_norm(config)

    def init(key: jax.Array) -> OnPolicyTrainState:
        fields = loop_fields(key, agent, reset_fn, n_envs, obs_size)
        state = OnPolicyTrainState(return_stats=normalization.init(1), discounted_return=jnp.zeros((n_envs,)), **fields)
        return strong(state)

    def env_step(state: OnPolicyTrainState, key: jax.Array) -> tuple[OnPolicyTrainState, tuple[Transition, Metrics]]:
        """Normalize, act, step every env; the transition holds normalized obs and the true next obs."""
        obs = state.env_state.obs  # (E, obs_dim)
        obs_stats = normalization.update(state.obs_stats, obs) if config.normalize_obs else state.obs_stats
        obs_n = norm(obs_stats, obs)
        action, extras = agent.act(state.agent, obs_n, key)  # (E, A)
        nxt = step_fn(state.env_state, action)
        done = nxt.done  # (E,)
        reward = config.reward_scale * nxt.reward  # (E,)
        discounted = config.gamma * state.discounted_return + reward
        return_stats = state.return_stats
        if agent.normalize_reward:
            return_stats = normalization.update(return_stats, discounted[:, None])
            reward = jnp.clip(reward / return_stats.std[0], -REWARD_CLIP, REWARD_CLIP)
        transition = Transition(
            obs=obs_n,
            action=action,
            reward=reward,
            discount=discount(nxt),
            next_obs=norm(obs_stats, nxt.info["final_obs"]),
            extras={**extras, "done": done},
        )
        fields, metrics = track_episodes(state, nxt)
        new_state = state.replace(
            obs_stats=obs_stats,
            return_stats=return_stats,
            discounted_return=jnp.where(done > 0, 0.0, discounted),
            **fields,
        )
        return new_state, (transition, metrics)

    def with_advantages(state: OnPolicyTrainState, rollout: Transition) -> Transition:
        """Add collection-time values and the agent's advantages / value targets to the (T, E) rollout's extras."""
        value = agent.value(state.agent, rollout.obs)  # (T, E)
        next_value = agent.value(state.agent, rollout.next_obs)  # (T, E)
        advantage, target = agent.advantages(rollout, value, next_value)  # (T, E) each
        values = {"value": value, "next_value": next_value, "advantage": advantage, "return": target}
        return rollout.replace(extras={**rollout.extras, **values})

    def learn(state: OnPolicyTrainState, data: Transition, key: jax.Array) -> tuple[OnPolicyTrainState, Metrics]:
        """`agent.epochs` passes over the flat rollout (rollout_size, ...) in shuffled minibatches."""

        def epoch(agent_state: PyTree, epoch_key: jax.Array) -> tuple[PyTree, Metrics]:
            perm_key, update_key = jax.random.split(epoch_key)
            perm = jax.random.permutation(perm_key, rollout_size)
            split = lambda x: x[perm].reshape(n_batches, minibatch, *x.shape[1:])
            batches = jax.tree.map(split, data)
            keys = jax.random.split(update_key, n_batches)
            return jax.lax.scan(lambda s, b_k: agent.update(s, *b_k), agent_state, (batches, keys))

        agent_state, metrics = jax.lax.scan(epoch, state.agent, jax.random.split(key, agent.epochs))
        new_state = state.replace(agent=agent_state, updates=state.updates + agent.epochs * n_batches)
        return new_state, jax.tree.map(jnp.mean, metrics)

    def collect(state: OnPolicyTrainState) -> tuple[OnPolicyTrainState, tuple[Transition, Metrics]]:
        """`unroll` vector steps with the current policy, then values and advantages of the rollout."""
        key, rollout_key = jax.random.split(state.key)
        state, (data, metrics) = jax.lax.scan(env_step, state.replace(key=key), jax.random.split(rollout_key, unroll))
        return state, (with_advantages(state, data), metrics)

    def iteration(state: OnPolicyTrainState, _: None) -> tuple[OnPolicyTrainState, tuple[Metrics, Metrics]]:
        """One rollout, then the minibatch epochs on it; the rollout's per-step and the epochs' mean metrics."""
        key, learn_key = jax.random.split(state.key)
        state, (data, env_metrics) = collect(state.replace(key=key))
        flat = jax.tree.map(lambda x: x.reshape(rollout_size, *x.shape[2:]), data)
        state, learn_metrics = learn(state, flat, learn_key)
        return state, (env_metrics, learn_metrics)

    def prefill(state: OnPolicyTrainState) -> OnPolicyTrainState:
        return state

    def train_chunk(state: OnPolicyTrainState) -> tuple[OnPolicyTrainState, Metrics]:
        state, (env_metrics, learn_metrics) = jax.lax.scan(iteration, state, None, length=iterations)
        return state, summarize_chunk(state, {**env_metrics, **learn_metrics})  # (iterations, unroll), (iterations,)

    def rollout(state: OnPolicyTrainState) -> tuple[OnPolicyTrainState, Transition]:
        state, (data, _) = collect(state)
        return state, data

    evaluate = make_evaluate(config, eval_env, agent, norm)
    return OnPolicyTrainer(
        config,
        env,
        eval_env,
        agent,
        init=init,
        prefill=prefill,
        train_chunk=train_chunk,
        evaluate=evaluate,
        rollout=rollout,
    )
