"""PPO's compiled training program: vectorized rollouts, GAE and minibatch epochs, all under `lax.scan`.

`make_ppo_trainer(config)` returns a `Trainer` like the off-policy one (`training.make_trainer` dispatches here for
on-policy algorithms), so the host loop (metrics, evaluation, checkpoints, resume, vmapped seeds) and the env-step
episode bookkeeping (`base.track_episodes`) are shared. One iteration:
`ppo.unroll_length` steps of `num_envs` environments, then `ppo.epochs` passes of `ppo.minibatches` minibatches
over the shuffled rollout; one chunk is `config.steps_per_chunk / ppo_unroll_length` iterations. `prefill` is the
identity (nothing to collect before learning).

Normalization follows Stable-Baselines3's VecNormalize: running observation statistics updated with each step's
observations before they are normalized (and clipped to +-10); with `ppo.normalize_reward`, rewards divided by the
running std of the per-env discounted return (clipped to +-10). The rollout stores normalized observations, so
the minibatch epochs see exactly what the policy acted on. docs/ppo.md explains the choices.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from mnse_jax.agents import registry as algorithms
from mnse_jax.agents.ppo.agent import PPOState
from mnse_jax.agents.ppo.losses import gae
from mnse_jax.config import TrainConfig
from mnse_jax.core import normalization
from mnse_jax.core.types import Metrics, Transition
from mnse_jax.envs import Env, spec
from mnse_jax.training.base import (
    LoopState,
    Trainer,
    discount,
    loop_fields,
    make_envs,
    strong,
    summarize_chunk,
    track_episodes,
)
from mnse_jax.training.evaluate import make_evaluate

OBS_CLIP = 10.0  # VecNormalize's clip_obs
REWARD_CLIP = 10.0  # VecNormalize's clip_reward


@struct.dataclass
class PPOTrainState(LoopState):
    """Everything that evolves during PPO training, for one seed: `LoopState` (`agent` a `PPOState`) and the
    reward normalization's statistics."""

    return_stats: normalization.RunningStats  # (1,)-dim statistics of the discounted return (reward scaling)
    discounted_return: jax.Array  # (num_envs,) running discounted return of each env, reset at episode ends


@dataclass(frozen=True)
class PPOTrainer(Trainer):
    """`Trainer` plus PPO's rollout, for inspection and tests."""

    rollout: Callable[[PPOTrainState], tuple[PPOTrainState, Transition]]
    """One rollout, leaves (ppo_unroll_length, num_envs, ...), extras with values, advantages and returns."""


def make_ppo_trainer(config: TrainConfig, *, env: Env | None = None, eval_env: Env | None = None) -> PPOTrainer:
    """Build the environments, PPO's networks and the pure training functions for `config` (algo=ppo)."""
    algorithm = algorithms.get(config.algo)
    if algorithm.trainer != "on_policy":
        raise ValueError(f"algo={config.algo!r} is not allowed here; allowed: ppo")
    env, eval_env = make_envs(config, env=env, eval_env=eval_env)
    obs_size, act_size = spec(env)
    agent, value_net = algorithm.make_agent(config, obs_size, act_size)
    n_envs, unroll = config.num_envs, config.ppo.unroll_length
    rollout_size = n_envs * unroll
    minibatch = rollout_size // config.ppo.minibatches
    iterations = config.steps_per_chunk // unroll
    reset_fn, step_fn = jax.vmap(env.reset), jax.vmap(env.step)

    def norm(stats: normalization.RunningStats, obs: jax.Array) -> jax.Array:
        if not config.normalize_obs:
            return obs
        return jnp.clip(normalization.normalize(stats, obs), -OBS_CLIP, OBS_CLIP)

    def init(key: jax.Array) -> PPOTrainState:
        fields = loop_fields(key, agent, reset_fn, n_envs, obs_size)
        state = PPOTrainState(return_stats=normalization.init(1), discounted_return=jnp.zeros((n_envs,)), **fields)
        return strong(state)

    def env_step(state: PPOTrainState, key: jax.Array) -> tuple[PPOTrainState, tuple[Transition, Metrics]]:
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
        if config.ppo.normalize_reward:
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

    def with_advantages(state: PPOTrainState, rollout: Transition) -> Transition:
        """Add collection-time values and GAE advantages/returns to the (T, E) rollout's extras."""
        value_params = state.agent.params["value"]
        value = value_net.apply(value_params, rollout.obs)  # (T, E)
        next_value = value_net.apply(value_params, rollout.next_obs)  # (T, E)
        advantage, target = gae(
            rollout.reward,
            value,
            next_value,
            rollout.discount,
            rollout.extras["done"],
            gamma=config.gamma,
            lam=config.ppo.gae_lambda,
        )
        values = {"value": value, "next_value": next_value, "advantage": advantage, "return": target}
        return rollout.replace(extras={**rollout.extras, **values})

    def learn(state: PPOTrainState, data: Transition, key: jax.Array) -> tuple[PPOTrainState, Metrics]:
        """`ppo.epochs` passes over the flat rollout (rollout_size, ...) in shuffled minibatches."""

        def epoch(agent_state: PPOState, epoch_key: jax.Array) -> tuple[PPOState, Metrics]:
            perm_key, update_key = jax.random.split(epoch_key)
            perm = jax.random.permutation(perm_key, rollout_size)
            split = lambda x: x[perm].reshape(config.ppo.minibatches, minibatch, *x.shape[1:])
            batches = jax.tree.map(split, data)
            keys = jax.random.split(update_key, config.ppo.minibatches)
            return jax.lax.scan(lambda s, b_k: agent.update(s, *b_k), agent_state, (batches, keys))

        agent_state, metrics = jax.lax.scan(epoch, state.agent, jax.random.split(key, config.ppo.epochs))
        new_state = state.replace(agent=agent_state, updates=state.updates + config.ppo.epochs * config.ppo.minibatches)
        return new_state, jax.tree.map(jnp.mean, metrics)

    def collect(state: PPOTrainState) -> tuple[PPOTrainState, tuple[Transition, Metrics]]:
        """`unroll` vector steps with the current policy, then values and advantages of the rollout."""
        key, rollout_key = jax.random.split(state.key)
        state, (data, metrics) = jax.lax.scan(env_step, state.replace(key=key), jax.random.split(rollout_key, unroll))
        return state, (with_advantages(state, data), metrics)

    def iteration(state: PPOTrainState, _: None) -> tuple[PPOTrainState, tuple[Metrics, Metrics]]:
        """One rollout, then the minibatch epochs on it; the rollout's per-step and the epochs' mean metrics."""
        key, learn_key = jax.random.split(state.key)
        state, (data, env_metrics) = collect(state.replace(key=key))
        flat = jax.tree.map(lambda x: x.reshape(rollout_size, *x.shape[2:]), data)
        state, learn_metrics = learn(state, flat, learn_key)
        return state, (env_metrics, learn_metrics)

    def prefill(state: PPOTrainState) -> PPOTrainState:
        return state

    def train_chunk(state: PPOTrainState) -> tuple[PPOTrainState, Metrics]:
        state, (env_metrics, learn_metrics) = jax.lax.scan(iteration, state, None, length=iterations)
        return state, summarize_chunk(state, {**env_metrics, **learn_metrics})  # (iterations, unroll), (iterations,)

    def rollout(state: PPOTrainState) -> tuple[PPOTrainState, Transition]:
        state, (data, _) = collect(state)
        return state, data

    evaluate = make_evaluate(config, eval_env, agent, norm)
    return PPOTrainer(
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
