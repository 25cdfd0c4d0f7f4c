"""Intrinsic rewards for SAC as pure functions: NovelD (Zhang et al. 2021) and MinRed (Baram et al. 2021).

NovelD: a fixed random target network phi and a trained predictor phi_hat on observations; the novelty is
n(s) = ||phi_hat(s) - phi(s)||_2 (it shrinks where the predictor has been trained) and the bonus of a
transition is max(n(s') - alpha n(s), 0): reward for crossing from explored into less explored states.

MinRed: an action model q(a | s, s') (a Gaussian) fit by maximum likelihood on replay; the bonus of a stored
transition is g = log q(a | s, s') - log pi(a~ | s) with a~ a fresh sample of the current policy, an estimate
of -H(A | S', s) + H(A | s) = I(A; S' | s): actions that leave distinguishable next states are rewarded.
docs/baselines.md says where these differ from the original papers and code.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from mnse_jax.config.checks import ConfigError, Section, field_help, widths
from mnse_jax.core.types import Metrics, PyTree
from mnse_jax.core.update import weighted_mean

ApplyFn = Callable[..., jax.Array]
IMPORTANCE_CLIP = (1e-4, 10.0)  # MinRed's clipping of pi / behaviour (the authors' code)


# --- NovelD


def novelty(predictor_apply: ApplyFn, predictor: PyTree, target_embedding: jax.Array, obs: jax.Array) -> jax.Array:
    """n(s) = ||phi_hat(s) - phi(s)||_2 for a batch. obs (B, obs_dim), target_embedding (B, k) -> (B,)."""
    diff = predictor_apply(predictor, obs) - jax.lax.stop_gradient(target_embedding)
    return jnp.sqrt(jnp.sum(diff**2, axis=-1) + 1e-12)  # the epsilon keeps the gradient finite at n = 0


def noveld_bonus(novelty_obs: jax.Array, novelty_next: jax.Array, alpha: float) -> jax.Array:
    """max(n(s') - alpha n(s), 0), elementwise. (B,)."""
    return jnp.maximum(novelty_next - alpha * novelty_obs, 0.0)


def predictor_loss(
    predictor: PyTree,
    predictor_apply: ApplyFn,
    target_embedding: jax.Array,
    obs: jax.Array,
) -> tuple[jax.Array, Metrics]:
    """Distillation loss E ||phi_hat(s) - phi(s)||^2 (mean over the batch); the target is fixed."""
    n = novelty(predictor_apply, predictor, target_embedding, obs)  # (B,)
    return jnp.mean(n**2), {"novelty_mean": jnp.mean(n)}


@struct.dataclass
class RunningMean:
    """Exponential moving average with bias correction (as Adam's): `value` is the mean of what was seen."""

    total: jax.Array  # () sum of rate-weighted values
    weight: jax.Array  # () sum of the weights, 1 - (1 - rate)^k after k updates

    @property
    def value(self) -> jax.Array:
        return jnp.where(self.weight > 0, self.total / jnp.where(self.weight > 0, self.weight, 1.0), 1.0)


def running_mean_init() -> RunningMean:
    """Nothing seen yet: `value` is 1, so dividing by it is the identity."""
    return RunningMean(jnp.zeros(()), jnp.zeros(()))


def running_mean_update(stats: RunningMean, x: jax.Array, rate: float) -> RunningMean:
    """Fold the scalar `x` in with weight `rate`."""
    return RunningMean((1.0 - rate) * stats.total + rate * x, (1.0 - rate) * stats.weight + rate)


# --- MinRed


def gaussian_log_prob(loc: jax.Array, scale: jax.Array, x: jax.Array) -> jax.Array:
    """log N(x; loc, diag(scale^2)), summed over the last axis. (...,)."""
    z = (x - loc) / scale
    return jnp.sum(-0.5 * z**2 - jnp.log(scale) - 0.5 * jnp.log(2.0 * jnp.pi), axis=-1)


def action_model_log_prob(
    model_apply: ApplyFn, params: PyTree, obs: jax.Array, next_obs: jax.Array, action: jax.Array
) -> jax.Array:
    """log q(a | s, s') of a Gaussian model `model_apply(params, obs, next_obs) -> (loc, scale)`. (B,)."""
    loc, scale = model_apply(params, obs, next_obs)
    return gaussian_log_prob(loc, scale, action)


def action_model_loss(
    params: PyTree,
    model_apply: ApplyFn,
    obs: jax.Array,
    next_obs: jax.Array,
    action: jax.Array,
    weights: jax.Array | None = None,
) -> tuple[jax.Array, Metrics]:
    """Negative log-likelihood -sum(w log q) / sum(w) of the stored actions (the plain mean without `weights`).

    `weights` (B,) are importance weights (self-normalized by the weighted mean). (scalar, aux).
    """
    log_q = action_model_log_prob(model_apply, params, obs, next_obs, action)  # (B,)
    loss = -jnp.mean(log_q) if weights is None else -weighted_mean(log_q, weights)
    return loss, {"action_model_log_prob": jnp.mean(log_q)}


def importance_weights(log_pi: jax.Array, log_behaviour: jax.Array) -> jax.Array:
    """pi(a|s) / mu(a|s) of stored actions under the current policy, clipped to [1e-4, 10]. (B,)."""
    return jnp.clip(jnp.exp(log_pi - log_behaviour), *IMPORTANCE_CLIP)


def minred_bonus(log_q: jax.Array, log_pi_fresh: jax.Array) -> jax.Array:
    """g = log q(a | s, s') - log pi(a~ | s), without gradient. (B,)."""
    return jax.lax.stop_gradient(log_q - log_pi_fresh)


_COEF_HELP = "intrinsic reward coefficient (paper's search: 5e-3 to 5e-1)"
_COEFS_HELP = (
    "sweep: one run per (coefficient, seed) pair, all vmapped in one program, coefficient-major "
    "(run i: coefs[i // seeds], seed + i % seeds); null = coef for every seed"
)


@dataclass(frozen=True)
class BonusConfig(Section):
    """What NovelD and MinRed share: a bonus coefficient and its sweep (then each one's lr and hidden widths)."""

    coef: float = field_help(0.05, _COEF_HELP)
    coefs: tuple[float, ...] | None = field_help(None, _COEFS_HELP)

    def validate(self) -> None:
        self._positive("coef", zero_ok=True)
        self._positive("lr")
        widths(self.key("hidden"), self.hidden)  # type: ignore[attr-defined]  # declared by each subclass
        if self.coefs is not None and (not self.coefs or any(float(v) < 0 for v in self.coefs)):
            raise ConfigError(
                f"{self.key('coefs')}={list(self.coefs)!r} is invalid; allowed: a non-empty list of numbers >= 0"
            )
