"""`mnse.inverse_target`: p_inv on the applied action's bins, converted to the inner action's bins through the current
map (against quadrature of the bin-uniform density through a known map), and its use in the agent's inverse-model
loss, gap and theta step; the fit-lag diagnostic."""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mnse_jax.agents.mnse import action_map, inverse_target
from mnse_jax.agents.mnse.inverse_dynamics import bin_edges, log_prob, nll_loss

FLOOR = 0.1


def _theta(seed: int, a_dim: int = 2, n: int = 20, size: float = 1.0) -> jax.Array:
    return jnp.asarray(np.random.default_rng(seed).normal(size=(a_dim, n)) * size, jnp.float32)


def _logits(seed: int, m: int, a_dim: int = 2) -> jax.Array:
    return jnp.asarray(np.random.default_rng(seed).normal(size=(1, a_dim, m)) * 1.5, jnp.float32)


def _e_bin_masses(logits: jax.Array, theta: jax.Array, m: int) -> np.ndarray:
    """exp of the converted log mass at each e-bin's centre, per dimension: (A, M)."""
    centres = np.asarray(bin_edges(m))[:-1] + 1.0 / m
    transfer = inverse_target.transfer_matrix(theta, FLOOR, m)
    one = lambda d, c: inverse_target.inner_log_prob_from_applied(
        logits[:, d : d + 1], jnp.full((1, 1), c, jnp.float32), transfer[d : d + 1]
    )[0]  # log mass of the e-bin holding c, dimension d
    rows = [[float(jnp.exp(one(d, c))) for c in centres] for d in range(theta.shape[0])]
    return np.asarray(rows)


@pytest.mark.parametrize(("n_map", "m"), [(20, 20), (7, 12), (20, 5)])
def test_converted_masses_sum_to_one_and_match_quadrature_through_a_known_map(n_map: int, m: int) -> None:
    """P(E_i) = int_{E_i} p(f(e)) k(e) de for the a-bin-uniform density p(a) = P_j / w_a, by a 400k-point midpoint
    rule over e (independent of the interval overlaps): equal to 1e-4, summing to 1, each <= 1."""
    theta = _theta(n_map, n=n_map)
    logits = _logits(m, m)
    masses = _e_bin_masses(logits, theta, m)  # (A, M)
    np.testing.assert_allclose(masses.sum(-1), 1.0, atol=1e-5)
    assert np.all(masses <= 1.0 + 1e-6)
    n_grid = 400_000
    e = (np.arange(n_grid) + 0.5) / n_grid * 2.0 - 1.0  # midpoints of [-1, 1]
    a = np.asarray(action_map.forward(theta, jnp.asarray(np.stack([e, e], -1), jnp.float32), FLOOR), np.float64)
    k = np.asarray(action_map.slopes(theta, FLOOR))[
        np.arange(2), np.asarray(action_map.segment_index(theta, e[:, None].repeat(2, 1)))
    ]
    p_a = np.asarray(jax.nn.softmax(logits[0], axis=-1), np.float64)  # (A, M)
    a_bin = np.clip(np.floor((a + 1.0) * m / 2.0).astype(int), 0, m - 1)  # (G, A)
    density = p_a[np.arange(2), a_bin] / (2.0 / m) * k  # (G, A): p(f(e)) k(e)
    e_bin = np.clip(np.floor((e + 1.0) * m / 2.0).astype(int), 0, m - 1)
    quad = np.stack([np.bincount(e_bin, weights=density[:, d], minlength=m) * (2.0 / n_grid) for d in range(2)])
    np.testing.assert_allclose(masses, quad, atol=1e-4)


def test_identity_map_gives_the_applied_bins_and_a_narrow_bin_the_log_slope_formula() -> None:
    """theta = 0: the e-bins are the a-bins. A map squeezing e-bin i into one a-bin A_j:
    log P_j + log k_i + log(w_e / w_a)."""
    m = 20
    logits = _logits(0, m)
    e = jnp.asarray([[-0.93, 0.41]], jnp.float32)
    transfer = inverse_target.transfer_matrix(jnp.zeros((2, m)), FLOOR, m)
    np.testing.assert_allclose(np.asarray(transfer), np.broadcast_to(np.eye(m), (2, m, m)), atol=1e-5)  # float32 knots
    got = inverse_target.inner_log_prob_from_applied(logits, e, transfer)
    np.testing.assert_allclose(float(got[0]), float(log_prob(logits, e)[0]), rtol=1e-5)
    # N = M = 20, one-hot-ish theta: every other segment flat, so small images
    theta = jnp.zeros((2, m)).at[:, ::2].set(4.0)
    transfer = inverse_target.transfer_matrix(theta, FLOOR, m)
    knots = np.asarray(action_map.forward(theta, jnp.broadcast_to(bin_edges(m)[:, None], (m + 1, 2)), FLOOR)).T
    k = np.asarray(action_map.slopes(theta, FLOOR))
    p = np.asarray(jax.nn.log_softmax(logits[0], axis=-1))
    edges = np.asarray(bin_edges(m))
    checked = 0
    for i in range(m):
        j = np.searchsorted(edges, knots[0, i], side="right") - 1
        if knots[0, i + 1] <= edges[j + 1] and k[0, i] < 1.0:  # the image lies inside one a-bin
            e_i = jnp.asarray([[edges[i] + 1.0 / m, 0.0]], jnp.float32)
            got = inverse_target.inner_log_prob_from_applied(logits[:, :1], e_i[:, :1], transfer[:1])
            np.testing.assert_allclose(float(got[0]), p[0, j] + np.log(k[0, i]), atol=1e-4)  # w_e = w_a
            checked += 1
    assert checked >= 5


def _config(**keys):
    from mnse_jax.config import TrainConfig

    return TrainConfig.from_preset(
        "smoke", env="pointmass", actuator="saturation", eap=0.4, algo="mnse", hidden=(16,),
        **{"mnse.inverse_hidden": (16,), **keys},
    )  # fmt: skip


def _batch(theta: jax.Array, n: int = 48, seed: int = 1):
    """A batch whose applied actions are the stored e through `theta` (so s'(f_theta(e_t)) is s'_t itself)."""
    from mnse_jax.core.types import Transition

    rng = np.random.default_rng(seed)
    e = jnp.asarray(rng.uniform(-0.95, 0.95, size=(n, 2)), jnp.float32)
    return Transition(
        obs=jnp.asarray(rng.normal(size=(n, 3)), jnp.float32),
        action=action_map.forward(theta, e, FLOOR),
        reward=jnp.zeros(n),
        discount=jnp.ones(n),
        next_obs=jnp.asarray(rng.normal(size=(n, 3)), jnp.float32),
        extras={"e": e},
    )


@pytest.mark.parametrize("target", ["stored", "applied"])
def test_agent_fits_p_inv_on_the_target_and_uses_it_in_the_gap_and_theta_step(target: str) -> None:
    """inv_nll is the NLL of the stored e (stored) or of the applied action's bins (applied) before the step; gap_term
    and theta's gap term are the converted log p_inv of the stored e under the map the step started from; the lag
    diagnostic is that p_inv's NLL of the stored e and of f_theta^{-1}(a_t) under a map that moved since."""
    from mnse_jax.agents.mnse.agent import make_agent
    from mnse_jax.agents.mnse.inverse_dynamics import InverseDynamics

    config = _config(**{"mnse.inverse_target": target})
    agent = make_agent(config, 3, 2)
    theta_then = _theta(5, size=0.5)
    state = agent.init(jax.random.PRNGKey(0))
    state = state.replace(theta=theta_then)
    batch = _batch(theta_then)
    new, metrics = jax.jit(agent.update)(state, batch, jax.random.PRNGKey(3))
    net = InverseDynamics(2, 20, (16,))
    before = net.apply(state.inverse, batch.obs, batch.next_obs)
    fit_on = batch.action if target == "applied" else batch.extras["e"]
    np.testing.assert_allclose(float(metrics["inv_nll"]), float(nll_loss(before, fit_on)), rtol=1e-5)
    after = net.apply(new.inverse, batch.obs, batch.next_obs)
    pinv = inverse_target.make_log_pinv(target, theta_then, FLOOR, 20)
    gap = float(jnp.mean(pinv(after, batch.extras["e"])))
    np.testing.assert_allclose(float(metrics["gap_term"]), gap, rtol=1e-5)
    np.testing.assert_allclose(float(metrics["theta_gap"]), gap, rtol=1e-5)  # f_theta(e_t) = a_t: s' is s'_t
    assert abs(float(metrics["inv_lag"])) < 1e-4  # the stored e are the current map's
    # A map that moved: the same data's current-map e differ from the stored ones.
    moved = _theta(6, size=0.8)
    _, metrics = jax.jit(agent.update)(state.replace(theta=moved), batch, jax.random.PRNGKey(3))
    pinv = inverse_target.make_log_pinv(target, moved, FLOOR, 20)
    current = -float(jnp.mean(pinv(after, action_map.inverse(moved, batch.action, FLOOR))))
    stored = -float(jnp.mean(pinv(after, batch.extras["e"])))
    np.testing.assert_allclose(float(metrics["inv_nll_current_e"]), current, rtol=1e-5)
    np.testing.assert_allclose(float(metrics["inv_nll_stored_e"]), stored, rtol=1e-5)
    np.testing.assert_allclose(float(metrics["inv_lag"]), current - stored, rtol=1e-4, atol=1e-5)
    assert abs(current - stored) > 1e-3


def test_inverse_target_key_is_validated() -> None:
    from mnse_jax.config import ConfigError

    message = "mnse.inverse_target='recent' is not allowed; allowed: stored, applied"
    with pytest.raises(ConfigError, match=re.escape(message)):
        _config(**{"mnse.inverse_target": "recent"})
    assert _config().mnse.inverse_target == "stored"
