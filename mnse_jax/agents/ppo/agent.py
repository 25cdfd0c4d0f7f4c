"""PPO's networks and minibatch step as an `OnPolicyAgent` (run by the on-policy trainer, `training.on_policy`).

Policy: a diagonal Gaussian with a state-independent log standard deviation (Stable-Baselines3's MlpPolicy, the
paper's RL-Zoo baseline); the environment action is the sample clipped to [-1, 1], the log-density is that of the
unclipped sample `u` (stored in the extras). Value: a separate MLP. Orthogonal initialization with SB3's gains
(sqrt 2 hidden, 0.01 policy head, 1 value head). With `normalize_obs`, both networks first clip the normalized
observation to +-`OBS_CLIP` (VecNormalize's clip_obs). `update` is one clipped-surrogate step on a minibatch whose
extras carry the collection-time log-density and value and the GAE advantage and return.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from mnse_jax.agents.ppo.config import unroll_length
from mnse_jax.agents.ppo.losses import gae, gaussian_log_prob, make_ppo_loss
from mnse_jax.config import TrainConfig
from mnse_jax.core.networks import ACTIVATIONS, uniform_action
from mnse_jax.core.types import Metrics, OnPolicyAgent, PyTree, Transition
from mnse_jax.core.update import gradient_update

OBS_CLIP = 10.0  # VecNormalize's clip_obs: the networks' clip of the normalized observation


def clip_obs(obs: jax.Array, clip: float | None) -> jax.Array:
    """`obs` clipped to [-clip, clip]; unchanged for `clip=None`."""
    return obs if clip is None else jnp.clip(obs, -clip, clip)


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
    obs_clip: float | None = None  # clip of the (normalized) observation before the first layer

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        obs = clip_obs(obs, self.obs_clip)
        loc = OrthoMLP(self.hidden, self.act_dim, self.activation, out_gain=0.01)(obs)
        log_std = self.param("log_std", nn.initializers.constant(self.log_std_init), (self.act_dim,))
        return loc, jnp.broadcast_to(log_std, loc.shape)


class ValueNet(nn.Module):
    """obs (..., obs_dim) -> state value (...,)."""

    hidden: Sequence[int]
    activation: str = "tanh"
    obs_clip: float | None = None  # clip of the (normalized) observation before the first layer

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return OrthoMLP(self.hidden, 1, self.activation, out_gain=1.0)(clip_obs(obs, self.obs_clip))[..., 0]


def make_agent(config: TrainConfig, obs_size: int, act_size: int) -> OnPolicyAgent:
    """PPO as an `OnPolicyAgent`: its rollout schedule, value head and GAE from the `ppo.*` section."""
    ppo, hidden = config.ppo, tuple(config.hidden)
    obs_clip = OBS_CLIP if config.normalize_obs else None
    policy_net = ClippedGaussianPolicy(act_size, hidden, config.activation, ppo.log_std_init, obs_clip)
    value_net = ValueNet(hidden, config.activation, obs_clip)
    tx = optax.chain(optax.clip_by_global_norm(ppo.max_grad_norm), optax.adam(ppo.lr, eps=1e-5))
    loss = make_ppo_loss(
        policy_net.apply,
        value_net.apply,
        clip=ppo.clip,
        value_clip=ppo.value_clip,
        entropy_coef=ppo.entropy_coef,
        value_coef=ppo.value_coef,
        normalize_advantage=ppo.normalize_advantage,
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
        loc, log_std = jnp.zeros_like(u), jnp.full_like(u, ppo.log_std_init)
        return u, {"u": u, "log_prob": gaussian_log_prob(loc, log_std, u)}

    def update(state: PPOState, batch: Transition, key: jax.Array) -> tuple[PPOState, Metrics]:
        del key  # the loss is deterministic given the minibatch
        params, opt_state, total, metrics = step(state.params, state.opt_state, batch)
        return PPOState(params=params, opt_state=opt_state), {**metrics, "loss": total}

    def value(state: PPOState, obs: jax.Array) -> jax.Array:
        return value_net.apply(state.params["value"], obs)  # (...,)

    def advantages(rollout: Transition, value: jax.Array, next_value: jax.Array) -> tuple[jax.Array, jax.Array]:
        done = rollout.extras["done"]  # (T, E)
        return gae(rollout.reward, value, next_value, rollout.discount, done, gamma=config.gamma, lam=ppo.gae_lambda)

    return OnPolicyAgent(
        init=init,
        act=act,
        mode=mode,
        random_act=random_act,
        update=update,
        unroll_length=unroll_length(config),
        epochs=ppo.epochs,
        minibatches=ppo.minibatches,
        value=value,
        advantages=advantages,
        normalize_reward=ppo.normalize_reward,
    )
