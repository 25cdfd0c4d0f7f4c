"""PPO (Schulman et al. 2017) as pure functions: GAE(lambda), the clipped surrogate and the combined loss.

The policy is a Gaussian whose sample is clipped to the action bounds by the caller (as in Stable-Baselines3,
whose RL-Zoo settings the paper's PPO baseline uses); log-densities and the entropy are those of the Gaussian
before the clip.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import jax.numpy as jnp

from mnse_jax.core.types import Metrics, PyTree, Transition

ApplyFn = Callable[..., jax.Array]
LOG_2PI = math.log(2.0 * math.pi)


def gaussian_log_prob(loc: jax.Array, log_std: jax.Array, u: jax.Array) -> jax.Array:
    """log N(u; loc, exp(log_std)^2), summed over the action axis: (...,)."""
    z = (u - loc) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * LOG_2PI, axis=-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    """Differential entropy of a diagonal Gaussian, summed over the action axis: (...,)."""
    return jnp.sum(log_std + 0.5 * (1.0 + LOG_2PI), axis=-1)


def gae(
    reward: jax.Array,
    value: jax.Array,
    next_value: jax.Array,
    discount: jax.Array,
    done: jax.Array,
    *,
    gamma: float,
    lam: float,
) -> tuple[jax.Array, jax.Array]:
    """Generalized advantage estimates and value targets over a rollout, all arrays (T, ...).

    `next_value[t]` is V of the true s_{t+1} (the pre-reset observation at a time limit); `discount[t]` is 0 at a
    termination, so a truncated step still bootstraps; `done[t]` (termination or truncation) cuts the recursion,
    since s_{t+1} of the next row then belongs to a new episode:

        delta_t = r_t + gamma * discount_t * next_value_t - value_t
        A_t     = delta_t + gamma * lam * (1 - done_t) * A_{t+1},    A_T = 0
    """
    delta = reward + gamma * discount * next_value - value  # (T, ...)
    carry_on = gamma * lam * (1.0 - done)  # (T, ...)

    def backward(adv_next: jax.Array, step: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
        delta_t, carry_t = step
        adv = delta_t + carry_t * adv_next
        return adv, adv

    _, advantage = jax.lax.scan(backward, jnp.zeros_like(value[0]), (delta, carry_on), reverse=True)
    return advantage, advantage + value


def clipped_surrogate(ratio: jax.Array, advantage: jax.Array, clip: float) -> jax.Array:
    """Per-sample PPO objective min(r A, clip(r, 1 - eps, 1 + eps) A), to be maximized: (B,)."""
    return jnp.minimum(ratio * advantage, jnp.clip(ratio, 1.0 - clip, 1.0 + clip) * advantage)


def value_error(value: jax.Array, old_value: jax.Array, target: jax.Array, clip: float | None) -> jax.Array:
    """Per-sample squared value error; with `clip`, the larger of the plain and the clipped one (PPO2): (B,)."""
    error = (value - target) ** 2
    if clip is None:
        return error
    clipped = old_value + jnp.clip(value - old_value, -clip, clip)
    return jnp.maximum(error, (clipped - target) ** 2)


def make_ppo_loss(
    policy_apply: ApplyFn,
    value_apply: ApplyFn,
    *,
    clip: float,
    value_clip: float | None,
    entropy_coef: float,
    value_coef: float,
    normalize_advantage: bool,
) -> Callable[[PyTree, Transition], tuple[jax.Array, Metrics]]:
    """`loss(params, batch) -> (loss, metrics)` on a minibatch of a rollout.

    `params` is {"policy": ..., "value": ...}; `batch.extras` holds the collection-time pre-clip sample `u`, its
    `log_prob` and `value`, and the GAE `advantage` and `return`. Loss = -surrogate + value_coef * MSE(value) -
    entropy_coef * entropy, as in Stable-Baselines3 (MSE without a factor 1/2).
    """

    def loss(params: PyTree, batch: Transition) -> tuple[jax.Array, Metrics]:
        ex = batch.extras
        loc, log_std = policy_apply(params["policy"], batch.obs)  # (B, A), (B, A)
        log_ratio = gaussian_log_prob(loc, log_std, ex["u"]) - ex["log_prob"]  # (B,)
        ratio = jnp.exp(log_ratio)
        advantage = ex["advantage"]  # (B,)
        if normalize_advantage:
            advantage = (advantage - jnp.mean(advantage)) / (jnp.std(advantage) + 1e-8)
        policy_loss = -jnp.mean(clipped_surrogate(ratio, advantage, clip))
        value = value_apply(params["value"], batch.obs)  # (B,)
        value_loss = jnp.mean(value_error(value, ex["value"], ex["return"], value_clip))
        entropy = jnp.mean(gaussian_entropy(log_std))
        total = policy_loss + value_coef * value_loss - entropy_coef * entropy
        metrics = {
            "policy_loss": policy_loss,
            "value_loss": value_loss,
            "entropy": entropy,
            "approx_kl": jax.lax.stop_gradient(jnp.mean(ratio - 1.0 - log_ratio)),
            "clip_fraction": jnp.mean((jnp.abs(ratio - 1.0) > clip).astype(jnp.float32)),
            "policy_std": jnp.mean(jnp.exp(log_std)),
        }
        return total, metrics

    return loss
