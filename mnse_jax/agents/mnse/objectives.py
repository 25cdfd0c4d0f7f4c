"""theta's objectives as named parts with one signature, and what the inverse model p_inv is fit on.

`THETA_OBJECTIVES[(mnse.objective, mnse.theta_estimator)]` is a `ThetaObjective`: `grad(parts, theta, inputs) ->
(grad (A, N), metrics)`, the gradient of a loss to descend (the agent then takes one optimizer step along it), and
whether it draws from `inputs.key`. Every objective gets the same `ThetaInputs`, so the agent calls whichever is
configured the same way; a new variant is one function and one entry. `inverse_fit` is the one place that picks
p_inv's target (`mnse.objective`, `mnse.inverse_target`). The losses themselves live in `losses`; docs/mnse.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from mnse_jax.agents.mnse import action_map
from mnse_jax.agents.mnse.inverse_target import LogPinvFn, make_log_pinv
from mnse_jax.agents.mnse.losses import joint_theta_gradient, residual_next_state, theta_loss
from mnse_jax.agents.sac.agent import SACParts, SACState
from mnse_jax.core.networks import log_prob
from mnse_jax.core.types import Metrics, PyTree, Transition


@dataclass(frozen=True)
class MNSEParts:
    """What MNSE's steps read: SAC's parts, the two models' apply functions and the `mnse.*` section."""

    sac: SACParts
    inverse_apply: Callable[..., jax.Array]  # (params, obs, next_obs) -> logits (B, A, M)
    model_apply: Callable[..., jax.Array]  # (params, obs, action) -> predicted next obs (B, obs)
    mnse: Any  # MNSEConfig
    floor: float  # the map's slope floor k_min


class ThetaInputs(NamedTuple):
    """What every theta objective is given (after this update's p_inv and forward-model steps)."""

    batch: Transition
    e: jax.Array  # (B, A) the inner action p_inv's log probability is read at (`inverse_fit`)
    log_pinv: jax.Array  # (B,) log p_inv(e | s, s') under the updated p_inv
    pinv_fn: LogPinvFn  # (logits, e) -> log p_inv (B,), for p_inv's target
    sac: SACState  # SAC's state before this update's SAC step
    inverse: PyTree  # the updated p_inv
    model: PyTree | None  # the updated forward model g (theta_estimator=model), else None
    key: jax.Array  # for objectives that sample the policy


class ThetaObjective(NamedTuple):
    grad: Callable[[MNSEParts, jax.Array, ThetaInputs], tuple[jax.Array, Metrics]]
    uses_key: bool  # draws from `ThetaInputs.key` (the SAC step then gets the other half of the update's key)


class InverseFit(NamedTuple):
    """p_inv's target for one update: what it is fit on, the inner action it is read at, and how."""

    fit_on: jax.Array  # (B, A) the stored or re-inverted inner action, or the applied action (applied target)
    e: jax.Array  # (B, A) the inner action log p_inv is read at
    e_current: jax.Array  # (B, A) f_theta^{-1}(a_t) under the current map
    pinv_fn: LogPinvFn


def inverse_fit(mnse: Any, theta: jax.Array, batch: Transition, floor: float) -> InverseFit:
    """`joint` reads p_inv at the stored inner action (Algorithm 1, line 6), `paper` at f_theta^{-1}(a_t); it is fit
    on that e, or with `inverse_target=applied` on the applied action's bins, converted through the current map."""
    e_current = action_map.inverse(theta, batch.action, floor)  # (B, A)
    e = batch.extras["e"] if mnse.objective == "joint" else e_current  # (B, A)
    fit_on = batch.action if mnse.inverse_target == "applied" else e
    return InverseFit(fit_on, e, e_current, make_log_pinv(mnse.inverse_target, theta, floor, mnse.inverse_bins))


def through_model(parts: MNSEParts, x: ThetaInputs, e: jax.Array) -> Callable[[jax.Array], jax.Array]:
    """a -> log p_inv(e | s, s'(a)) (B,), s'(a) = s' + g(s, a) - g(s, a_t); p_inv and g held fixed."""
    inverse, model = jax.lax.stop_gradient((x.inverse, x.model))
    b = x.batch

    def log_pinv_of_action(a: jax.Array) -> jax.Array:
        s_next = residual_next_state(lambda u: parts.model_apply(model, b.obs, u), a, b.action, b.next_obs)
        return x.pinv_fn(parts.inverse_apply(inverse, b.obs, s_next), e)  # (B,)

    return log_pinv_of_action


def joint(parts: MNSEParts, theta: jax.Array, x: ThetaInputs) -> tuple[jax.Array, Metrics]:
    """Eq. 9: Q(s, f_theta(e)) on a fresh policy sample + w * alpha * gap on the stored e, through the forward model."""
    e_policy, _ = parts.sac.sample(x.sac.policy, x.batch.obs, x.key)  # (B, A), the actor's kind of sample
    q_params = jax.lax.stop_gradient(x.sac.q)
    q_of_action = lambda a: jnp.min(parts.sac.q_net.apply(q_params, x.batch.obs, a), axis=0)  # (B,)
    e_stored = x.batch.extras["e"]
    gap_of_action = through_model(parts, x, e_stored)
    alpha = jnp.exp(x.sac.log_alpha)
    w = parts.mnse.gap_weight
    return joint_theta_gradient(theta, e_policy, q_of_action, e_stored, gap_of_action, alpha, parts.floor, w)


def gap_pathwise(parts: MNSEParts, theta: jax.Array, x: ThetaInputs) -> tuple[jax.Array, Metrics]:
    """The gap alone, -mean log p_inv(e | s, s'(f_theta(e))), pathwise through the forward model.

    Here e = f_theta^{-1}(a_t) at this theta, so f_theta(e) = a_t and s'(a_t) = s'_t: the chain rule
    d/dtheta = (d log p_inv / d s' at s'_t) (dg/da at a_t) (df/dtheta at e) needs p_inv's and g's values only at
    the batch itself, where the update already has p_inv's logits (XLA shares that forward pass) and g's value at a_t.
    """
    inverse, model = jax.lax.stop_gradient((x.inverse, x.model))
    b = x.batch
    gap_of_next = lambda s: jnp.mean(x.pinv_fn(parts.inverse_apply(inverse, b.obs, s), x.e))
    d_next = jax.grad(gap_of_next)(b.next_obs)  # (B, obs)
    _, g_vjp = jax.vjp(lambda a: parts.model_apply(model, b.obs, a), b.action)
    (d_action,) = g_vjp(d_next)  # (B, A): d mean log p_inv / d a at a_t
    e = jax.lax.stop_gradient(x.e)
    loss = lambda th: -jnp.sum(d_action * action_map.forward(th, e, parts.floor))
    return jax.grad(loss)(theta), {}


def _score_function(estimator: str) -> Callable[[MNSEParts, jax.Array, ThetaInputs], tuple[jax.Array, Metrics]]:
    """The gap alone by a score-function estimator (`losses.theta_loss`) at the stored applied actions."""

    def grad(parts: MNSEParts, theta: jax.Array, x: ThetaInputs) -> tuple[jax.Array, Metrics]:
        def log_pi_inner(e: jax.Array) -> jax.Array:  # (B,), for the full score
            loc, scale = parts.sac.policy_net.apply(x.sac.policy, x.batch.obs)
            return log_prob(loc, scale, jnp.arctanh(jnp.clip(e, -1 + 1e-6, 1 - 1e-6)))

        def loss(th: jax.Array) -> jax.Array:
            return theta_loss(
                th,
                x.batch.action,
                x.log_pinv,
                estimator=estimator,
                baseline=parts.mnse.theta_baseline,
                log_pi_inner_fn=log_pi_inner if estimator == "score" else None,
                slope_floor=parts.floor,
            )

        return jax.grad(loss)(theta), {}

    grad.__name__ = f"gap_{estimator}"
    return grad


THETA_OBJECTIVES: dict[tuple[str, str], ThetaObjective] = {
    ("joint", "model"): ThetaObjective(joint, uses_key=True),
    ("paper", "model"): ThetaObjective(gap_pathwise, uses_key=False),
    ("paper", "paper"): ThetaObjective(_score_function("paper"), uses_key=False),  # Eq. 13
    ("paper", "score"): ThetaObjective(_score_function("score"), uses_key=False),
}


def theta_objective(mnse: Any) -> ThetaObjective:
    """The configured objective; a one-line ValueError for a pair the table does not have."""
    pair = (mnse.objective, mnse.theta_estimator)
    if pair not in THETA_OBJECTIVES:
        raise ValueError(f"(objective, theta_estimator)={pair!r} is not allowed; allowed: {list(THETA_OBJECTIVES)}")
    return THETA_OBJECTIVES[pair]
