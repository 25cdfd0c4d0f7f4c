"""An on-policy algorithm that is not PPO, added as one folder (tests/toy_onpolicy/) plus one registry line: the
on-policy trainer, the schedule, the memory estimate and the loaded policy take everything from its registry line and
its `OnPolicyAgent`, and it trains one chunk on pointmass."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import toy_onpolicy.agent as toy

from mnse_jax.agents import registry
from mnse_jax.agents.ppo.config import PPOConfig
from mnse_jax.agents.ppo.losses import gae
from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.core import normalization
from mnse_jax.core.types import Agent, OnPolicyAgent
from mnse_jax.runner.memory import ENV_STATE_FLOATS, FLOAT, estimate_bytes
from mnse_jax.training import make_trainer
from mnse_jax.training.on_policy import OnPolicyTrainer

TOY = registry.Algorithm("toy_onpolicy", "on_policy", unroll=toy.unroll_length, package="toy_onpolicy")
"""The toy's one registry line."""


@pytest.fixture
def toy_algo():
    with registry.registered(TOY) as algorithm:
        yield algorithm


def toy_config(**kw) -> TrainConfig:
    base = dict(algo="toy_onpolicy", env="pointmass", num_envs=4, hidden=(16, 16), log_every=64, total_steps=128)
    return TrainConfig.from_preset("smoke", **{**base, **kw})


def test_schedule_and_memory_estimate_read_the_toys_rollout_length(toy_algo):
    config = toy_config()
    assert config.on_policy and config.prefill_steps == 0
    # whole rollouts of 8 steps: 8 * ceil(64 / (4 * 8)); PPO's default unroll (32) would give 32
    assert config.steps_per_chunk == 16 and config.steps_per_chunk != PPOConfig().unroll_length
    obs, act = 4, 2
    per_run = 4 * toy.UNROLL * (obs + act + 6) + 4 * obs * ENV_STATE_FLOATS  # rollout rows, env states
    assert estimate_bytes(config, obs, act) == config.num_runs * per_run * FLOAT


def test_toy_trains_one_chunk_through_the_normal_trainer(toy_algo):
    config = toy_config()
    trainer = make_trainer(config)
    assert isinstance(trainer, OnPolicyTrainer) and isinstance(trainer.agent, OnPolicyAgent)
    start = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    state, m = jax.jit(trainer.train_chunk)(trainer.prefill(start))
    m = jax.tree.map(np.asarray, m)
    for key in ("policy_loss", "value_loss", "loss"):
        assert m[key].shape == () and np.isfinite(m[key]), key
    assert int(m["env_steps"]) == config.chunk_env_steps == 64
    assert int(m["updates"]) == config.steps_per_chunk // toy.UNROLL  # one epoch of one minibatch per rollout
    for part in ("loc", "log_std", "value"):  # every part of the agent learned
        before, after = start.agent.params[part], state.agent.params[part]
        changed = [
            not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(before), jax.tree.leaves(after), strict=True)
        ]
        assert all(changed), part
    assert np.all(np.isfinite(np.asarray(trainer.evaluate(state)["eval/episode_return"])))


def test_rollout_carries_the_toys_advantages_not_gae(toy_algo):
    """The trainer stores `agent.advantages` of the rollout: TD(0), recomputed here in numpy, which GAE is not."""
    config = toy_config(normalize_obs=False)
    trainer = make_trainer(config)
    _, data = jax.jit(trainer.rollout)(jax.jit(trainer.init)(jax.random.PRNGKey(1)))
    data = jax.tree.map(lambda x: np.asarray(x, np.float64), data)
    ex = data.extras
    assert ex["advantage"].shape == (toy.UNROLL, config.num_envs)
    expected = data.reward + config.gamma * data.discount * ex["next_value"] - ex["value"]
    np.testing.assert_allclose(ex["advantage"], expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(ex["return"], expected + ex["value"], rtol=1e-5, atol=1e-6)
    gae_095, _ = gae(
        data.reward, ex["value"], ex["next_value"], data.discount, ex["done"], gamma=config.gamma, lam=0.95
    )
    assert not np.allclose(ex["advantage"], gae_095, atol=1e-3)


def test_loaded_policy_of_a_toy_run_is_the_agents_mode(toy_algo, tmp_path):
    """The host loop (memory check, checkpoints, export) and `load_policy` know the toy only through the registry."""
    from mnse_jax.policy.files import load_policy
    from mnse_jax.runner.loop import run

    config = toy_config(checkpoint_every=64, eval_every=64, eval_episodes=2, nse_samples=8, progress=False)
    result = run(config, run_dir=tmp_path / "toy")
    policy = load_policy(tmp_path / "toy")
    obs = np.random.default_rng(0).normal(size=(5, policy.obs_size)).astype(np.float32)
    agent = make_trainer(config).agent
    first = lambda tree: jax.tree.map(lambda x: x[0], tree)  # the state of run 0
    normed = normalization.normalize(first(result.state.obs_stats), jnp.asarray(obs))
    state = first(result.state.agent)
    np.testing.assert_allclose(policy(obs), agent.mode(state, normed), rtol=1e-5, atol=1e-6)


def test_the_registry_line_is_checked(toy_algo):
    with pytest.raises(ValueError, match="'toy_onpolicy' is registered already"), registry.registered(TOY):
        pass
    with pytest.raises(ValueError, match="on_policy trainer needs unroll="):
        registry.Algorithm("toy2", "on_policy", package="toy_onpolicy")
    with pytest.raises(ValueError, match="algo='sac' is off-policy: it has no rollout length"):
        registry.get("sac").unroll_length(toy_config())
    assert "toy_onpolicy" in registry.ALGO_NAMES


def test_the_toy_is_gone_after_its_block():
    assert "toy_onpolicy" not in registry.ALGO_NAMES
    with pytest.raises(ConfigError, match=r"^algo='toy_onpolicy' is not allowed; allowed: sac, "):
        toy_config()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda a: Agent(**{f.name: getattr(a, f.name) for f in dataclasses.fields(Agent)}), "allowed: OnPolicyAgent"),
        (lambda a: dataclasses.replace(a, unroll_length=4), "agent.unroll_length=4 differs from its registry line"),
        (lambda a: dataclasses.replace(a, minibatches=3), "agent.minibatches=3 does not divide .* = 32"),
    ],
)
def test_the_trainer_refuses_an_agent_that_does_not_fit(toy_algo, monkeypatch, change, message):
    real = toy.make_agent
    monkeypatch.setattr(toy, "make_agent", lambda *args: change(real(*args)))
    with pytest.raises(ValueError, match=message):
        make_trainer(toy_config())
