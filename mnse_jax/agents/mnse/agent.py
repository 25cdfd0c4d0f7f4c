"""MNSE (paper Algorithm 1) as an `Agent`: SAC on the inner action e, a learned map a = f_theta(e), and an
inverse dynamics model p_inv(e | s, s') fit by maximum likelihood.

Each update step, on one minibatch (Algorithm 1, lines 8-10):
1. one maximum-likelihood step of p_inv on (s_t, s_t+1, e_t) (Eq. 11). With `mnse.objective=paper` e_t is the
   stored environment action re-inverted with the current map, f^{-1}(a_t; theta); with `joint` it is the inner
   action the policy sampled (Algorithm 1, line 6), so that theta cannot gain by re-binning the same a_t. With
   `mnse.inverse_target=applied` p_inv is fit on the applied action's bins instead and converted to e's bins through
   the current map (`inverse_target`);
2. one step of theta with the updated p_inv. `paper`: the gap term alone, along `mnse.theta_estimator` (`model`:
   pathwise through a learned forward model g(s, a), fit by MSE on the same minibatch first; `paper`: Eq. 13;
   `score`: the full score function). `joint`: Eq. 9, Q(s, f_theta(e)) + w * alpha * gap (w =
   `mnse.gap_weight`; 0: theta on Q alone, a control), pathwise through the critic and through g
   (`losses.joint_theta_gradient`);
3. one SAC step of the inner policy with the new theta held fixed: the critic is on the environment action a
   (whose meaning does not change when theta moves), the actor is reparameterized through f_theta. The entropy
   term is the inner policy's log pi_i(e|s) (`mnse.entropy=inner`, Theorem 5.1) or the applied action's
   log pi(a|s) = log pi_i(e|s) - log|df/de| (`applied`, Eq. 8). With `mnse.gap_reward` the reward also gets
   alpha * log p_inv.
Each update also logs the policy's entropy measures (`measures`) and how far p_inv's fit is behind the map
(`inverse_target.lag_metrics`). docs/mnse.md explains these choices.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import optax
from flax import struct

from mnse_jax.agents.mnse import action_map, inverse_dynamics
from mnse_jax.agents.mnse.forward_model import ForwardModel, model_loss
from mnse_jax.agents.mnse.inverse_target import LogPinvFn, lag_metrics, make_log_pinv
from mnse_jax.agents.mnse.losses import (
    inverse_dynamics_loss,
    joint_theta_gradient,
    pathwise_theta_loss,
    residual_next_state,
    theta_loss,
)
from mnse_jax.agents.mnse.measures import make_measures
from mnse_jax.agents.sac.agent import SACState, make_sac_parts
from mnse_jax.config import TrainConfig
from mnse_jax.core.networks import ACTIVATIONS, log_prob, mode
from mnse_jax.core.types import Agent, Metrics, PyTree, Transition
from mnse_jax.core.update import apply_gradient, gradient_update


@struct.dataclass
class MNSEState:
    """SAC's state for the inner policy plus the action map and the inverse dynamics model."""

    sac: SACState
    theta: jax.Array  # (act_dim, N)
    theta_opt: PyTree
    inverse: PyTree
    inverse_opt: PyTree


@struct.dataclass
class MNSEModelState(MNSEState):
    """`MNSEState` plus the forward model g(s, a) of `mnse.theta_estimator=model` (a subclass, so that the state of
    the other estimators keeps its pytree and their checkpoints restore)."""

    model: PyTree
    model_opt: PyTree


def make_agent(config: TrainConfig, obs_size: int, act_size: int) -> Agent:
    """MNSE on top of SAC's parts; the inner action is stored in `extras["e"]` for diagnostics."""
    sac = make_sac_parts(config, obs_size, act_size)
    floor = config.mnse.slope_floor
    use_model = config.mnse.theta_estimator == "model"
    model_net = ForwardModel(obs_size, tuple(config.mnse.inverse_hidden))  # swish: dg/da is continuous
    model_tx = optax.adam(config.mnse.inverse_lr)
    inverse_net = inverse_dynamics.InverseDynamics(
        act_size, config.mnse.inverse_bins, tuple(config.mnse.inverse_hidden), ACTIVATIONS[config.activation]
    )
    theta_tx = optax.adam(config.mnse.theta_lr)
    inverse_tx = optax.adam(config.mnse.inverse_lr)

    def inv_loss(params: PyTree, obs: jax.Array, next_obs: jax.Array, e: jax.Array) -> tuple[jax.Array, Metrics]:
        return inverse_dynamics_loss(params, inverse_net.apply, obs, next_obs, e)

    inverse_step = gradient_update(inv_loss, inverse_tx)
    model_step = gradient_update(lambda p, *args: model_loss(p, model_net.apply, *args), model_tx)

    def th_loss(
        theta: jax.Array, a: jax.Array, log_pinv: jax.Array, policy_params: PyTree, obs: jax.Array
    ) -> tuple[jax.Array, Metrics]:
        def log_pi_inner(e: jax.Array) -> jax.Array:
            loc, scale = sac.policy_net.apply(policy_params, obs)
            return log_prob(loc, scale, jnp.arctanh(jnp.clip(e, -1 + 1e-6, 1 - 1e-6)))

        loss = theta_loss(
            theta,
            a,
            log_pinv,
            estimator=config.mnse.theta_estimator,
            baseline=config.mnse.theta_baseline,
            log_pi_inner_fn=log_pi_inner if config.mnse.theta_estimator == "score" else None,
            slope_floor=floor,
        )
        return loss, {}

    def log_pinv_through_model(
        e: jax.Array, batch: Transition, inverse: PyTree, model: PyTree, log_pinv: LogPinvFn
    ) -> Callable[[jax.Array], jax.Array]:
        """a -> log p_inv(e | s, s'(a)) (B,), s'(a) = s' + g(s, a) - g(s, a_t); p_inv and g held fixed."""
        inverse, model = jax.lax.stop_gradient((inverse, model))

        def log_pinv_of_action(a: jax.Array) -> jax.Array:
            s_next = residual_next_state(
                lambda x: model_net.apply(model, batch.obs, x), a, batch.action, batch.next_obs
            )
            return log_pinv(inverse_net.apply(inverse, batch.obs, s_next), e)  # (B,)

        return log_pinv_of_action

    def model_th_loss(
        theta: jax.Array, e: jax.Array, batch: Transition, inverse: PyTree, model: PyTree, log_pinv: LogPinvFn
    ) -> tuple[jax.Array, Metrics]:
        """-mean log p_inv(e | s, s'(f_theta(e))), through the forward model (`log_pinv_through_model`)."""
        log_pinv_of_action = log_pinv_through_model(e, batch, inverse, model, log_pinv)
        return pathwise_theta_loss(theta, e, log_pinv_of_action, slope_floor=floor), {}

    def joint_th_step(
        theta: jax.Array,
        theta_opt: PyTree,
        e_policy: jax.Array,
        batch: Transition,
        sac_state: SACState,
        inverse: PyTree,
        model: PyTree,
        log_pinv: LogPinvFn,
    ) -> tuple[jax.Array, PyTree, Metrics]:
        """Eq. 9 for theta: Q through the map on the policy's sample, w * alpha * gap on the stored inner action."""
        q_params = jax.lax.stop_gradient(sac_state.q)
        e_stored = batch.extras["e"]

        def q_of_action(a: jax.Array) -> jax.Array:
            return jnp.min(sac.q_net.apply(q_params, batch.obs, a), axis=0)  # (B,)

        log_pinv_of_action = log_pinv_through_model(e_stored, batch, inverse, model, log_pinv)
        alpha = jnp.exp(sac_state.log_alpha)
        grad, metrics = joint_theta_gradient(
            theta, e_policy, q_of_action, e_stored, log_pinv_of_action, alpha, floor, config.mnse.gap_weight
        )
        return (*apply_gradient(theta_tx, theta, theta_opt, grad), metrics)

    joint = config.mnse.objective == "joint"
    applied_target = config.mnse.inverse_target == "applied"
    measure = make_measures(config, sac.policy_net.apply, floor)
    applied = config.mnse.entropy == "applied"
    theta_step = joint_th_step if joint else gradient_update(model_th_loss if use_model else th_loss, theta_tx)

    def init(key: jax.Array) -> MNSEState:
        sac_key, inverse_key = jax.random.split(key)
        theta = action_map.init_theta(act_size, config.mnse.mapping_bins)
        obs = jnp.zeros((1, obs_size))
        inverse = inverse_net.init(inverse_key, obs, obs)
        parts = dict(
            sac=sac.init(sac_key),
            theta=theta,
            theta_opt=theta_tx.init(theta),
            inverse=inverse,
            inverse_opt=inverse_tx.init(inverse),
        )
        if not use_model:
            return MNSEState(**parts)
        model = model_net.init(jax.random.fold_in(inverse_key, 1), obs, jnp.zeros((1, act_size)))
        return MNSEModelState(**parts, model=model, model_opt=model_tx.init(model))

    def act(state: MNSEState, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        e, _ = sac.sample(state.sac.policy, obs, key)  # (B, A) inner action
        return action_map.forward(state.theta, e, floor), {"e": e}

    def act_mode(state: MNSEState, obs: jax.Array) -> jax.Array:
        loc, _ = sac.policy_net.apply(state.sac.policy, obs)
        return action_map.forward(state.theta, mode(loc), floor)

    def random_act(state: MNSEState, key: jax.Array, n: int) -> tuple[jax.Array, dict[str, jax.Array]]:
        e = jax.random.uniform(key, (n, act_size), minval=-1.0, maxval=1.0)
        return action_map.forward(state.theta, e, floor), {"e": e}

    def update(state: MNSEState, batch: Transition, key: jax.Array) -> tuple[MNSEState, Metrics]:
        # 1. Inverse dynamics (Eq. 11) on the stored inner actions (joint) or on the re-inverted ones (paper), or on
        # the applied actions' bins (inverse_target=applied), converted to e's bins through the current map.
        e_current = action_map.inverse(state.theta, batch.action, floor)  # (B, A)
        e = batch.extras["e"] if joint else e_current  # (B, A)
        inverse, inverse_opt, _, inv_metrics = inverse_step(
            state.inverse, state.inverse_opt, batch.obs, batch.next_obs, batch.action if applied_target else e
        )
        # 2. Action map along the chosen objective and estimator, with the updated p_inv (and forward model).
        pinv_fn = make_log_pinv(config.mnse.inverse_target, state.theta, floor, config.mnse.inverse_bins)
        logits = inverse_net.apply(inverse, batch.obs, batch.next_obs)  # (B, A, M)
        log_pinv = pinv_fn(logits, e)  # (B,)
        model_parts, model_metrics, theta_metrics = {}, {}, {}
        if use_model:
            model, model_opt, _, model_metrics = model_step(
                state.model, state.model_opt, batch.obs, batch.action, batch.next_obs
            )
            model_parts = {"model": model, "model_opt": model_opt}
        if joint:
            theta_key, key = jax.random.split(key)
            e_policy, _ = sac.sample(state.sac.policy, batch.obs, theta_key)  # (B, A), the actor's kind of sample
            theta, theta_opt, theta_metrics = theta_step(
                state.theta, state.theta_opt, e_policy, batch, state.sac, inverse, model, pinv_fn
            )
        elif use_model:
            theta, theta_opt, _, _ = theta_step(state.theta, state.theta_opt, e, batch, inverse, model, pinv_fn)
        else:
            theta, theta_opt, _, _ = theta_step(
                state.theta, state.theta_opt, batch.action, log_pinv, state.sac.policy, batch.obs
            )
        # 3. SAC on the inner policy through the new, fixed map.
        frozen = jax.lax.stop_gradient(theta)
        sac_batch = batch
        if config.mnse.gap_reward:
            bonus = jnp.exp(state.sac.log_alpha) * log_pinv
            sac_batch = batch.replace(reward=batch.reward + jax.lax.stop_gradient(bonus))
        sac_state, sac_metrics = sac.update(
            state.sac,
            sac_batch,
            key,
            lambda x: action_map.forward(frozen, x, floor),
            lambda x: action_map.log_det_jacobian(frozen, x, floor),
            applied,
        )
        log_det = sac_metrics["map_log_det"]  # E log|df/de| at the actor's sample: H(pi) = H(pi_i) + log_det
        sac_metrics["applied_entropy"] = sac_metrics["entropy"] + (0.0 if applied else log_det)
        sac_metrics["inner_entropy"] = sac_metrics["entropy"] - (log_det if applied else 0.0)
        k = action_map.slopes(theta, floor)  # (A, N)
        gap = jnp.mean(log_pinv)
        measures = measure(sac_state.policy, batch.obs, theta)
        metrics = {
            **sac_metrics,
            **inv_metrics,
            **model_metrics,
            **theta_metrics,
            **measures,
            **lag_metrics(pinv_fn, logits, batch.extras["e"], e_current),
            "mutual_info_bound": measures["bin_entropy"] + gap,
            "gap_term": gap,
            "slope_min": jnp.min(k),
            "slope_max": jnp.max(k),
        }
        parts = dict(sac=sac_state, theta=theta, theta_opt=theta_opt, inverse=inverse, inverse_opt=inverse_opt)
        return state.replace(**parts, **model_parts), metrics

    return Agent(init=init, act=act, mode=act_mode, random_act=random_act, update=update)


def step_metrics(extras: dict[str, jax.Array], config: TrainConfig, eap: float | jax.Array | None = None) -> Metrics:
    """The inner actions e through the identity map: the redundant share that f_theta is compared with.

    `eap`: the run's EAP (a number, or (num_envs, 1) in an `eaps` sweep: `training.base.run_eap`); None: config.eap.
    """
    from mnse_jax.envs import redundant_mask, resolve_actuator  # late: envs imports brax

    actuator = resolve_actuator(config.env, config.actuator)
    eap = config.eap if eap is None else eap
    return {"inner_redundant_fraction": jnp.mean(redundant_mask(extras["e"], eap, actuator))}
