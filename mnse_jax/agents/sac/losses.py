"""Soft actor-critic losses (Haarnoja et al. 2018) as pure functions built by a factory.

`action_fn` maps the policy's squashed sample to the environment action: the identity for SAC, the action map
f_theta for MNSE (whose entropy term is then the inner policy's log-density, as the paper's Algorithm 1 asks).
`log_det_fn` (optional) is sum_d log |df/de| of that map: with it, every entropy term (critic target, actor,
temperature) is the applied action's log pi(a|s) = log pi_i(e|s) - log_det (Eq. 8) instead of the inner one.
`soft_target=False` drops the entropy term from the critic target (MinRed puts its own bonus in the reward).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mnse_jax.core.networks import sample_and_log_prob
from mnse_jax.core.types import Metrics, PyTree, Transition

ApplyFn = Callable[..., jax.Array]
ActionFn = Callable[[jax.Array], jax.Array]
LogDetFn = Callable[[jax.Array], jax.Array]  # (B, A) inner action -> (B,) log |df/de|


def applied_log_prob(log_prob: jax.Array, e: jax.Array, log_det_fn: LogDetFn | None) -> jax.Array:
    """log pi(a|s) = log pi_i(e|s) - log |df/de| (Eq. 8); the inner log density itself when log_det_fn is None."""
    return log_prob if log_det_fn is None else log_prob - log_det_fn(e)


class SACLosses(NamedTuple):
    critic: Callable[..., tuple[jax.Array, Metrics]]
    actor: Callable[..., tuple[jax.Array, Metrics]]
    alpha: Callable[..., tuple[jax.Array, Metrics]]


def make_sac_losses(
    policy_apply: ApplyFn,
    q_apply: ApplyFn,
    *,
    gamma: float,
    reward_scale: float,
    target_entropy: float,
    soft_target: bool = True,
) -> SACLosses:
    """Critic, actor and temperature losses; each is `loss(params_being_trained, ...) -> (loss, aux)`.

    With `soft_target=False` the critic target is r + gamma d min Q'(s', a'), without -alpha log pi(a'|s').
    """

    def critic_loss(
        q_params: PyTree,
        policy_params: PyTree,
        target_q_params: PyTree,
        alpha: jax.Array,
        batch: Transition,
        key: jax.Array,
        action_fn: ActionFn,
        log_det_fn: LogDetFn | None = None,
    ) -> tuple[jax.Array, Metrics]:
        """Twin-critic soft Bellman error, 0.5 * sum_critics mean_batch (Q - y)^2."""
        q = q_apply(q_params, batch.obs, batch.action)  # (2, B)
        loc, scale = policy_apply(policy_params, batch.next_obs)
        e_next, log_prob_next = sample_and_log_prob(loc, scale, key)  # (B, A), (B,)
        log_prob_next = applied_log_prob(log_prob_next, e_next, log_det_fn)
        q_next = jnp.min(q_apply(target_q_params, batch.next_obs, action_fn(e_next)), axis=0)  # (B,)
        soft_value = q_next - alpha * log_prob_next if soft_target else q_next
        target = jax.lax.stop_gradient(reward_scale * batch.reward + gamma * batch.discount * soft_value)
        loss = 0.5 * jnp.sum(jnp.mean((q - target) ** 2, axis=-1))
        return loss, {"q_mean": jnp.mean(q), "target_mean": jnp.mean(target)}

    def actor_loss(
        policy_params: PyTree,
        q_params: PyTree,
        alpha: jax.Array,
        obs: jax.Array,
        key: jax.Array,
        action_fn: ActionFn,
        log_det_fn: LogDetFn | None = None,
    ) -> tuple[jax.Array, Metrics]:
        """E[alpha log pi(e|s) - min_i Q_i(s, action_fn(e))], e reparameterized (log pi(a|s) with log_det_fn)."""
        loc, scale = policy_apply(policy_params, obs)
        e, log_prob = sample_and_log_prob(loc, scale, key)
        log_prob = applied_log_prob(log_prob, e, log_det_fn)
        q = jnp.min(q_apply(q_params, obs, action_fn(e)), axis=0)  # (B,)
        loss = jnp.mean(alpha * log_prob - q)
        return loss, {"log_prob": log_prob, "e": e}

    def alpha_loss(log_alpha: jax.Array, log_prob: jax.Array) -> tuple[jax.Array, Metrics]:
        """-alpha * E[log pi + target_entropy]: alpha grows while the entropy is below its target."""
        gap = jnp.mean(jax.lax.stop_gradient(log_prob)) + target_entropy
        return -jnp.exp(log_alpha) * gap, {}

    return SACLosses(critic=critic_loss, actor=actor_loss, alpha=alpha_loss)
