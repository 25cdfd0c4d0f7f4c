"""TD3 losses (Fujimoto, van Hoof and Meger 2018) as pure functions built by a factory.

The critic regresses both Q networks on the clipped double-Q target with target-policy smoothing,

    a' = clip(mu'(s') + clip(sigma eps, -c, c), -1, 1),   y = scale r + gamma d min_i Q'_i(s', a'),

and the actor ascends Q_1(s, mu(s)) (the first critic only, as in the paper). The policy delay lives in the
agent (`mnse_jax/agents/td3/agent.py`), not here: these losses are the same on every step.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mnse_jax.core.types import Metrics, PyTree, Transition

ApplyFn = Callable[..., jax.Array]


class TD3Losses(NamedTuple):
    critic: Callable[..., tuple[jax.Array, Metrics]]
    actor: Callable[..., tuple[jax.Array, Metrics]]


def smoothed_target_action(action: jax.Array, key: jax.Array, noise: float, noise_clip: float) -> jax.Array:
    """Target-policy smoothing: clip(action + clip(noise * N(0, 1), -noise_clip, noise_clip), -1, 1)."""
    eps = jnp.clip(noise * jax.random.normal(key, action.shape, action.dtype), -noise_clip, noise_clip)
    return jnp.clip(action + eps, -1.0, 1.0)


def make_td3_losses(
    policy_apply: ApplyFn,
    q_apply: ApplyFn,
    *,
    gamma: float,
    reward_scale: float,
    target_noise: float,
    target_noise_clip: float,
) -> TD3Losses:
    """Critic and actor losses; each is `loss(params_being_trained, ...) -> (loss, aux)`.

    `policy_apply(params, obs) -> action in [-1, 1]` is the deterministic actor, `q_apply` returns (2, B).
    """

    def critic_loss(
        q_params: PyTree,
        target_policy_params: PyTree,
        target_q_params: PyTree,
        batch: Transition,
        key: jax.Array,
    ) -> tuple[jax.Array, Metrics]:
        """Twin-critic Bellman error on the clipped double-Q target: 0.5 sum_critics mean_batch (Q - y)^2."""
        q = q_apply(q_params, batch.obs, batch.action)  # (2, B)
        next_action = smoothed_target_action(
            policy_apply(target_policy_params, batch.next_obs), key, target_noise, target_noise_clip
        )  # (B, A)
        q_next = jnp.min(q_apply(target_q_params, batch.next_obs, next_action), axis=0)  # (B,)
        target = jax.lax.stop_gradient(reward_scale * batch.reward + gamma * batch.discount * q_next)
        loss = 0.5 * jnp.sum(jnp.mean((q - target) ** 2, axis=-1))
        return loss, {"q_mean": jnp.mean(q), "target_mean": jnp.mean(target)}

    def actor_loss(policy_params: PyTree, q_params: PyTree, obs: jax.Array) -> tuple[jax.Array, Metrics]:
        """-E[Q_1(s, mu(s))]: the deterministic policy gradient through the first critic."""
        q1 = q_apply(q_params, obs, policy_apply(policy_params, obs))[0]  # (B,)
        return -jnp.mean(q1), {}

    return TD3Losses(critic=critic_loss, actor=actor_loss)
