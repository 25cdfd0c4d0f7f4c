"""Entropy measures of a tanh-Gaussian policy through an action map and an actuator, in closed form and by quadrature.

The policy's inner action is e = tanh(x), x ~ N(loc, scale) per dimension (`core.networks`). Two measures:

- `inner_bin_entropy`: H(B|s) of the inverse model's M equal bins of e. Bin j's mass is
  Phi(z(c_{j+1})) - Phi(z(c_j)), z(c) = (arctanh c - loc) / scale: exact.
- `actuator_entropy`: the entropy of the actuator output y = actuator(f_theta(e)) per dimension, with the mass
  that the actuator sends to one value (saturation: y = +-1; dead zone: y = 0) counted as discrete atoms:
  H = -sum_atoms m log m - int_cont p(y) log p(y) dy, p the (unnormalized) density of the continuous part. The atoms'
  masses and the parts of the integral that are Gaussian moments are exact; the Jacobian of the tanh,
  E[1_cont log(1 - tanh^2 x)], is integrated by Gauss-Legendre quadrature.

docs/mnse.md ("Measures") says what they mean. Everything is jit/vmap friendly; kind is a static string.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import entr
from jax.scipy.stats import norm

from mnse_jax.agents.mnse import action_map
from mnse_jax.agents.mnse.inverse_dynamics import bin_edges
from mnse_jax.core.networks import tanh_log_det
from mnse_jax.envs.actuators import linear_pieces
from mnse_jax.envs.registry import resolve_actuator

Z_MAX = 10.0  # standardized range kept: the Gaussian mass beyond it is below 1e-22
_GL_X, _GL_W = (v.astype(np.float32) for v in np.polynomial.legendre.leggauss(48))  # NumPy: no JAX at import


def _z(e: jax.Array, loc: jax.Array, scale: jax.Array) -> jax.Array:
    """Standardized pre-tanh value of inner action e, clipped to [-Z_MAX, Z_MAX] (e = +-1 is +-infinity)."""
    x = jnp.arctanh(jnp.clip(e, -1.0, 1.0))
    return jnp.clip((x - loc) / scale, -Z_MAX, Z_MAX)


def inner_bin_masses(loc: jax.Array, scale: jax.Array, n_bins: int) -> jax.Array:
    """Mass of each of M equal bins of e = tanh(x), x ~ N(loc, scale). loc, scale (..., A) -> (..., A, M)."""
    cdf = norm.cdf(_z(bin_edges(n_bins), loc[..., None], scale[..., None]))  # (..., A, M + 1)
    return jnp.diff(cdf, axis=-1)


def inner_bin_entropy(loc: jax.Array, scale: jax.Array, n_bins: int) -> jax.Array:
    """H(B|s) = -sum_{d, j} m_dj log m_dj of the inner action's bins, summed over dimensions. (...,)."""
    return jnp.sum(entr(inner_bin_masses(loc, scale, n_bins)), axis=(-2, -1))


def _cont_intervals(theta: jax.Array, floor: float, eap: float, kind: str) -> tuple[list, list]:
    """The e-intervals (lo, hi), each (A,), where the actuator is linear, and the atoms' e-intervals."""
    a_dim = theta.shape[0]
    one = jnp.ones((a_dim,), jnp.float32)

    def inv(u: float) -> jax.Array:  # (A,) the e that the map sends to u; the range's ends are fixed points
        if abs(u) == 1.0:
            return u * one
        return action_map.inverse(theta, jnp.full((1, a_dim), u, jnp.float32), floor)[0]

    linear, atoms = linear_pieces(eap, kind)
    return [(inv(lo), inv(hi)) for lo, hi in linear], [(inv(lo), inv(hi)) for lo, hi in atoms]


def _gaussian_parts(za: jax.Array, zb: jax.Array, scale: jax.Array) -> jax.Array:
    """-int_{za}^{zb} phi log phi_scale: (P) log(scale sqrt(2 pi)) + (P - [z phi(z)]_{za}^{zb}) / 2, P the mass."""
    mass = norm.cdf(zb) - norm.cdf(za)
    moment = zb * norm.pdf(zb) - za * norm.pdf(za)
    return mass * jnp.log(scale * jnp.sqrt(2.0 * jnp.pi)) + 0.5 * (mass - moment)


def _tanh_jacobian_part(za: jax.Array, zb: jax.Array, loc: jax.Array, scale: jax.Array) -> jax.Array:
    """int_{za}^{zb} phi(z) log(1 - tanh^2(loc + scale z)) dz by Gauss-Legendre, split at x = 0 (its bend)."""
    z0 = jnp.clip(-loc / scale, za, zb)
    total = jnp.zeros_like(za)
    for lo, hi in ((za, z0), (z0, zb)):
        half = 0.5 * (hi - lo)[..., None]
        z = 0.5 * (hi + lo)[..., None] + half * _GL_X  # (..., A, n)
        f = norm.pdf(z) * tanh_log_det(loc[..., None] + scale[..., None] * z)
        total = total + jnp.sum(half * _GL_W * f, axis=-1)
    return total


def actuator_entropy(
    loc: jax.Array, scale: jax.Array, theta: jax.Array, floor: float, eap: float, kind: str
) -> tuple[jax.Array, jax.Array]:
    """Entropy (nats) of y = actuator(f_theta(tanh x)) per dimension, atoms counted as discrete, and the atoms' mass.

    loc, scale (..., A); theta (A, N) the map (zeros (A, 1): the identity). Returns ((..., A), (..., A)).
    """
    intervals, atoms = _cont_intervals(theta, floor, eap, kind)
    from mnse_jax.envs.actuators import oracle_log_slope  # y's log slope in u on its linear pieces: the negative

    log_k = action_map.log_slopes(theta, floor) - oracle_log_slope(eap, kind)  # (A, N) log dy/de
    edges = bin_edges(theta.shape[-1])  # (N + 1,) the map's segments in e
    seg_lo, seg_hi = edges[:-1], edges[1:]
    atom_mass = jnp.zeros_like(loc)
    h = jnp.zeros_like(loc)
    for lo, hi in atoms:
        m = norm.cdf(_z(hi, loc, scale)) - norm.cdf(_z(lo, loc, scale))  # (..., A)
        atom_mass, h = atom_mass + m, h + entr(m)
    for lo, hi in intervals:
        za, zb = _z(lo, loc, scale), _z(hi, loc, scale)
        h = h + _gaussian_parts(za, zb, scale) + _tanh_jacobian_part(za, zb, loc, scale)
        # E[1_cont log dy/de]: the mass of each map segment inside the interval times its log slope.
        s_lo = jnp.clip(seg_lo, lo[:, None], hi[:, None])  # (A, N)
        s_hi = jnp.clip(seg_hi, lo[:, None], hi[:, None])
        seg_mass = norm.cdf(_z(s_hi, loc[..., None], scale[..., None])) - norm.cdf(
            _z(s_lo, loc[..., None], scale[..., None])
        )
        h = h + jnp.sum(seg_mass * log_k, axis=-1)
    return h, atom_mass


def policy_measures(
    loc: jax.Array, scale: jax.Array, theta: jax.Array, floor: float, eap: float | None, kind: str, n_bins: int
) -> dict[str, jax.Array]:
    """Per-update metrics at a slice of the batch's states: H(B|s) (`bin_entropy`), the actuator output's entropy
    summed over dimensions (`actuator_entropy`) and its atoms' mean mass per dimension (`actuator_atom_mass`), each
    a mean over the states. eap None (an eaps sweep: no one eap) leaves the actuator measures out."""
    out = {"bin_entropy": jnp.mean(inner_bin_entropy(loc, scale, n_bins))}
    if eap is not None:
        h, atoms = actuator_entropy(loc, scale, theta, floor, eap, kind)  # (S, A) each
        out["actuator_entropy"] = jnp.mean(jnp.sum(h, axis=-1))
        out["actuator_atom_mass"] = jnp.mean(atoms)
    return out


MEASURE_STATES = 64  # the measures use the batch's first 64 states: cheap next to the update


def make_measures(
    config: Any, policy_apply: Callable[..., tuple[jax.Array, jax.Array]], floor: float
) -> Callable[[Any, jax.Array, jax.Array], dict[str, jax.Array]]:
    """`measure(policy_params, obs (B, obs), theta (A, N)) -> metrics` (`policy_measures`) for `config`'s actuator,
    on the first MEASURE_STATES states, with no gradient. With `oracle_map` the actuator after the oracle map is the
    identity (y = its input), so the measure sees no actuator; an `eaps` sweep leaves the actuator measures out."""
    kind = "none" if config.oracle_map else resolve_actuator(config.env, config.actuator)
    eap = None if config.eaps is not None else float(config.eap)
    n_bins = config.mnse.inverse_bins

    def measure(policy_params: Any, obs: jax.Array, theta: jax.Array) -> dict[str, jax.Array]:
        params, obs, theta = jax.lax.stop_gradient((policy_params, obs[:MEASURE_STATES], theta))
        loc, scale = policy_apply(params, obs)  # (S, A) each
        return policy_measures(loc, scale, theta, floor, eap, kind, n_bins)

    return measure
