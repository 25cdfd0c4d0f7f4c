"""MNSE (paper Algorithm 1) as an `Agent`: SAC on the inner action e, a learned map a = f_theta(e), and an
inverse dynamics model p_inv(e | s, s') fit by maximum likelihood.

Each update step, on one minibatch (Algorithm 1, lines 8-10):
1. one maximum-likelihood step of p_inv on (s_t, s_t+1, e_t) (Eq. 11). With `mnse.objective=paper` e_t is the
   stored environment action re-inverted with the current map, f^{-1}(a_t; theta); with `joint` it is the inner
   action the policy sampled (Algorithm 1, line 6), so that theta cannot gain by re-binning the same a_t. With
   `mnse.inverse_target=applied` p_inv is fit on the applied action's bins instead and converted to e's bins through
   the current map (`inverse_target`). `objectives.inverse_fit` is where this is chosen;
2. one step of theta with the updated p_inv. `paper`: the gap term alone, along `mnse.theta_estimator` (`model`:
   pathwise through a learned forward model g(s, a), fit by MSE on the same minibatch first; `paper`: Eq. 13;
   `score`: the full score function). `joint`: Eq. 9, Q(s, f_theta(e)) + w * alpha * gap (w =
   `mnse.gap_weight`; 0: theta on Q alone, a control), pathwise through the critic and through g
   (`losses.joint_theta_gradient`). Each is one entry of `objectives.THETA_OBJECTIVES`, called the same way;
3. one SAC step of the inner policy with the new theta held fixed: the critic is on the environment action a
   (whose meaning does not change when theta moves), the actor is reparameterized through f_theta. The entropy
   term is the inner policy's log pi_i(e|s) (`mnse.entropy=inner`, Theorem 5.1) or the applied action's
   log pi(a|s) = log pi_i(e|s) - log|df/de| (`applied`, Eq. 8). With `mnse.gap_reward` the reward also gets
   alpha * log p_inv.
Each update also logs the policy's entropy measures (`measures`) and how far p_inv's fit is behind the map
(`inverse_target.lag_metrics`). With `mnse.model_every=k > 1` the agent's `cycle` is one such update followed by
k - 1 light ones (steps 2 and 3 only, with the models as last fitted, and no measures). docs/mnse.md explains these
choices.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from mnse_jax.agents.mnse import action_map
from mnse_jax.agents.mnse.forward_model import ForwardModel, model_loss
from mnse_jax.agents.mnse.inverse_dynamics import InverseDynamics
from mnse_jax.agents.mnse.inverse_target import lag_metrics
from mnse_jax.agents.mnse.losses import inverse_dynamics_loss
from mnse_jax.agents.mnse.measures import make_measures
from mnse_jax.agents.mnse.objectives import MNSEParts, ThetaInputs, ThetaObjective, inverse_fit, theta_objective
from mnse_jax.agents.sac.agent import SACState, make_sac_parts
from mnse_jax.config import TrainConfig
from mnse_jax.core.networks import ACTIVATIONS, mode
from mnse_jax.core.types import Agent, Metrics, PyTree, Transition
from mnse_jax.core.update import apply_gradient, gradient_update
from mnse_jax.envs.actuators import redundant_mask
from mnse_jax.envs.registry import resolve_actuator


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
    cfg, floor = config.mnse, config.mnse.slope_floor
    sac = make_sac_parts(config, obs_size, act_size)
    hidden, dtype = tuple(cfg.inverse_hidden), jnp.dtype(cfg.model_dtype)
    model_net = ForwardModel(obs_size, hidden, dtype=dtype)  # swish: dg/da is continuous
    inverse_net = InverseDynamics(act_size, cfg.inverse_bins, hidden, ACTIVATIONS[config.activation], dtype=dtype)
    parts = MNSEParts(sac, inverse_net.apply, model_net.apply, cfg, floor)
    theta_tx, inverse_tx, model_tx = (optax.adam(lr) for lr in (cfg.theta_lr, cfg.inverse_lr, cfg.inverse_lr))
    steps = Steps(
        inverse=gradient_update(lambda p, *a: inverse_dynamics_loss(p, inverse_net.apply, *a), inverse_tx),
        model=gradient_update(lambda p, *a: model_loss(p, model_net.apply, *a), model_tx)
        if cfg.theta_estimator == "model"
        else None,
        theta_tx=theta_tx,
        objective=theta_objective(cfg),
        measure=make_measures(config, sac.policy_net.apply, floor),
    )

    def init(key: jax.Array) -> MNSEState:
        sac_key, inverse_key = jax.random.split(key)
        theta = action_map.init_theta(act_size, cfg.mapping_bins)
        obs = jnp.zeros((1, obs_size))
        inverse = inverse_net.init(inverse_key, obs, obs)
        state = dict(sac=sac.init(sac_key), theta=theta, theta_opt=theta_tx.init(theta), inverse=inverse)
        state["inverse_opt"] = inverse_tx.init(inverse)
        if steps.model is None:
            return MNSEState(**state)
        model = model_net.init(jax.random.fold_in(inverse_key, 1), obs, jnp.zeros((1, act_size)))
        return MNSEModelState(**state, model=model, model_opt=model_tx.init(model))

    def act(state: MNSEState, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        e, _ = sac.sample(state.sac.policy, obs, key)  # (B, A) inner action
        return action_map.forward(state.theta, e, floor), {"e": e}

    def act_mode(state: MNSEState, obs: jax.Array) -> jax.Array:
        loc, _ = sac.policy_net.apply(state.sac.policy, obs)
        return action_map.forward(state.theta, mode(loc), floor)

    def random_act(state: MNSEState, key: jax.Array, n: int) -> tuple[jax.Array, dict[str, jax.Array]]:
        e = jax.random.uniform(key, (n, act_size), minval=-1.0, maxval=1.0)
        return action_map.forward(state.theta, e, floor), {"e": e}

    update = functools.partial(mnse_update, parts, steps)
    light = functools.partial(mnse_update, parts, steps, fit_models=False)
    cycle = (update,) + (light,) * (cfg.model_every - 1) if cfg.model_every > 1 else ()
    return Agent(init=init, act=act, mode=act_mode, random_act=random_act, update=update, cycle=cycle)


class Steps(NamedTuple):
    """The update's optimizer steps and the configured theta objective."""

    inverse: Callable[..., tuple]  # (params, opt, obs, next_obs, target) -> (params, opt, loss, metrics)
    model: Callable[..., tuple] | None  # (params, opt, obs, action, next_obs) -> ...; None without the model
    theta_tx: optax.GradientTransformation
    objective: ThetaObjective
    measure: Callable[..., Metrics]  # (policy params, obs, theta) -> entropy measures


def mnse_update(
    parts: MNSEParts, steps: Steps, state: MNSEState, batch: Transition, key: jax.Array, fit_models: bool = True
) -> tuple[MNSEState, Metrics]:
    """One MNSE update (the module doc's steps 1-3) on one minibatch.

    `fit_models=False` (static): the light update of `mnse.model_every`, steps 2 and 3 with p_inv and g as they
    are; no model steps, entropy measures or lag metrics.
    """
    # 1. p_inv (Eq. 11) on its target, then its logits at the batch with the new parameters.
    fit = inverse_fit(parts.mnse, state.theta, batch, parts.floor)
    new, inverse, inv_metrics, model_metrics = {}, state.inverse, {}, {}
    if fit_models:
        inverse, inverse_opt, _, inv_metrics = steps.inverse(
            state.inverse, state.inverse_opt, batch.obs, batch.next_obs, fit.fit_on
        )
        new.update(inverse=inverse, inverse_opt=inverse_opt)
    logits = parts.inverse_apply(inverse, batch.obs, batch.next_obs)  # (B, A, M)
    log_pinv = fit.pinv_fn(logits, fit.e)  # (B,)
    model = getattr(state, "model", None)  # None without the forward model
    if fit_models and steps.model is not None:
        model, new["model_opt"], _, model_metrics = steps.model(
            state.model, state.model_opt, batch.obs, batch.action, batch.next_obs
        )
        new["model"] = model
    # 2. theta along the configured objective, with the updated p_inv (and forward model).
    theta_key, key = jax.random.split(key) if steps.objective.uses_key else (key, key)
    inputs = ThetaInputs(batch, fit.e, log_pinv, fit.pinv_fn, state.sac, inverse, model, theta_key)
    grad, theta_metrics = steps.objective.grad(parts, state.theta, inputs)
    theta, new["theta_opt"] = apply_gradient(steps.theta_tx, state.theta, state.theta_opt, grad)
    # 3. SAC on the inner policy through the new, fixed map.
    sac_state, sac_metrics = sac_step(parts, state.sac, batch, key, theta, log_pinv)
    k = action_map.slopes(theta, parts.floor)  # (A, N)
    gap = jnp.mean(log_pinv)
    diagnostics = {}
    if fit_models:
        measures = steps.measure(sac_state.policy, batch.obs, theta)
        diagnostics = {
            **measures,
            **lag_metrics(fit.pinv_fn, logits, batch.extras["e"], fit.e_current),
            "mutual_info_bound": measures["bin_entropy"] + gap,
        }
    metrics = {
        **sac_metrics,
        **inv_metrics,
        **model_metrics,
        **theta_metrics,
        **diagnostics,
        "gap_term": gap,
        "slope_min": jnp.min(k),
        "slope_max": jnp.max(k),
    }
    return state.replace(sac=sac_state, theta=theta, **new), metrics


def sac_step(
    parts: MNSEParts, sac: SACState, batch: Transition, key: jax.Array, theta: jax.Array, log_pinv: jax.Array
) -> tuple[SACState, Metrics]:
    """SAC's step through the map `theta` held fixed, with `mnse.entropy`'s bookkeeping and `mnse.gap_reward`."""
    frozen, floor, applied = jax.lax.stop_gradient(theta), parts.floor, parts.mnse.entropy == "applied"
    if parts.mnse.gap_reward:
        bonus = jnp.exp(sac.log_alpha) * log_pinv
        batch = batch.replace(reward=batch.reward + jax.lax.stop_gradient(bonus))
    sac_state, metrics = parts.sac.update(
        sac,
        batch,
        key,
        lambda x: action_map.forward(frozen, x, floor),
        lambda x: action_map.log_det_jacobian(frozen, x, floor),
        applied,
    )
    log_det = metrics["map_log_det"]  # E log|df/de| at the actor's sample: H(pi) = H(pi_i) + log_det
    metrics["applied_entropy"] = metrics["entropy"] + (0.0 if applied else log_det)
    metrics["inner_entropy"] = metrics["entropy"] - (log_det if applied else 0.0)
    return sac_state, metrics


def step_metrics(extras: dict[str, jax.Array], config: TrainConfig, eap: float | jax.Array | None = None) -> Metrics:
    """The inner actions e through the identity map: the redundant share that f_theta is compared with.

    `eap`: the run's EAP (a number, or (num_envs, 1) in an `eaps` sweep: `training.base.run_eap`); None: config.eap.
    """
    actuator = resolve_actuator(config.env, config.actuator)
    eap = config.eap if eap is None else eap
    return {"inner_redundant_fraction": jnp.mean(redundant_mask(extras["e"], eap, actuator))}
