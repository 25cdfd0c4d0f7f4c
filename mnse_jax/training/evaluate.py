"""Evaluation of any trainer's state: deterministic episodes and the next-state entropy of Definition 4.1."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from mnse_jax.config import TrainConfig
from mnse_jax.core.entropy import knn_entropy
from mnse_jax.core.types import Agent, Metrics
from mnse_jax.envs import Env, State
from mnse_jax.envs.eap_state import eap_of, has_eap, with_eap
from mnse_jax.training.base import Norm


def return_standard_error(returns: jax.Array) -> jax.Array:
    """Standard error of the mean return over one evaluation's episodes, (): the sample standard deviation
    (ddof 1) over sqrt(n). NaN (null in metrics.jsonl) for a single episode, which gives no estimate of it."""
    n = returns.shape[0]
    if n < 2:
        return jnp.full((), jnp.nan, returns.dtype)
    return jnp.std(returns, ddof=1) / jnp.sqrt(n)


def make_evaluate(config: TrainConfig, eval_env: Env, agent: Agent, norm: Norm) -> Callable[[Any], Metrics]:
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
        # tracing costs, and the copies are independent.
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
        if has_eap(state.env_state):  # an EAP sweep: evaluate at this run's EAP (every env holds the same)
            reset = with_eap(reset, eap_of(state.env_state)[0])
        env_state = jax.tree.map(lambda x: x[: config.eval_episodes], reset)
        starts = jax.tree.map(lambda x: x[config.eval_episodes :], reset)

        def body(carry: tuple[State, jax.Array, jax.Array, jax.Array], _: None) -> tuple[Any, jax.Array]:
            env_state, alive, total, success = carry
            action = agent.mode(state.agent, norm(state.obs_stats, env_state.obs))
            nxt = jax.vmap(eval_step)(env_state, action)
            total = total + alive * nxt.reward
            if "success" in nxt.metrics:  # an episode succeeds if it reaches the task's success at any step
                success = jnp.maximum(success, alive * nxt.metrics["success"])
            redundant = jnp.sum(alive * nxt.info["redundant_fraction"])
            return (nxt, alive * (1.0 - nxt.done), total, success), jnp.stack([redundant, jnp.sum(alive)])

        alive = jnp.ones((config.eval_episodes,))
        (_, _, total, success), per_step = jax.lax.scan(
            body, (env_state, alive, jnp.zeros_like(alive), jnp.zeros_like(alive)), None, length=config.episode_length
        )
        counts = jnp.sum(per_step, axis=0)
        extra = {"eval/success_rate": jnp.mean(success)} if "success" in env_state.metrics else {}
        return {
            **extra,
            "eval/episode_return": jnp.mean(total),
            "eval/episode_return_std": jnp.std(total),
            "eval/episode_return_se": return_standard_error(total),
            "eval/episode_length": counts[1] / config.eval_episodes,
            "eval/redundant_fraction": counts[0] / jnp.maximum(counts[1], 1.0),
            "eval/next_state_entropy": next_state_entropy(state, starts, sample_key),
        }

    return evaluate
