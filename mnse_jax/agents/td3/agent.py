"""TD3 (Fujimoto et al. 2018) as an `Agent`: deterministic tanh actor, twin critics, clipped double-Q target,
target-policy smoothing, Gaussian exploration noise and a delayed actor and target update.

The delay counts this agent's own updates (`TD3State.steps`) and selects with `lax.cond`, so the whole run
stays one compiled scan: update k (1-based) steps the critic; when k is a multiple of `td3.policy_delay` it also
steps the actor and moves both targets (Polyak); otherwise actor, its optimizer state and targets stay put.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from mnse_jax.agents.td3.losses import make_td3_losses
from mnse_jax.config import TrainConfig
from mnse_jax.core.networks import MLP, TwinQ, init_actor_critic, uniform_action
from mnse_jax.core.types import Agent, Metrics, PyTree, Transition
from mnse_jax.core.update import gradient_update, polyak


@struct.dataclass
class TD3State:
    """Parameters, targets and optimizer states of TD3, and the number of updates done (for the delay)."""

    policy: PyTree
    target_policy: PyTree
    q: PyTree
    target_q: PyTree
    policy_opt: PyTree
    q_opt: PyTree
    steps: jax.Array  # () int32


class DeterministicPolicy(nn.Module):
    """obs (..., obs_dim) -> action (..., act_dim) in [-1, 1]: an MLP with a tanh output."""

    act_dim: int
    hidden: Sequence[int] = (400, 300)
    activation: str = "relu"

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return jnp.tanh(MLP(self.hidden, self.act_dim, self.activation)(obs))


def exploration_action(action: jax.Array, key: jax.Array, noise: float) -> jax.Array:
    """clip(action + noise * N(0, 1), -1, 1): TD3's Gaussian exploration."""
    return jnp.clip(action + noise * jax.random.normal(key, action.shape, action.dtype), -1.0, 1.0)


def make_agent(config: TrainConfig, obs_size: int, act_size: int) -> Agent:
    """TD3 as an `Agent`; `config.actor_lr` / `critic_lr` / `tau` / `gamma` are shared with SAC's fields."""
    policy_net = DeterministicPolicy(act_size, tuple(config.hidden), config.activation)
    q_net = TwinQ(tuple(config.hidden), config.activation, layer_norm=config.critic_layer_norm)
    policy_tx, q_tx = optax.adam(config.actor_lr), optax.adam(config.critic_lr)
    losses = make_td3_losses(
        policy_net.apply,
        q_net.apply,
        gamma=config.gamma,
        reward_scale=config.reward_scale,
        target_noise=config.td3.target_noise,
        target_noise_clip=config.td3.target_noise_clip,
    )
    critic_step = gradient_update(losses.critic, q_tx)
    actor_step = gradient_update(losses.actor, policy_tx)

    def init(key: jax.Array) -> TD3State:
        policy, q = init_actor_critic(policy_net, q_net, key, obs_size, act_size)
        return TD3State(
            policy=policy,
            target_policy=policy,
            q=q,
            target_q=q,
            policy_opt=policy_tx.init(policy),
            q_opt=q_tx.init(q),
            steps=jnp.zeros((), jnp.int32),
        )

    def update(state: TD3State, batch: Transition, key: jax.Array) -> tuple[TD3State, Metrics]:
        """Critic every step; actor (against the new critic) and both targets every `td3.policy_delay`-th step."""
        q, q_opt, critic_loss, critic_aux = critic_step(
            state.q, state.q_opt, state.target_policy, state.target_q, batch, key
        )
        steps = state.steps + 1

        def delayed(s: TD3State) -> tuple[TD3State, jax.Array]:
            policy, policy_opt, actor_loss, _ = actor_step(s.policy, s.policy_opt, q, batch.obs)
            moved = s.replace(
                policy=policy,
                policy_opt=policy_opt,
                target_policy=polyak(s.target_policy, policy, config.tau),
                target_q=polyak(s.target_q, q, config.tau),
            )
            return moved, actor_loss

        def skipped(s: TD3State) -> tuple[TD3State, jax.Array]:
            return s, losses.actor(s.policy, q, batch.obs)[0]  # the loss is still reported, nothing moves

        new_state, actor_loss = jax.lax.cond(steps % config.td3.policy_delay == 0, delayed, skipped, state)
        metrics = {
            "critic_loss": critic_loss,
            "actor_loss": actor_loss,
            "q_mean": critic_aux["q_mean"],
            "target_mean": critic_aux["target_mean"],
        }
        return new_state.replace(q=q, q_opt=q_opt, steps=steps), metrics

    def act(state: TD3State, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        return exploration_action(policy_net.apply(state.policy, obs), key, config.td3.exploration_noise), {}

    def act_mode(state: TD3State, obs: jax.Array) -> jax.Array:
        return policy_net.apply(state.policy, obs)

    def random_act(state: TD3State, key: jax.Array, n: int) -> tuple[jax.Array, dict[str, jax.Array]]:
        return uniform_action(key, n, act_size), {}

    return Agent(init=init, act=act, mode=act_mode, random_act=random_act, update=update)
