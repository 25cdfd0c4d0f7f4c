"""TD3 against hand computations: target smoothing and its noise clip, clipped double-Q target, actor loss,
policy delay (actor and targets move only on every second update), exploration; and learning pointmass."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from trees import tree_equal

from mnse_jax.agents.td3.agent import exploration_action
from mnse_jax.agents.td3.agent import make_agent as make_td3
from mnse_jax.agents.td3.losses import make_td3_losses, smoothed_target_action
from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.core.types import Transition
from mnse_jax.training import make_trainer

GAMMA, SCALE, NOISE, CLIP = 0.9, 2.0, 0.2, 0.5


def maybe_jit(fn, jit: bool):
    return jax.jit(fn) if jit else fn


def policy_apply(params, obs):
    """A linear deterministic actor with a tanh: mu(s) = tanh(obs @ W)."""
    return jnp.tanh(obs @ params["w"])


def q_apply(params, obs, action):
    """Two closed-form critics: Q_i = c_i * sum(obs) + d_i * sum(action**2) + e_i * sum(action)."""
    s, a2, a1 = jnp.sum(obs, -1), jnp.sum(action**2, -1), jnp.sum(action, -1)
    return jnp.stack([params["c"][i] * s + params["d"][i] * a2 + params["e"][i] * a1 for i in range(2)])


def q_np(params, obs, action) -> list[np.ndarray]:
    p = {k: np.asarray(v, np.float64) for k, v in params.items()}
    s, a2, a1 = obs.sum(-1), (action**2).sum(-1), action.sum(-1)
    return [p["c"][i] * s + p["d"][i] * a2 + p["e"][i] * a1 for i in range(2)]


@pytest.fixture
def setup():
    rng = np.random.default_rng(0)
    policy = {"w": jnp.asarray(rng.normal(size=(3, 2)), jnp.float32)}
    q = {"c": jnp.asarray([0.5, 0.7]), "d": jnp.asarray([-1.0, -0.3]), "e": jnp.asarray([0.2, -0.4])}
    target_q = {"c": jnp.asarray([0.4, 0.9]), "d": jnp.asarray([-0.8, -0.6]), "e": jnp.asarray([0.1, 0.3])}
    batch = Transition(
        obs=jnp.asarray(rng.normal(size=(5, 3)), jnp.float32),
        action=jnp.asarray(rng.uniform(-1, 1, size=(5, 2)), jnp.float32),
        reward=jnp.asarray([1.0, -0.5, 0.0, 2.0, 0.3]),
        discount=jnp.asarray([1.0, 0.0, 1.0, 1.0, 1.0]),
        next_obs=jnp.asarray(rng.normal(size=(5, 3)), jnp.float32),
        extras={},
    )
    losses = make_td3_losses(
        policy_apply, q_apply, gamma=GAMMA, reward_scale=SCALE, target_noise=NOISE, target_noise_clip=CLIP
    )
    return policy, q, target_q, batch, losses


@pytest.mark.parametrize("jit", [False, True])
def test_target_smoothing_clips_noise_then_action(jit):
    """With a huge noise scale every perturbation sits at +-clip; the sum is then clipped to [-1, 1]."""
    key = jax.random.PRNGKey(1)
    action = jnp.asarray([[0.0, 0.9, -0.8, 0.3]] * 50)  # (50, 4)
    fn = maybe_jit(lambda a, k: smoothed_target_action(a, k, 10.0, 0.5), jit)
    out = np.asarray(fn(action, key))
    z = np.asarray(jax.random.normal(key, action.shape))
    expected = np.clip(np.asarray(action) + np.clip(10.0 * z, -0.5, 0.5), -1.0, 1.0)
    np.testing.assert_allclose(out, expected, atol=1e-6)
    perturbation = out[:, 0]  # action 0: the perturbation itself, +-0.5 unless |10 z| < 0.5
    assert np.mean(np.isclose(np.abs(perturbation), 0.5)) > 0.9
    assert out.max() <= 1.0 and out.min() >= -1.0 and np.any(out[:, 1] == 1.0)
    # A small noise scale is not clipped: the perturbation is exactly noise * z.
    small = np.asarray(smoothed_target_action(action, key, 0.01, 0.5))
    np.testing.assert_allclose(small[:, 0], 0.01 * z[:, 0], atol=1e-7)


@pytest.mark.parametrize("jit", [False, True])
def test_critic_loss_matches_hand_computation(setup, jit):
    policy, q, target_q, batch, losses = setup
    key = jax.random.PRNGKey(3)
    loss, aux = maybe_jit(losses.critic, jit)(q, policy, target_q, batch, key)
    nxt, obs = np.asarray(batch.next_obs, np.float64), np.asarray(batch.obs, np.float64)
    mu = np.tanh(nxt @ np.asarray(policy["w"], np.float64))
    eps = np.clip(NOISE * np.asarray(jax.random.normal(key, mu.shape)), -CLIP, CLIP)
    a_next = np.clip(mu + eps, -1.0, 1.0)
    q_next = np.minimum(*q_np(target_q, nxt, a_next))
    y = SCALE * np.asarray(batch.reward) + GAMMA * np.asarray(batch.discount) * q_next
    expected = 0.5 * sum(np.mean((qi - y) ** 2) for qi in q_np(q, obs, np.asarray(batch.action)))
    assert float(loss) == pytest.approx(expected, rel=1e-5)
    assert float(aux["target_mean"]) == pytest.approx(y.mean(), rel=1e-5)
    # A termination (discount 0) keeps only the scaled reward.
    _, aux_term = losses.critic(q, policy, target_q, batch.replace(discount=jnp.zeros(5)), key)
    assert float(aux_term["target_mean"]) == pytest.approx(SCALE * float(jnp.mean(batch.reward)), rel=1e-6)


@pytest.mark.parametrize("jit", [False, True])
def test_actor_loss_is_minus_first_critic(setup, jit):
    policy, q, _, batch, losses = setup
    loss, _ = maybe_jit(losses.actor, jit)(policy, q, batch.obs)
    obs = np.asarray(batch.obs, np.float64)
    mu = np.tanh(obs @ np.asarray(policy["w"], np.float64))
    assert float(loss) == pytest.approx(-np.mean(q_np(q, obs, mu)[0]), rel=1e-5)
    other = {k: v.at[1].set(v[1] + 5.0) for k, v in q.items()}  # the second critic plays no part
    assert float(losses.actor(policy, other, batch.obs)[0]) == pytest.approx(float(loss), rel=1e-6)


def tiny_td3(**kw):
    config = TrainConfig.from_preset("smoke", algo="td3", hidden=(8,), tau=0.1, **kw)
    return config, make_td3(config, obs_size=3, act_size=2)


@pytest.mark.parametrize("jit", [False, True])
def test_policy_delay_actor_and_targets_move_on_even_updates_only(setup, jit):
    *_, batch, _ = setup
    config, agent = tiny_td3()
    update = maybe_jit(agent.update, jit)
    states = [agent.init(jax.random.PRNGKey(0))]
    for k in range(4):
        states.append(update(states[-1], batch, jax.random.PRNGKey(10 + k))[0])
    for k in range(1, 5):  # update k (1-based) produced states[k]
        before, after = states[k - 1], states[k]
        assert int(after.steps) == k
        assert not tree_equal(before.q, after.q), k  # the critic moves every update
        moved = k % 2 == 0
        for name in ("policy", "policy_opt", "target_policy", "target_q"):
            assert tree_equal(getattr(before, name), getattr(after, name)) != moved, (k, name)
        if moved:  # Polyak targets against the new networks
            for tgt, src, new in (
                (before.target_q, after.q, after.target_q),
                (before.target_policy, after.policy, after.target_policy),
            ):
                for t, o, n in zip(*(jax.tree.leaves(x) for x in (tgt, src, new)), strict=True):
                    np.testing.assert_allclose(n, (1 - config.tau) * t + config.tau * o, rtol=1e-5, atol=1e-7)


def test_policy_delay_one_moves_actor_every_update(setup):
    *_, batch, _ = setup
    _, agent = tiny_td3(**{"td3.policy_delay": 1})
    s0 = agent.init(jax.random.PRNGKey(0))
    s1, metrics = agent.update(s0, batch, jax.random.PRNGKey(1))
    assert not tree_equal(s0.policy, s1.policy)
    assert set(metrics) >= {"critic_loss", "actor_loss", "q_mean"}


def test_exploration_noise_and_modes():
    key = jax.random.PRNGKey(0)
    base = jnp.zeros((20_000, 2)).at[:, 1].set(0.95)
    noisy = np.asarray(exploration_action(base, key, 0.1))
    assert np.std(noisy[:, 0]) == pytest.approx(0.1, rel=0.03)
    assert noisy.max() <= 1.0 and np.mean(noisy[:, 1] == 1.0) == pytest.approx(0.31, abs=0.03)  # P(z > 0.5)
    _, agent = tiny_td3()
    state = agent.init(key)
    obs = jax.random.normal(key, (7, 3))
    mode = agent.mode(state, obs)
    act, extras = agent.act(state, obs, jax.random.PRNGKey(1))
    assert mode.shape == act.shape == (7, 2) and extras == {}
    np.testing.assert_array_equal(agent.mode(state, obs), mode)  # deterministic
    assert 0 < float(jnp.max(jnp.abs(act - mode))) < 0.6
    rand, _ = agent.random_act(state, key, 5000)
    assert float(jnp.min(rand)) < -0.99 and float(jnp.max(rand)) > 0.99


def test_td3_paper_preset_and_validation():
    config = TrainConfig.from_preset("td3_paper")
    assert (config.algo, config.actor_lr, config.critic_lr, config.batch_size) == ("td3", 1e-3, 1e-3, 256)
    assert (config.buffer_size, config.learning_starts, config.hidden) == (1_000_000, 10_000, (400, 300))
    with pytest.raises(ConfigError, match="td3_paper"):
        TrainConfig.from_preset("td3_paper", algo="sac")
    with pytest.raises(ConfigError, match="paper"):
        TrainConfig.from_preset("paper", algo="td3")
    with pytest.raises(ConfigError, match="policy_delay"):
        TrainConfig.from_preset("fast", algo="td3", **{"td3.policy_delay": 0})
    with pytest.raises(ConfigError, match="target_noise"):
        TrainConfig.from_preset("fast", algo="td3", **{"td3.target_noise": -0.1})


@pytest.mark.slow
def test_td3_learns_pointmass_past_threshold():
    """Random actions return ~27 and a PD controller ~93 (mnse_jax/envs/pointmass.py); 70 means learned.

    The same 12k environment steps as SAC's test, with one update per step instead of 0.5: the actor moves on
    every second update only, so this gives TD3 as many actor steps as SAC gets (seeds 0-2 reach 79-82).
    """
    config = TrainConfig.from_preset("smoke", env="pointmass", algo="td3", updates_per_step=1.0)
    _, metrics = jax.jit(make_trainer(config).train)(jax.random.PRNGKey(0))
    returns = np.asarray(metrics["eval/episode_return"])
    assert returns[0] < 60, returns
    assert returns[-1] > 70, returns
