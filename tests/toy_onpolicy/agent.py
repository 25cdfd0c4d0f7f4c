"""One-step actor-critic as an `OnPolicyAgent`: a Gaussian policy with a learned log-std, a value MLP, TD(0)
advantages r + gamma * discount * V(s') - V(s) (no GAE, no clipped surrogate, no PPO part), one Adam step per rollout.

It reads only top-level keys (`gamma`, `hidden`, `activation`), so its registry line lists no section.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import optax
from flax import struct

from mnse_jax.config import TrainConfig
from mnse_jax.core.networks import MLP, uniform_action
from mnse_jax.core.types import Metrics, OnPolicyAgent, PyTree, Transition
from mnse_jax.core.update import gradient_update

UNROLL = 8  # vector steps per rollout
LR = 1e-3


def unroll_length(config: TrainConfig) -> int:
    """The registry line's rollout length (a constant: the toy has no section)."""
    del config
    return UNROLL


@struct.dataclass
class ToyState:
    params: PyTree  # {"loc": MLP, "log_std": (act_dim,), "value": MLP}
    opt_state: PyTree


def td_advantages(gamma: float):
    """`advantages(rollout, value, next_value)`: the TD(0) error and its target, (T, E) each."""

    def advantages(rollout: Transition, value: jax.Array, next_value: jax.Array) -> tuple[jax.Array, jax.Array]:
        target = rollout.reward + gamma * rollout.discount * next_value  # (T, E)
        return target - value, target

    return advantages


def make_agent(config: TrainConfig, obs_size: int, act_size: int) -> OnPolicyAgent:
    loc_net = MLP(tuple(config.hidden), act_size, config.activation)
    value_net = MLP(tuple(config.hidden), 1, config.activation)
    tx = optax.adam(LR)

    def log_prob(params: PyTree, obs: jax.Array, u: jax.Array) -> jax.Array:
        loc, log_std = loc_net.apply(params["loc"], obs), params["log_std"]  # (B, A), (A,)
        z = (u - loc) * jnp.exp(-log_std)
        return jnp.sum(-0.5 * z**2 - log_std - 0.5 * math.log(2 * math.pi), axis=-1)  # (B,)

    def value(state: ToyState, obs: jax.Array) -> jax.Array:
        return value_net.apply(state.params["value"], obs)[..., 0]

    def loss(params: PyTree, batch: Transition) -> tuple[jax.Array, Metrics]:
        ex = batch.extras
        policy_loss = -jnp.mean(log_prob(params, batch.obs, ex["u"]) * ex["advantage"])
        value_loss = jnp.mean((value_net.apply(params["value"], batch.obs)[..., 0] - ex["return"]) ** 2)
        return policy_loss + value_loss, {"policy_loss": policy_loss, "value_loss": value_loss}

    step = gradient_update(loss, tx)

    def init(key: jax.Array) -> ToyState:
        loc_key, value_key = jax.random.split(key)
        obs = jnp.zeros((1, obs_size))
        params = {
            "loc": loc_net.init(loc_key, obs),
            "log_std": jnp.full((act_size,), -0.5),
            "value": value_net.init(value_key, obs),
        }
        return ToyState(params=params, opt_state=tx.init(params))

    def act(state: ToyState, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        loc = loc_net.apply(state.params["loc"], obs)  # (B, A)
        u = loc + jnp.exp(state.params["log_std"]) * jax.random.normal(key, loc.shape)
        return jnp.clip(u, -1.0, 1.0), {"u": u}

    def mode(state: ToyState, obs: jax.Array) -> jax.Array:
        return jnp.clip(loc_net.apply(state.params["loc"], obs), -1.0, 1.0)

    def random_act(state: ToyState, key: jax.Array, n: int) -> tuple[jax.Array, dict[str, jax.Array]]:
        u = uniform_action(key, n, act_size)
        return u, {"u": u}

    def update(state: ToyState, batch: Transition, key: jax.Array) -> tuple[ToyState, Metrics]:
        params, opt_state, total, metrics = step(state.params, state.opt_state, batch)
        return ToyState(params=params, opt_state=opt_state), {**metrics, "loss": total}

    return OnPolicyAgent(
        init=init,
        act=act,
        mode=mode,
        random_act=random_act,
        update=update,
        unroll_length=unroll_length(config),
        epochs=1,
        minibatches=1,
        value=value,
        advantages=td_advantages(config.gamma),
    )
