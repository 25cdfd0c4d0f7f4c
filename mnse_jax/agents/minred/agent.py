"""MinRed on SAC (Baram, Tennenholtz and Mannor 2021) as an `Agent`.

An action model q(a | s, s') (Gaussian MLP on (s, s', s' - s)) is fit by maximum likelihood on replay.
The critic target is r + bonus_coef * g + gamma d min Q'(s', a'), with g = log q(a | s, s') - log pi(a~ | s)
and a~ a fresh sample of the current policy at s, IN PLACE OF SAC's -alpha log pi(a' | s')
(`make_sac_parts(soft_target=False)`); the actor and temperature losses are SAC's. Each update, on one
minibatch: one action-model step, the bonus from the updated model, one SAC step.

With `minred.importance` the action model's likelihood is weighted by pi(a|s) / mu(a|s), clipped to
[1e-4, 10], with mu the behaviour density stored at acting time (`extras["log_prob"]`), so q tends to the
inverse model of the current policy rather than of the replay mixture. The loss accepts a mask for transitions
that end in an auto-reset observation; the trainer stores the true s' of every transition, so none is passed.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from mnse_jax.agents.bonus import (
    action_model_log_prob,
    action_model_loss,
    importance_weights,
    minred_bonus,
)
from mnse_jax.agents.sac.agent import SACState, make_sac_parts
from mnse_jax.config import TrainConfig
from mnse_jax.core.networks import GaussianPolicy, log_prob, mode, uniform_action
from mnse_jax.core.types import Agent, Metrics, PyTree, Transition
from mnse_jax.core.update import gradient_update

ATANH_EDGE = 1.0 - 1e-6  # stored actions are clipped inside (-1, 1) before arctanh
LOG_STD_RANGE = (-5.0, 2.0)  # the authors' bounds on the action model's log std: log q <= 4.08 per dimension


@struct.dataclass
class MinRedState:
    """SAC's state, the action model and the bonus coefficient."""

    sac: SACState
    action_model: PyTree
    action_model_opt: PyTree
    bonus_coef: jax.Array  # () a traced value: see experiments/bonus_sweep.py


class ActionModel(nn.Module):
    """(s, s') -> (loc, scale) of a Gaussian over the environment action a: q(a | s, s').

    The scale is clipped to exp([-5, 2]) as in the authors' code: in a deterministic environment a | s, s' is
    nearly a point mass, and an unbounded log q would make the bonus unbounded.
    """

    act_dim: int
    hidden: Sequence[int] = (256, 256)
    activation: str = "relu"

    @nn.compact
    def __call__(self, obs: jax.Array, next_obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        x = jnp.concatenate([obs, next_obs, next_obs - obs], axis=-1)  # (..., 3 obs_dim)
        loc, scale = GaussianPolicy(self.act_dim, self.hidden, self.activation)(x)
        return loc, jnp.clip(scale, *np.exp(LOG_STD_RANGE))


def make_agent(config: TrainConfig, obs_size: int, act_size: int) -> Agent:
    """MinRed on SAC's parts with the entropy term moved from the target into the reward."""
    sac = make_sac_parts(config, obs_size, act_size, soft_target=False)
    model = ActionModel(act_size, tuple(config.minred.hidden), config.activation)
    model_tx = optax.adam(config.minred.lr)

    def model_loss(params, obs, next_obs, action, weights):
        return action_model_loss(params, model.apply, obs, next_obs, action, weights=weights)

    model_step = gradient_update(model_loss, model_tx)

    def init(key: jax.Array) -> MinRedState:
        sac_key, model_key = jax.random.split(key)
        obs = jnp.zeros((1, obs_size))
        params = model.init(model_key, obs, obs)
        return MinRedState(
            sac=sac.init(sac_key),
            action_model=params,
            action_model_opt=model_tx.init(params),
            bonus_coef=jnp.asarray(config.minred.coef, jnp.float32),
        )

    def current_log_prob(policy: PyTree, obs: jax.Array, action: jax.Array) -> jax.Array:
        """log pi(a | s) of stored actions under the current policy. (B,)."""
        loc, scale = sac.policy_net.apply(policy, obs)
        return log_prob(loc, scale, jnp.arctanh(jnp.clip(action, -ATANH_EDGE, ATANH_EDGE)))

    def update(state: MinRedState, batch: Transition, key: jax.Array) -> tuple[MinRedState, Metrics]:
        fresh_key, sac_key = jax.random.split(key)
        weights = None
        if config.minred.importance:
            log_pi = current_log_prob(state.sac.policy, batch.obs, batch.action)
            weights = jax.lax.stop_gradient(importance_weights(log_pi, batch.extras["log_prob"]))  # (B,)
        params, model_opt, model_nll, _ = model_step(
            state.action_model, state.action_model_opt, batch.obs, batch.next_obs, batch.action, weights
        )
        log_q = action_model_log_prob(model.apply, params, batch.obs, batch.next_obs, batch.action)  # (B,)
        _, log_pi_fresh = sac.sample(state.sac.policy, batch.obs, fresh_key)  # (B,)
        g = minred_bonus(log_q, log_pi_fresh)
        sac_batch = batch.replace(reward=batch.reward + state.bonus_coef * g)
        sac_state, sac_metrics = sac.update(state.sac, sac_batch, sac_key)
        metrics = {
            **sac_metrics,
            "bonus_mean": jnp.mean(g),
            "action_model_log_prob": jnp.mean(log_q),
            "action_model_loss": model_nll,
        }
        if weights is not None:
            metrics["importance_weight_mean"] = jnp.mean(weights)
        new_state = state.replace(sac=sac_state, action_model=params, action_model_opt=model_opt)
        return new_state, metrics

    def act(state: MinRedState, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        action, logp = sac.sample(state.sac.policy, obs, key)
        return action, {"log_prob": logp}  # the behaviour density, for the importance weights

    def act_mode(state: MinRedState, obs: jax.Array) -> jax.Array:
        return mode(sac.policy_net.apply(state.sac.policy, obs)[0])

    def random_act(state: MinRedState, key: jax.Array, n: int) -> tuple[jax.Array, dict[str, jax.Array]]:
        uniform_log_density = jnp.full((n,), -act_size * jnp.log(2.0))  # U[-1, 1]^A
        return uniform_action(key, n, act_size), {"log_prob": uniform_log_density}

    return Agent(init=init, act=act, mode=act_mode, random_act=random_act, update=update)
