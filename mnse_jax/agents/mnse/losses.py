"""MNSE losses: inverse dynamics MLE (Eq. 11) and surrogate losses for the action-map update.

Every theta loss is a surrogate whose autodiff gradient is the (negated) estimator, so an optimiser that
DESCENDS the loss ASCENDS its objective: the gap term J(theta) = E_{e~pi_i} E_{s'~P(.|s, f_theta(e))} log p_inv(e|s,s')
alone (`mnse.objective=paper`: Eq. 10 / Theorem 5.2), or the return and the gap together (`joint_theta_loss`,
`mnse.objective=joint`: Eq. 9 with the map inside the policy). The log p_inv weights are always wrapped in
stop_gradient. See docs/mnse.md for which estimator is biased and by how much (the paper's Eq. 13 is NOT an unbiased
gradient of J in general) and for why the joint objective uses the stored inner action.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from mnse_jax.agents.mnse import action_map
from mnse_jax.agents.mnse.config import THETA_BASELINES, THETA_ESTIMATORS
from mnse_jax.agents.mnse.inverse_dynamics import accuracy, nll_loss
from mnse_jax.core.update import weighted_mean

ESTIMATORS = tuple(e for e in THETA_ESTIMATORS if e != "model")  # the score-function estimators of theta_loss


def _mean(x: jax.Array, weights: jax.Array | None) -> jax.Array:
    """The batch mean of x, weighted by `weights` where given."""
    return jnp.mean(x) if weights is None else weighted_mean(x, weights)


def gap_term(log_pinv: jax.Array) -> jax.Array:
    """Diagnostic: mean of log p_inv(e|s,s') over the batch (<= 0; 0 means no redundancy)."""
    return jnp.mean(log_pinv)


def theta_score(
    theta: jax.Array,
    a: jax.Array,
    estimator: str = "paper",
    log_pi_inner_fn: Callable[[jax.Array], jax.Array] | None = None,
    slope_floor: float = 0.0,
) -> jax.Array:
    """Per-sample log-density whose theta-gradient is the estimator's score. (B,).

    "paper":  log |df/de|^{-1} at e_t = f^{-1}(a_t; theta) held fixed (Eq. 13 / App. D).
    "score":  the full log pi_theta(a|s) = log pi_i(f^{-1}(a; theta)|s) + log |df^{-1}/da|, which needs
              ``log_pi_inner_fn(e) -> (B,)`` (the inner policy's log density, batch-aligned with a).
    """
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    e = action_map.inverse(theta, a, slope_floor)  # (B, act_dim), depends on theta
    if estimator == "paper":
        return -action_map.log_det_jacobian(theta, jax.lax.stop_gradient(e), slope_floor)
    if log_pi_inner_fn is None:
        raise ValueError("estimator='score' needs log_pi_inner_fn(e) -> (B,), got None")
    return action_map.log_prob_env_action(theta, log_pi_inner_fn(e), e, slope_floor)


def theta_loss(
    theta: jax.Array,
    a: jax.Array,
    log_pinv_weight: jax.Array,
    weights: jax.Array | None = None,
    estimator: str = "paper",
    baseline: str = "none",
    log_pi_inner_fn: Callable[[jax.Array], jax.Array] | None = None,
    slope_floor: float = 0.0,
) -> jax.Array:
    """Score-function surrogate: -grad_theta of this = batch mean of score(a) * (log p_inv - b).

    Args:
      theta: (act_dim, N) action-map parameters.
      a: (B, act_dim) env actions from the buffer; e_t = f^{-1}(a_t; theta) is recomputed inside.
      log_pinv_weight: (B,) log p_inv(e_t | s_t, s_t+1) (stop_gradient is applied here).
      weights: (B,) sample weights of the mean (quadrature weights for an exact expectation); None = plain mean.
      estimator: "paper" (Eq. 13, default) or "score" (full env-action score; needs log_pi_inner_fn).
      baseline: "none", or "mean" (subtract the batch mean of the weight). Caution: neither score
        has zero mean for the piecewise-linear map, so "mean" changes the expectation (docs/mnse.md).
      slope_floor: the map's k_min (action_map).
    """
    if baseline not in THETA_BASELINES:
        raise ValueError(f"baseline must be one of {THETA_BASELINES}, got {baseline!r}")
    if log_pinv_weight.shape != a.shape[:-1]:
        raise ValueError(f"log_pinv_weight must have shape {a.shape[:-1]}, got {log_pinv_weight.shape}")
    w = jax.lax.stop_gradient(log_pinv_weight)  # (B,)
    if baseline == "mean":
        w = w - _mean(w, weights)
    score = theta_score(theta, a, estimator, log_pi_inner_fn, slope_floor)  # (B,)
    return -_mean(score * w, weights)


def pathwise_theta_loss(
    theta: jax.Array,
    e: jax.Array,
    log_pinv_of_action_fn: Callable[[jax.Array], jax.Array],
    weights: jax.Array | None = None,
    slope_floor: float = 0.0,
) -> jax.Array:
    """Reparameterised surrogate -mean log p_inv(e | s, s'(f_theta(e))); unbiased for grad J.

    ``log_pinv_of_action_fn(a) -> (B,)`` must be differentiable in the env action a (B, act_dim): e.g.
    log p_inv(e | s, step(s, a)) with a differentiable simulator (MJX) and a reparameterised noise sample,
    or ``residual_next_state`` of a learned forward model (estimator "model"). e (B, act_dim) is held fixed.
    """
    a = action_map.forward(theta, jax.lax.stop_gradient(e), slope_floor)  # (B, act_dim)
    return -_mean(log_pinv_of_action_fn(a), weights)


def joint_theta_loss(
    theta: jax.Array,
    e_policy: jax.Array,
    q_of_action_fn: Callable[[jax.Array], jax.Array],
    e_stored: jax.Array,
    log_pinv_of_action_fn: Callable[[jax.Array], jax.Array],
    alpha: jax.Array,
    slope_floor: float = 0.0,
    gap_weight: float = 1.0,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Eq. 9 for theta: -(mean Q(s, f_theta(e_policy)) + w alpha mean log p_inv(e_stored | s, s'(f_theta(e_stored)))).

    Both terms are pathwise in theta with the inner actions held fixed, so theta moves the *applied* actions and
    never the bins of e: it cannot gain by re-binning the same applied actions (docs/mnse.md, section 7).

    Args:
      theta: (act_dim, N) action-map parameters.
      e_policy: (B, act_dim) a reparameterized sample of the current inner policy at the batch's states (the
        actor's sample; no gradient reaches the policy here).
      q_of_action_fn: a (B, act_dim) -> (B,) critic value min_i Q_i(s, a) at the batch's states (critic fixed).
      e_stored: (B, act_dim) the inner actions the policy sampled when the transitions were collected (Algorithm 1,
        line 6), with which p_inv is fit.
      log_pinv_of_action_fn: a (B, act_dim) -> (B,) log p_inv(e_stored | s, s'(a)), differentiable in a (e.g. the
        residual next state of a learned forward model, `residual_next_state`).
      alpha: () SAC's temperature, the weight of the entropy term (stop_gradient is applied here).
      gap_weight: w, the weight of the gap term (`mnse.gap_weight`): 1 is Eq. 9, 0 is theta on Q alone.
    Returns (loss, {"theta_q": mean Q term, "theta_gap": mean gap term}).
    """
    q_fn, gap_fn = _joint_terms(e_policy, q_of_action_fn, e_stored, log_pinv_of_action_fn, slope_floor)
    q, gap = q_fn(theta), gap_fn(theta)
    alpha = jax.lax.stop_gradient(alpha)
    return -(q + gap_weight * alpha * gap), {"theta_q": q, "theta_gap": gap}


def _joint_terms(
    e_policy: jax.Array,
    q_of_action_fn: Callable[[jax.Array], jax.Array],
    e_stored: jax.Array,
    log_pinv_of_action_fn: Callable[[jax.Array], jax.Array],
    slope_floor: float,
) -> tuple[Callable[[jax.Array], jax.Array], Callable[[jax.Array], jax.Array]]:
    """The two terms of Eq. 9 as functions of theta: mean Q(s, f_theta(e_policy)) and mean log p_inv(e_stored | s,
    s'(f_theta(e_stored))), with the inner actions held fixed."""
    e_policy, e_stored = jax.lax.stop_gradient((e_policy, e_stored))
    q_fn = lambda th: jnp.mean(q_of_action_fn(action_map.forward(th, e_policy, slope_floor)))
    gap_fn = lambda th: jnp.mean(log_pinv_of_action_fn(action_map.forward(th, e_stored, slope_floor)))
    return q_fn, gap_fn


def joint_theta_gradient(
    theta: jax.Array,
    e_policy: jax.Array,
    q_of_action_fn: Callable[[jax.Array], jax.Array],
    e_stored: jax.Array,
    log_pinv_of_action_fn: Callable[[jax.Array], jax.Array],
    alpha: jax.Array,
    slope_floor: float = 0.0,
    gap_weight: float = 1.0,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The gradient of `joint_theta_loss` (same arguments) from its two terms' gradients, and what each asks of theta.

    Each term is differentiated on its own (they share no computation), so the step costs what the loss's gradient
    costs; the loss gradient is -(g_q + w * alpha * g_gap). The diagnostics are those of the two directions whatever
    w is (with w = 0 they say what the gap term would have asked): the norm of g_q, of alpha * g_gap, and their
    cosine (0 where either is zero). Returns (grad (act_dim, N), metrics).
    """
    q_fn, gap_fn = _joint_terms(e_policy, q_of_action_fn, e_stored, log_pinv_of_action_fn, slope_floor)
    alpha = jax.lax.stop_gradient(alpha)
    q, g_q = jax.value_and_grad(q_fn)(theta)  # (act_dim, N)
    gap, g_gap = jax.value_and_grad(gap_fn)(theta)
    g_gap = alpha * g_gap
    norm_q, norm_gap = jnp.linalg.norm(g_q), jnp.linalg.norm(g_gap)
    denom = norm_q * norm_gap
    cosine = jnp.where(denom > 0, jnp.sum(g_q * g_gap) / jnp.where(denom > 0, denom, 1.0), 0.0)
    metrics = {
        "theta_q": q,
        "theta_gap": gap,
        "theta_grad_q_norm": norm_q,
        "theta_grad_gap_norm": norm_gap,  # alpha * d gap / d theta, before the weight w
        "theta_grad_cosine": cosine,
    }
    return -(g_q + gap_weight * g_gap), metrics


def residual_next_state(
    model_fn: Callable[[jax.Array], jax.Array], a: jax.Array, a_data: jax.Array, next_obs: jax.Array
) -> jax.Array:
    """s'(a) = s'_t + g(a) - g(a_t) with g(a_t) held fixed: the observed next state, moved by the model. (B, obs).

    ``model_fn(a) -> (B, obs)`` is the learned mean next state g(s_t, a) at the batch's states. At a = a_t the
    value is exactly s'_t (the residual s'_t - g(s_t, a_t) plays the noise sample xi_t), and d s'/da = dg/da.
    If s' = m(s, a) + xi with xi independent of a and g = m, the pathwise loss through this is exact
    (docs/mnse.md, section 3b); a wrong g biases it only through dg/da - dm/da.
    """
    return next_obs + model_fn(a) - jax.lax.stop_gradient(model_fn(a_data))


def inverse_dynamics_loss(
    params: Any,
    apply_fn: Callable[..., jax.Array],
    obs: jax.Array,
    next_obs: jax.Array,
    e: jax.Array,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Eq. 11 NLL of the binned inverse dynamics; returns (loss, metrics) for value_and_grad(has_aux=True).

    ``apply_fn(params, obs, next_obs) -> logits (B, act_dim, M)``; e (B, act_dim) should be the inner
    action under the CURRENT map, f_theta^{-1}(a), so p_inv tracks theta (docs/mnse.md).
    """
    logits = apply_fn(params, obs, next_obs)
    loss = nll_loss(logits, e)
    metrics = {"inv_nll": loss, "inv_accuracy": accuracy(logits, e), "gap_term": -loss}
    return loss, metrics
