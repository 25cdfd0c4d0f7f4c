"""SAC as an `Agent`: tanh-Gaussian actor, twin critics with Polyak targets, automatic temperature.

`make_sac_parts` exposes the pieces (networks, init, one update step parameterized by the action map) so MNSE
reuses them instead of copying them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optax
from flax import struct

from mnse_jax.agents.sac.config import actuator_log_slope
from mnse_jax.agents.sac.losses import ActionFn, LogDetFn, make_sac_losses
from mnse_jax.config import TrainConfig
from mnse_jax.core.networks import GaussianPolicy, TwinQ, init_actor_critic, mode, sample_and_log_prob, uniform_action
from mnse_jax.core.types import Agent, Metrics, PyTree, Transition
from mnse_jax.core.update import gradient_update, polyak


@struct.dataclass
class SACState:
    """Parameters and optimizer states of SAC."""

    policy: PyTree
    q: PyTree
    target_q: PyTree
    log_alpha: jax.Array  # ()
    policy_opt: PyTree
    q_opt: PyTree
    alpha_opt: PyTree


def identity(x: jax.Array) -> jax.Array:
    return x


@dataclass(frozen=True)
class SACParts:
    """SAC's networks and pure functions, shared by the agents built on SAC."""

    policy_net: GaussianPolicy
    q_net: TwinQ
    init: Callable[[jax.Array], SACState]
    update: Callable[..., tuple[SACState, Metrics]]
    """(state, batch, key, action_fn=identity, log_det_fn=None, applied_entropy=False) -> (state, metrics)."""
    sample: Callable[[PyTree, jax.Array, jax.Array], tuple[jax.Array, jax.Array]]
    """(policy params, obs, key) -> (squashed sample in (-1, 1), its log density)."""


def make_sac_parts(config: TrainConfig, obs_size: int, act_size: int, *, soft_target: bool = True) -> SACParts:
    """Build SAC's networks, optimizers and update step for the given sizes (`soft_target`: `losses.py`)."""
    policy_net = GaussianPolicy(act_size, tuple(config.hidden), config.activation)
    q_net = TwinQ(tuple(config.hidden), config.activation, layer_norm=config.critic_layer_norm)
    policy_tx = optax.adam(config.actor_lr)
    q_tx = optax.adam(config.critic_lr)
    alpha_tx = optax.adam(config.sac.alpha_lr)
    losses = make_sac_losses(
        policy_net.apply,
        q_net.apply,
        gamma=config.gamma,
        reward_scale=config.reward_scale,
        target_entropy=config.sac.target_entropy_for(act_size, actuator_log_slope(config)),
        soft_target=soft_target,
    )
    critic_step = gradient_update(losses.critic, q_tx)
    actor_step = gradient_update(losses.actor, policy_tx)
    alpha_step = gradient_update(losses.alpha, alpha_tx)

    def init(key: jax.Array) -> SACState:
        policy, q = init_actor_critic(policy_net, q_net, key, obs_size, act_size)
        log_alpha = jnp.asarray(jnp.log(config.sac.init_alpha), jnp.float32)
        return SACState(
            policy=policy,
            q=q,
            target_q=q,
            log_alpha=log_alpha,
            policy_opt=policy_tx.init(policy),
            q_opt=q_tx.init(q),
            alpha_opt=alpha_tx.init(log_alpha),
        )

    def update(
        state: SACState,
        batch: Transition,
        key: jax.Array,
        action_fn: ActionFn = identity,
        log_det_fn: LogDetFn | None = None,
        applied_entropy: bool = False,
    ) -> tuple[SACState, Metrics]:
        """Critic, then actor (against the new critic), then temperature, then the Polyak target.

        `log_det_fn` (the map's log |df/de|) adds the metric `map_log_det` (its mean at the actor's sample); with
        `applied_entropy` it also turns every entropy term into the applied action's (`losses.py`).
        """
        critic_key, actor_key = jax.random.split(key)
        alpha = jnp.exp(state.log_alpha)
        loss_log_det = log_det_fn if applied_entropy else None
        q, q_opt, critic_loss, critic_aux = critic_step(
            state.q, state.q_opt, state.policy, state.target_q, alpha, batch, critic_key, action_fn, loss_log_det
        )
        policy, policy_opt, actor_loss, actor_aux = actor_step(
            state.policy, state.policy_opt, q, alpha, batch.obs, actor_key, action_fn, loss_log_det
        )
        log_prob = actor_aux["log_prob"]
        log_alpha, alpha_opt, alpha_loss, _ = alpha_step(state.log_alpha, state.alpha_opt, log_prob)
        new_state = SACState(
            policy=policy,
            q=q,
            target_q=polyak(state.target_q, q, config.tau),
            log_alpha=log_alpha,
            policy_opt=policy_opt,
            q_opt=q_opt,
            alpha_opt=alpha_opt,
        )
        metrics = {
            "critic_loss": critic_loss,
            "actor_loss": actor_loss,
            "alpha_loss": alpha_loss,
            "alpha": alpha,
            "entropy": -jnp.mean(log_prob),
            "q_mean": critic_aux["q_mean"],
        }
        if log_det_fn is not None:
            metrics["map_log_det"] = jnp.mean(log_det_fn(actor_aux["e"]))
        return new_state, metrics

    def sample(policy_params: PyTree, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        loc, scale = policy_net.apply(policy_params, obs)
        return sample_and_log_prob(loc, scale, key)

    return SACParts(policy_net=policy_net, q_net=q_net, init=init, update=update, sample=sample)


def make_agent(config: TrainConfig, obs_size: int, act_size: int) -> Agent:
    """SAC as an `Agent`; the policy's squashed sample is the environment action."""
    parts = make_sac_parts(config, obs_size, act_size)

    def act(state: SACState, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        action, _ = parts.sample(state.policy, obs, key)
        return action, {}

    def act_mode(state: SACState, obs: jax.Array) -> jax.Array:
        loc, _ = parts.policy_net.apply(state.policy, obs)
        return mode(loc)

    def random_act(state: SACState, key: jax.Array, n: int) -> tuple[jax.Array, dict[str, jax.Array]]:
        return uniform_action(key, n, act_size), {}

    from mnse_jax.agents.mnse.measures import make_measures

    measure = make_measures(config, parts.policy_net.apply, 0.0)
    identity_map = jnp.zeros((act_size, 1), jnp.float32)  # SAC's map: the identity, one linear piece

    def update(state: SACState, batch: Transition, key: jax.Array) -> tuple[SACState, Metrics]:
        """SAC's step, plus the policy's entropy measures at the new policy (`agents.mnse.measures`)."""
        state, metrics = parts.update(state, batch, key)
        return state, {**metrics, **measure(state.policy, batch.obs, identity_map)}

    return Agent(init=parts.init, act=act, mode=act_mode, random_act=random_act, update=update)
