"""SAC pieces against hand computations: tanh-Gaussian density, critic target, actor and temperature losses."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

from mnse_jax.agents.sac.losses import make_sac_losses
from mnse_jax.core import networks
from mnse_jax.core.types import Transition

GAMMA, SCALE, TARGET_ENTROPY = 0.9, 2.0, -1.5


def maybe_jit(fn, jit: bool):
    return jax.jit(fn, static_argnames=("action_fn",)) if jit else fn


def policy_apply(params, obs):
    """A linear 'network' so the hand computation is easy: loc = obs @ W, scale = exp(b)."""
    loc = obs @ params["w"]
    return loc, jnp.exp(params["b"]) * jnp.ones_like(loc)


def q_apply(params, obs, action):
    """Two closed-form critics: Q_i = c_i * sum(obs) + d_i * sum(action**2)."""
    s, a = jnp.sum(obs, -1), jnp.sum(action**2, -1)
    return jnp.stack([params["c"][i] * s + params["d"][i] * a for i in range(2)])


def tanh_gauss_logp_np(loc, scale, u):
    loc, scale, u = (np.asarray(x, np.float64) for x in (loc, scale, u))
    z = (u - loc) / scale
    return np.sum(-0.5 * z**2 - np.log(scale) - 0.5 * np.log(2 * np.pi) - np.log(1 - np.tanh(u) ** 2), -1)


@pytest.fixture
def setup():
    rng = np.random.default_rng(0)
    policy = {
        "w": jnp.asarray(rng.normal(size=(3, 2)), jnp.float32),
        "b": jnp.asarray([-0.5, 0.2], jnp.float32),
    }
    q = {"c": jnp.asarray([0.5, 0.7]), "d": jnp.asarray([-1.0, -0.3])}
    q_target = {"c": jnp.asarray([0.4, 0.9]), "d": jnp.asarray([-0.8, -0.6])}
    batch = Transition(
        obs=jnp.asarray(rng.normal(size=(4, 3)), jnp.float32),
        action=jnp.asarray(rng.uniform(-1, 1, size=(4, 2)), jnp.float32),
        reward=jnp.asarray([1.0, -0.5, 0.0, 2.0]),
        discount=jnp.asarray([1.0, 0.0, 1.0, 1.0]),
        next_obs=jnp.asarray(rng.normal(size=(4, 3)), jnp.float32),
        extras={},
    )
    losses = make_sac_losses(policy_apply, q_apply, gamma=GAMMA, reward_scale=SCALE, target_entropy=TARGET_ENTROPY)
    return policy, q, q_target, batch, losses


def test_tanh_gaussian_density_integrates_to_one_and_matches_change_of_variables():
    loc, scale = jnp.asarray([0.3]), jnp.asarray([0.8])
    # Density of a = tanh(u) over a in (-1, 1), integrated after the substitution a = tanh(u), da = tanh'(u) du.
    density = lambda u: float(jnp.exp(networks.log_prob(loc, scale, jnp.asarray([u])))) * (1 - np.tanh(u) ** 2)
    total, _ = integrate.quad(density, -12, 12, limit=200)
    assert total == pytest.approx(1.0, abs=1e-5)
    u = jnp.asarray([[0.1, -2.0], [3.0, 0.5]])
    loc2, scale2 = jnp.asarray([[0.0, 0.5]]), jnp.asarray([[1.0, 0.3]])
    np.testing.assert_allclose(
        networks.log_prob(loc2, scale2, u),
        tanh_gauss_logp_np(np.asarray(loc2), np.asarray(scale2), np.asarray(u)),
        rtol=1e-5,
    )


@pytest.mark.parametrize("jit", [False, True])
def test_critic_loss_matches_hand_computation(setup, jit):
    policy, q, q_target, batch, losses = setup
    key, alpha = jax.random.PRNGKey(3), 0.2
    loss, aux = maybe_jit(losses.critic, jit)(q, policy, q_target, alpha, batch, key, action_fn=lambda e: e)
    # Hand computation with numpy, same noise draw.
    loc, scale = (np.asarray(x) for x in policy_apply(policy, batch.next_obs))
    u = loc + scale * np.asarray(jax.random.normal(key, loc.shape))
    a_next, logp_next = np.tanh(u), tanh_gauss_logp_np(loc, scale, u)
    s_next, a2 = np.asarray(batch.next_obs).sum(-1), (a_next**2).sum(-1)
    q_next = np.minimum(*(np.asarray(q_target["c"])[i] * s_next + np.asarray(q_target["d"])[i] * a2 for i in range(2)))
    y = SCALE * np.asarray(batch.reward) + GAMMA * np.asarray(batch.discount) * (q_next - alpha * logp_next)
    s, a = np.asarray(batch.obs).sum(-1), (np.asarray(batch.action) ** 2).sum(-1)
    q_now = [np.asarray(q["c"])[i] * s + np.asarray(q["d"])[i] * a for i in range(2)]
    expected = 0.5 * sum(np.mean((qi - y) ** 2) for qi in q_now)
    assert float(loss) == pytest.approx(expected, rel=1e-5)
    assert float(aux["target_mean"]) == pytest.approx(y.mean(), rel=1e-5)


def test_critic_target_terminal_vs_truncated(setup):
    """discount=0 (termination) drops the bootstrap; discount=1 (time-limit truncation) keeps it."""
    policy, _, q_target, batch, losses = setup
    key = jax.random.PRNGKey(0)
    terminal = batch.replace(discount=jnp.zeros(4))
    truncated = batch.replace(discount=jnp.ones(4))
    zero_q = {"c": jnp.zeros(2), "d": jnp.zeros(2)}
    _, aux_term = losses.critic(zero_q, policy, q_target, 0.2, terminal, key, lambda e: e)
    _, aux_trunc = losses.critic(zero_q, policy, q_target, 0.2, truncated, key, lambda e: e)
    assert float(aux_term["target_mean"]) == pytest.approx(SCALE * float(jnp.mean(batch.reward)), rel=1e-6)
    assert abs(float(aux_trunc["target_mean"]) - float(aux_term["target_mean"])) > 1e-3


@pytest.mark.parametrize("jit", [False, True])
def test_actor_loss_matches_hand_computation(setup, jit):
    policy, q, _, batch, losses = setup
    key, alpha = jax.random.PRNGKey(5), 0.3
    loss, aux = maybe_jit(losses.actor, jit)(policy, q, alpha, batch.obs, key, action_fn=lambda e: 0.5 * e)
    loc, scale = (np.asarray(x) for x in policy_apply(policy, batch.obs))
    u = loc + scale * np.asarray(jax.random.normal(key, loc.shape))
    logp = tanh_gauss_logp_np(loc, scale, u)
    s, a2 = np.asarray(batch.obs).sum(-1), ((0.5 * np.tanh(u)) ** 2).sum(-1)
    q_min = np.minimum(*(np.asarray(q["c"])[i] * s + np.asarray(q["d"])[i] * a2 for i in range(2)))
    assert float(loss) == pytest.approx(np.mean(alpha * logp - q_min), rel=1e-5)
    np.testing.assert_allclose(aux["log_prob"], logp, rtol=1e-5)


def test_alpha_loss_value_and_direction(setup):
    *_, losses = setup
    log_prob = jnp.asarray([0.5, 1.5])  # entropy -1.0 < target -1.5? no: -1.0 > -1.5, so alpha should shrink
    loss, _ = losses.alpha(jnp.log(0.5), log_prob)
    assert float(loss) == pytest.approx(-0.5 * (1.0 + TARGET_ENTROPY))
    grad = jax.grad(lambda la: losses.alpha(la, log_prob)[0])(jnp.log(0.5))
    assert float(grad) > 0  # gradient descent lowers log_alpha when entropy exceeds its target
    grad_low = jax.grad(lambda la: losses.alpha(la, jnp.asarray([3.0, 3.0]))[0])(jnp.log(0.5))
    assert float(grad_low) < 0  # entropy -3 below target -1.5: alpha grows


def test_twin_q_are_independent_networks():
    net = networks.TwinQ(hidden=(8,))
    params = net.init(jax.random.PRNGKey(0), jnp.zeros((1, 3)), jnp.zeros((1, 2)))
    out = net.apply(params, jnp.ones((5, 3)), jnp.ones((5, 2)))
    assert out.shape == (2, 5)
    assert not np.allclose(out[0], out[1])
    kernel = jax.tree.leaves(params)[0]
    assert kernel.shape[0] == 2  # stacked critic parameters: one batched kernel per layer
