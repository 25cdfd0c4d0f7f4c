"""Toy one-step MDP of paper Sec. 4.1 / App. A: ``s' = max(a, 0)`` under a Gaussian policy N(mu, sigma^2).

The next-state distribution is *mixed*: a point mass ``Phi(-mu/sigma)`` at ``s' = 0`` plus the Gaussian
density on ``(0, inf)``. Appendix A's "next-state entropy" is ``-int_0^inf p(x) log p(x) dx``, the
differential-entropy contribution of the continuous part only. With ``m = mu / sigma`` it has the closed form

    H(mu, sigma) = Phi(m) log(sqrt(2 pi e) sigma) - m phi(m) / 2,

and ``dH/dmu = phi(m) / sigma * (log(sqrt(2 pi) sigma) + m^2 / 2)``. The paper's printed final line of
Eq. 4/16 equals ``H + log(sigma)`` (see ``paper_eq16`` and docs/toy.md). All functions are pure, broadcast
over ``mu``/``sigma`` and are jit/grad friendly; a concrete non-positive ``sigma`` raises ``ValueError``
(under ``jit`` it yields NaN instead).
"""

from __future__ import annotations

import math
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr

Array = jax.Array
ArrayLike = jax.typing.ArrayLike

_HALF_LOG_2PI: float = 0.5 * math.log(2.0 * math.pi)
_HALF_LOG_2PIE: float = 0.5 * math.log(2.0 * math.pi * math.e)
#: Below this sigma the next-state entropy is *decreasing* in mu on an interval around mu = 0.
SIGMA_MONOTONE: float = 1.0 / math.sqrt(2.0 * math.pi)

__all__ = [
    "SIGMA_MONOTONE",
    "d_next_state_entropy_dmu",
    "d_next_state_entropy_dsigma",
    "decreasing_mu_halfwidth",
    "entropy_ascent",
    "mixed_entropy",
    "next_state_entropy",
    "next_state_entropy_grad",
    "paper_eq16",
    "point_mass",
    "policy_density",
    "policy_entropy",
    "redundant_probability",
    "sample_next_states",
]


def _check_sigma(sigma: ArrayLike) -> None:
    """Raise ValueError for a concrete sigma that is not finite and > 0 (tracers are not checked)."""
    try:
        s = np.asarray(sigma)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return
    if s.size and not np.all(np.isfinite(s) & (s > 0)):
        raise ValueError(f"sigma must be finite and > 0, got {sigma!r}")


def _broadcast_float(mu: ArrayLike, sigma: ArrayLike) -> tuple[Array, Array]:
    """Cast mu, sigma to the default float dtype and broadcast them to a common shape."""
    dt = jnp.result_type(float)
    return tuple(jnp.broadcast_arrays(jnp.asarray(mu, dt), jnp.asarray(sigma, dt)))  # type: ignore[return-value]


def _phi(z: Array) -> Array:
    """Standard normal density."""
    return jnp.exp(-0.5 * z * z - _HALF_LOG_2PI)


def policy_density(a: ArrayLike, mu: ArrayLike, sigma: ArrayLike) -> Array:
    """Gaussian policy density N(a; mu, sigma^2) (for plotting Fig. 1)."""
    _check_sigma(sigma)
    sigma = jnp.asarray(sigma)
    return _phi((jnp.asarray(a) - mu) / sigma) / sigma


def policy_entropy(sigma: ArrayLike) -> Array:
    """Differential entropy of N(mu, sigma^2): log(sqrt(2 pi e) sigma) (paper Eq. 3/15), independent of mu."""
    _check_sigma(sigma)
    return _HALF_LOG_2PIE + jnp.log(jnp.asarray(sigma, dtype=jnp.result_type(float)))


def point_mass(mu: ArrayLike, sigma: ArrayLike) -> Array:
    """P(s' = 0) = P(a <= 0) = Phi(-mu / sigma): the atom of the rectified Gaussian at zero."""
    _check_sigma(sigma)
    return ndtr(-jnp.asarray(mu, dtype=jnp.result_type(float)) / sigma)


def redundant_probability(mu: ArrayLike, sigma: ArrayLike) -> Array:
    """Probability of the redundant action region a < 0 (gray area of Fig. 1); equals ``point_mass``."""
    return point_mass(mu, sigma)


def next_state_entropy(mu: ArrayLike, sigma: ArrayLike) -> Array:
    """Closed form of App. A's -int_0^inf p log p dx: Phi(m) log(sqrt(2 pi e) sigma) - m phi(m) / 2.

    Here m = mu / sigma. Derivation: with a = -m, int_a^inf -phi log phi dz = (1 - Phi(a)) log(2 pi e) / 2
    + a phi(a) / 2 (integrate z^2 phi by parts), plus log(sigma) (1 - Phi(a)) from the change of variables.
    """
    _check_sigma(sigma)
    m = jnp.asarray(mu, dtype=jnp.result_type(float)) / sigma
    return ndtr(m) * (_HALF_LOG_2PIE + jnp.log(sigma)) - 0.5 * m * _phi(m)


def mixed_entropy(mu: ArrayLike, sigma: ArrayLike) -> Array:
    """Entropy of the mixed next-state law w.r.t. (delta_0 + Lebesgue): -P0 log P0 + next_state_entropy.

    Not used by the paper; offered because the point mass is otherwise ignored. Unlike
    ``next_state_entropy`` it need not be monotone in mu (for sigma = 1 it peaks near mu = 2.4, slightly
    above the policy entropy).
    """
    p0 = point_mass(mu, sigma)
    return -jax.scipy.special.xlogy(p0, p0) + next_state_entropy(mu, sigma)


def paper_eq16(mu: ArrayLike, sigma: ArrayLike) -> Array:
    """The paper's printed last line of Eq. 4/16, in closed form.

    log(sqrt(2 pi e) sigma) + Phi(mu/sigma) log(sigma) - int_{-inf}^{-mu/sigma} -phi log phi dz, where the
    integral is Phi(a) log(2 pi e) / 2 - a phi(a) / 2 with a = -mu/sigma. It equals
    ``next_state_entropy + log(sigma)``: the step from the 5th to the 6th line of Eq. 16 replaces
    int_R -phi log phi dz = log(sqrt(2 pi e)) by log(sqrt(2 pi e) sigma).
    """
    _check_sigma(sigma)
    a = -jnp.asarray(mu, dtype=jnp.result_type(float)) / sigma
    lower_part = ndtr(a) * _HALF_LOG_2PIE - 0.5 * a * _phi(a)
    return _HALF_LOG_2PIE + jnp.log(sigma) + ndtr(-a) * jnp.log(sigma) - lower_part


def next_state_entropy_grad(mu: ArrayLike, sigma: ArrayLike) -> tuple[Array, Array]:
    """Closed-form (dH/dmu, dH/dsigma) of ``next_state_entropy``.

    dH/dmu = phi(m) g / sigma, dH/dsigma = (Phi(m) - m phi(m) g) / sigma, g = log(sqrt(2 pi) sigma) + m^2/2.
    Hence H increases in mu everywhere iff sigma >= 1/sqrt(2 pi) (``SIGMA_MONOTONE``).
    """
    _check_sigma(sigma)
    m = jnp.asarray(mu, dtype=jnp.result_type(float)) / sigma
    g = _HALF_LOG_2PI + jnp.log(sigma) + 0.5 * m * m
    pdf = _phi(m)
    return pdf * g / sigma, (ndtr(m) - m * pdf * g) / sigma


def d_next_state_entropy_dmu(mu: ArrayLike, sigma: ArrayLike) -> Array:
    """dH/dmu by autodiff (broadcasts over mu, sigma)."""
    _check_sigma(sigma)
    mu, sigma = _broadcast_float(mu, sigma)
    grad = jax.grad(lambda m_, s_: next_state_entropy(m_, s_), argnums=0)
    return jnp.vectorize(grad)(mu, sigma)


def d_next_state_entropy_dsigma(mu: ArrayLike, sigma: ArrayLike) -> Array:
    """dH/dsigma by autodiff (broadcasts over mu, sigma)."""
    _check_sigma(sigma)
    mu, sigma = _broadcast_float(mu, sigma)
    grad = jax.grad(lambda m_, s_: next_state_entropy(m_, s_), argnums=1)
    return jnp.vectorize(grad)(mu, sigma)


def decreasing_mu_halfwidth(sigma: ArrayLike) -> Array:
    """Half-width w of the mu interval (-w, w) on which the next-state entropy decreases in mu.

    w = sigma sqrt(max(0, -2 log(sqrt(2 pi) sigma))) (where g < 0 in ``next_state_entropy_grad``). Zero for
    sigma >= 1/sqrt(2 pi), so for sigma in {1, 1.5, 2} H is strictly increasing in mu on all of R.
    """
    _check_sigma(sigma)
    sigma = jnp.asarray(sigma, dtype=jnp.result_type(float))
    return sigma * jnp.sqrt(jnp.maximum(0.0, -2.0 * (_HALF_LOG_2PI + jnp.log(sigma))))


def sample_next_states(key: Array, mu: ArrayLike, sigma: ArrayLike, n: int) -> tuple[Array, Array]:
    """Sample n actions a ~ N(mu, sigma^2) and next states s' = max(a, 0); returns (a, s'), each (n,)."""
    _check_sigma(sigma)
    if not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n must be a positive int, got {n!r}")
    a = mu + sigma * jax.random.normal(key, (int(n),))  # (n,)
    return a, jnp.maximum(a, 0.0)


def entropy_ascent(
    objective: Literal["policy", "next_state"], mu0: float, sigma0: float, lr: float, steps: int
) -> tuple[Array, Array]:
    """Plain gradient ascent on (mu, sigma) of the policy or next-state entropy (Fig. 1 updates).

    Returns the trajectories (mus, sigmas), each (steps + 1,), starting at (mu0, sigma0). For "policy" the
    mu-gradient is exactly zero, so mu stays fixed and only sigma grows (Fig. 1 left); "next_state" moves both
    (Fig. 1 right).
    """
    fns = {"policy": lambda m, s: policy_entropy(s) + 0.0 * m, "next_state": next_state_entropy}
    if objective not in fns:
        raise ValueError(f"objective must be 'policy' or 'next_state', got {objective!r}")
    if not isinstance(steps, int | np.integer) or steps < 0:
        raise ValueError(f"steps must be a non-negative int, got {steps!r}")
    if not lr > 0:
        raise ValueError(f"lr must be > 0, got {lr!r}")
    _check_sigma(sigma0)
    grad_fn = jax.grad(fns[objective], argnums=(0, 1))

    def step(carry: tuple[Array, Array], _: None) -> tuple[tuple[Array, Array], tuple[Array, Array]]:
        m, s = carry
        gm, gs = grad_fn(m, s)
        new = (m + lr * gm, s + lr * gs)
        return new, new

    init = (jnp.asarray(mu0, jnp.result_type(float)), jnp.asarray(sigma0, jnp.result_type(float)))
    _, (mus, sigmas) = jax.lax.scan(step, init, None, length=int(steps))
    return jnp.concatenate([init[0][None], mus]), jnp.concatenate([init[1][None], sigmas])
