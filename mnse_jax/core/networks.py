"""Networks: MLP, tanh-Gaussian policy and twin Q critics as one vmapped module.

The policy returns the parameters of a Gaussian over the *pre-tanh* action; `sample_pre_tanh`, `log_prob` and
`squash` are separate steps (as in Brax), so an action map can sit between the tanh and the environment.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "relu": nn.relu,
    "tanh": nn.tanh,
    "silu": nn.silu,
    "elu": nn.elu,
}
MIN_STD = 1e-3  # lower bound on the Gaussian scale, as in Brax's NormalTanhDistribution


class MLP(nn.Module):
    """Fully connected network; the last layer is linear."""

    hidden: Sequence[int]
    out: int
    activation: str = "relu"
    kernel_init: Callable = nn.initializers.lecun_uniform()
    layer_norm: bool = False  # LayerNorm between each hidden Dense and its activation

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = ACTIVATIONS[self.activation]
        for width in self.hidden:
            x = nn.Dense(width, kernel_init=self.kernel_init)(x)
            x = act(nn.LayerNorm()(x) if self.layer_norm else x)
        return nn.Dense(self.out, kernel_init=self.kernel_init)(x)


class GaussianPolicy(nn.Module):
    """obs (..., obs_dim) -> (loc, scale), each (..., act_dim), of the Gaussian before the tanh."""

    act_dim: int
    hidden: Sequence[int] = (256, 256)
    activation: str = "relu"

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        out = MLP(self.hidden, 2 * self.act_dim, self.activation)(obs)
        loc, raw_scale = jnp.split(out, 2, axis=-1)
        return loc, jax.nn.softplus(raw_scale) + MIN_STD


class TwinQ(nn.Module):
    """(obs, action) -> Q values (n_critics, ...): the critics are one vmapped MLP, so one kernel per layer."""

    hidden: Sequence[int] = (256, 256)
    activation: str = "relu"
    n_critics: int = 2
    layer_norm: bool = False  # `config.critic_layer_norm`

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        critics = nn.vmap(
            MLP,
            variable_axes={"params": 0},
            split_rngs={"params": True},
            in_axes=None,
            out_axes=0,
            axis_size=self.n_critics,
        )
        x = jnp.concatenate([obs, action], axis=-1)
        return critics(self.hidden, 1, self.activation, layer_norm=self.layer_norm)(x)[..., 0]  # (n_critics, ...)


def init_actor_critic(
    policy_net: nn.Module, q_net: nn.Module, key: jax.Array, obs_size: int, act_size: int
) -> tuple[dict, dict]:
    """Parameters of an actor (obs -> ...) and of critics ((obs, action) -> ...), from one key."""
    policy_key, q_key = jax.random.split(key)
    obs = jnp.zeros((1, obs_size))
    return policy_net.init(policy_key, obs), q_net.init(q_key, obs, jnp.zeros((1, act_size)))


def sample_pre_tanh(loc: jax.Array, scale: jax.Array, key: jax.Array) -> jax.Array:
    """Reparameterized sample u = loc + scale * eps of the Gaussian before the tanh."""
    return loc + scale * jax.random.normal(key, loc.shape, loc.dtype)


def tanh_log_det(u: jax.Array) -> jax.Array:
    """log |d tanh(u) / du| per component, computed stably: 2 (log 2 - u - softplus(-2u))."""
    return 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u))


def log_prob(loc: jax.Array, scale: jax.Array, u: jax.Array) -> jax.Array:
    """log density of the squashed action tanh(u), summed over the action axis: (...,)."""
    z = (u - loc) / scale
    gauss = -0.5 * z**2 - jnp.log(scale) - 0.5 * jnp.log(2.0 * jnp.pi)
    return jnp.sum(gauss - tanh_log_det(u), axis=-1)


def sample_and_log_prob(loc: jax.Array, scale: jax.Array, key: jax.Array) -> tuple[jax.Array, jax.Array]:
    """tanh-Gaussian sample in (-1, 1) and its log density: ((..., act_dim), (...,))."""
    u = sample_pre_tanh(loc, scale, key)
    return jnp.tanh(u), log_prob(loc, scale, u)


def mode(loc: jax.Array) -> jax.Array:
    """Deterministic action used for evaluation: tanh of the Gaussian mean."""
    return jnp.tanh(loc)


def uniform_action(key: jax.Array, n: int, act_size: int) -> jax.Array:
    """(n, act_size) uniform in [-1, 1]: the exploration policy before learning starts."""
    return jax.random.uniform(key, (n, act_size), minval=-1.0, maxval=1.0)
