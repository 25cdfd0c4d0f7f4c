"""PPO's networks and minibatch step as an `Agent` (the on-policy trainer is `mnse_jax.training.on_policy`).

Policy: a diagonal Gaussian with a state-independent log standard deviation (Stable-Baselines3's MlpPolicy, the
paper's RL-Zoo baseline); the environment action is the sample clipped to [-1, 1], the log-density is that of the
unclipped sample `u` (stored in the extras). Value: a separate MLP. Orthogonal initialization with SB3's gains
(sqrt 2 hidden, 0.01 policy head, 1 value head). `update` is one clipped-surrogate step on a minibatch whose
extras carry the collection-time log-density and value and the GAE advantage and return.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from mnse_jax.agents.ppo.losses import gaussian_log_prob, make_ppo_loss
from mnse_jax.config import TrainConfig
from mnse_jax.core.networks import ACTIVATIONS, uniform_action
from mnse_jax.core.types import Agent, Metrics, PyTree, Transition
from mnse_jax.core.update import gradient_update


@struct.dataclass
class PPOState:
    """Policy and value parameters ({"policy", "value"}) and their one optimizer state."""

    params: PyTree
    opt_state: PyTree


class OrthoMLP(nn.Module):
    """MLP with orthogonal kernels: gain sqrt(2) on hidden layers, `out_gain` on the linear output layer."""

    hidden: Sequence[int]
    out: int
    activation: str = "tanh"
    out_gain: float = 1.0

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = ACTIVATIONS[self.activation]
        for width in self.hidden:
            x = act(nn.Dense(width, kernel_init=nn.initializers.orthogonal(jnp.sqrt(2.0)))(x))
        return nn.Dense(self.out, kernel_init=nn.initializers.orthogonal(self.out_gain))(x)


class ClippedGaussianPolicy(nn.Module):
    """obs (..., obs_dim) -> (loc, log_std), each (..., act_dim); log_std is one learned vector."""

    act_dim: int
    hidden: Sequence[int]
    activation: str = "tanh"
    log_std_init: float = 0.0

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        loc = OrthoMLP(self.hidden, self.act_dim, self.activation, out_gain=0.01)(obs)
        log_std = self.param("log_std", nn.initializers.constant(self.log_std_init), (self.act_dim,))
        return loc, jnp.broadcast_to(log_std, loc.shape)


class ValueNet(nn.Module):
    """obs (..., obs_dim) -> state value (...,)."""

    hidden: Sequence[int]
    activation: str = "tanh"

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return OrthoMLP(self.hidden, 1, self.activation, out_gain=1.0)(obs)[..., 0]


def make_agent(config: TrainConfig, obs_size: int, act_size: int) -> tuple[Agent, ValueNet]:
    """PPO as an `Agent` plus its value network (the trainer needs values for GAE)."""
    policy_net = ClippedGaussianPolicy(act_size, tuple(config.hidden), config.activation, config.ppo.log_std_init)
    value_net = ValueNet(tuple(config.hidden), config.activation)
    tx = optax.chain(optax.clip_by_global_norm(config.ppo.max_grad_norm), optax.adam(config.ppo.lr, eps=1e-5))
    loss = make_ppo_loss(
        policy_net.apply,
        value_net.apply,
        clip=config.ppo.clip,
        value_clip=config.ppo.value_clip,
        entropy_coef=config.ppo.entropy_coef,
        value_coef=config.ppo.value_coef,
        normalize_advantage=config.ppo.normalize_advantage,
    )
    step = gradient_update(loss, tx)

    def init(key: jax.Array) -> PPOState:
        policy_key, value_key = jax.random.split(key)
        obs = jnp.zeros((1, obs_size))
        params = {"policy": policy_net.init(policy_key, obs), "value": value_net.init(value_key, obs)}
        return PPOState(params=params, opt_state=tx.init(params))

    def act(state: PPOState, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        loc, log_std = policy_net.apply(state.params["policy"], obs)  # (B, A)
        u = loc + jnp.exp(log_std) * jax.random.normal(key, loc.shape, loc.dtype)
        return jnp.clip(u, -1.0, 1.0), {"u": u, "log_prob": gaussian_log_prob(loc, log_std, u)}

    def mode(state: PPOState, obs: jax.Array) -> jax.Array:
        loc, _ = policy_net.apply(state.params["policy"], obs)
        return jnp.clip(loc, -1.0, 1.0)

    def random_act(state: PPOState, key: jax.Array, n: int) -> tuple[jax.Array, dict[str, jax.Array]]:
        u = uniform_action(key, n, act_size)
        loc, log_std = jnp.zeros_like(u), jnp.full_like(u, config.ppo.log_std_init)
        return u, {"u": u, "log_prob": gaussian_log_prob(loc, log_std, u)}

    def update(state: PPOState, batch: Transition, key: jax.Array) -> tuple[PPOState, Metrics]:
        del key  # the loss is deterministic given the minibatch
        params, opt_state, total, metrics = step(state.params, state.opt_state, batch)
        return PPOState(params=params, opt_state=opt_state), {**metrics, "loss": total}

    return Agent(init=init, act=act, mode=mode, random_act=random_act, update=update), value_net
