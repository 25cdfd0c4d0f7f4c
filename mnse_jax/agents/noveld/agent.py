"""NovelD on SAC as an `Agent`: SAC whose reward gets bonus_coef * max(n(s') - alpha n(s), 0) / scale.

n(s) = ||predictor(s) - target(s)|| on the trainer's normalized observations (clipped to [-5, 5] as RND
does); the target is a fixed random MLP, the predictor is distilled onto it on replayed next observations.
The original method multiplies the bonus by an episodic first-visit indicator; in a continuous state space
every state is visited once, so the indicator is 1 and is dropped. Instead, with `noveld.normalize`, the
bonus is divided by a running mean of n(s'): the novelty shrinks as the predictor learns, and without the
division `noveld.coef` would mean less and less over a run. docs/baselines.md discusses both choices.

Each update, on one minibatch: the bonus from the current predictor, one predictor step, one SAC step on the
batch with the augmented reward. `NovelDState.bonus_coef` (set from `noveld.coef`) is a leaf of the state, so a
sweep can vmap over it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from flax import struct

from mnse_jax.agents.bonus import (
    RunningMean,
    noveld_bonus,
    novelty,
    predictor_loss,
    running_mean_init,
    running_mean_update,
)
from mnse_jax.agents.sac.agent import SACState
from mnse_jax.agents.sac.agent import make_agent as make_sac
from mnse_jax.config import TrainConfig
from mnse_jax.core.networks import MLP
from mnse_jax.core.types import Agent, Metrics, PyTree, Transition
from mnse_jax.core.update import gradient_update

OBS_CLIP = 5.0  # RND clips normalized observations before its networks
SCALE_RATE = 0.01  # weight of each batch in the running mean of the novelty


@struct.dataclass
class NovelDState:
    """SAC's state, the fixed target, the trained predictor, the novelty scale and the bonus coefficient."""

    sac: SACState
    predictor: PyTree
    target: PyTree  # never trained
    predictor_opt: PyTree
    novelty_scale: RunningMean
    bonus_coef: jax.Array  # () a traced value: see experiments/bonus_sweep.py


def make_agent(config: TrainConfig, obs_size: int, act_size: int) -> Agent:
    """NovelD on SAC; acting is SAC's, the update adds the novelty bonus to the reward."""
    sac = make_sac(config, obs_size, act_size)
    net = MLP(tuple(config.noveld.hidden), config.noveld.embed, config.activation)  # same shape for both
    predictor_tx = optax.adam(config.noveld.lr)
    predictor_step = gradient_update(
        lambda params, target_embedding, obs: predictor_loss(params, net.apply, target_embedding, obs),
        predictor_tx,
    )

    def init(key: jax.Array) -> NovelDState:
        sac_key, predictor_key, target_key = jax.random.split(key, 3)
        obs = jnp.zeros((1, obs_size))
        predictor = net.init(predictor_key, obs)
        return NovelDState(
            sac=sac.init(sac_key),
            predictor=predictor,
            target=net.init(target_key, obs),
            predictor_opt=predictor_tx.init(predictor),
            novelty_scale=running_mean_init(),
            bonus_coef=jnp.asarray(config.noveld.coef, jnp.float32),
        )

    def update(state: NovelDState, batch: Transition, key: jax.Array) -> tuple[NovelDState, Metrics]:
        obs = jnp.clip(batch.obs, -OBS_CLIP, OBS_CLIP)  # (B, obs_dim)
        next_obs = jnp.clip(batch.next_obs, -OBS_CLIP, OBS_CLIP)
        target_obs, target_next = net.apply(state.target, obs), net.apply(state.target, next_obs)  # (B, k)
        n_obs = novelty(net.apply, state.predictor, target_obs, obs)  # (B,)
        n_next = novelty(net.apply, state.predictor, target_next, next_obs)
        scale = running_mean_update(state.novelty_scale, jnp.mean(n_next), SCALE_RATE)
        bonus = noveld_bonus(n_obs, n_next, config.noveld.alpha)
        if config.noveld.normalize:
            bonus = bonus / scale.value
        bonus = jax.lax.stop_gradient(bonus)
        predictor, predictor_opt, predictor_loss_value, _ = predictor_step(
            state.predictor, state.predictor_opt, target_next, next_obs
        )
        sac_batch = batch.replace(reward=batch.reward + state.bonus_coef * bonus)
        sac_state, sac_metrics = sac.update(state.sac, sac_batch, key)
        new_state = state.replace(sac=sac_state, predictor=predictor, predictor_opt=predictor_opt, novelty_scale=scale)
        metrics = {
            **sac_metrics,
            "bonus_mean": jnp.mean(bonus),
            "novelty_mean": jnp.mean(n_next),
            "novelty_scale": scale.value,
            "predictor_loss": predictor_loss_value,
        }
        return new_state, metrics

    return Agent(
        init=init,
        act=lambda state, obs, key: sac.act(state.sac, obs, key),
        mode=lambda state, obs: sac.mode(state.sac, obs),
        random_act=lambda state, key, n: sac.random_act(state.sac, key, n),
        update=update,
    )
