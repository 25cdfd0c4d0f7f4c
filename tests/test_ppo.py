"""PPO: clipped surrogate and loss against hand computations, GAE against a plain Python loop, the rollout's
termination/truncation bootstrapping, learning on pointmass, the CLI end to end and resume equality."""

from __future__ import annotations

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import norm as scipy_norm

from mnse_jax.agents.ppo.agent import OBS_CLIP, make_agent
from mnse_jax.agents.ppo.losses import clipped_surrogate, gae, make_ppo_loss, value_error
from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.core.types import OnPolicyAgent, Transition
from mnse_jax.runner.loop import run
from mnse_jax.runner.metrics import read_metrics
from mnse_jax.training import make_trainer

PPO_KEYS = ("policy_loss", "value_loss", "approx_kl", "clip_fraction", "entropy", "redundant_fraction")


def maybe_jit(fn, jit: bool):
    return jax.jit(fn) if jit else fn


def ppo(**kw) -> TrainConfig:
    return TrainConfig.from_preset("smoke", **{"algo": "ppo", "env": "pointmass", **kw})


# --- clipping, value error and the loss against hand computations


@pytest.mark.parametrize("jit", [False, True])
def test_clipped_surrogate_hand_computed_values_and_gradient(jit):
    ratio = jnp.array([0.5, 1.0, 1.5, 1.5, 0.7, 1.1])
    adv = jnp.array([1.0, -2.0, 1.0, -1.0, -1.0, 3.0])
    # min(r A, clip(r, 0.8, 1.2) A) by hand, per sample
    expected = [0.5, -2.0, 1.2, -1.5, -0.8, 3.3]
    np.testing.assert_allclose(maybe_jit(lambda r, a: clipped_surrogate(r, a, 0.2), jit)(ratio, adv), expected)
    # d/dr: A where the unclipped term is the minimum, 0 where the clipped (constant) term is
    grad = jax.grad(lambda r: jnp.sum(clipped_surrogate(r, adv, 0.2)))(ratio)
    np.testing.assert_allclose(grad, [1.0, -2.0, 0.0, -1.0, 0.0, 3.0])


@pytest.mark.parametrize("jit", [False, True])
def test_value_error_plain_and_clipped(jit):
    value, old, target = jnp.array([2.0, 0.0, 1.0]), jnp.array([1.0, 1.0, 1.0]), jnp.array([3.0, 0.0, 0.0])
    np.testing.assert_allclose(maybe_jit(lambda *a: value_error(*a, None), jit)(value, old, target), [1.0, 0.0, 1.0])
    # clip 0.5: clipped values 1.5, 0.5, 1.0 -> squared errors 2.25, 0.25, 1.0; the max with the plain one
    clipped = maybe_jit(lambda *a: value_error(*a, 0.5), jit)(value, old, target)
    np.testing.assert_allclose(clipped, [2.25, 0.25, 1.0])


@pytest.mark.parametrize("jit", [False, True])
def test_ppo_loss_matches_numpy(jit):
    """The whole loss on a tiny batch, recomputed with numpy and scipy's normal log-density."""
    rng = np.random.default_rng(0)
    B, D, A = 6, 3, 2
    obs = rng.normal(size=(B, D)).astype(np.float32)
    params = {
        "policy": {"w": rng.normal(size=(D, A)).astype(np.float32), "log_std": np.array([-0.3, 0.2], np.float32)},
        "value": {"v": rng.normal(size=(D,)).astype(np.float32)},
    }
    u = rng.normal(size=(B, A)).astype(np.float32)
    loc, std = obs @ params["policy"]["w"], np.exp(params["policy"]["log_std"])
    log_prob = scipy_norm.logpdf(u, loc, std).sum(-1)
    old_log_prob = (log_prob + rng.normal(0.0, 0.2, size=(B,))).astype(np.float32)  # ratios near 1
    adv = rng.normal(size=(B,)).astype(np.float32)
    old_value, ret = rng.normal(size=(B,)).astype(np.float32), rng.normal(size=(B,)).astype(np.float32)
    batch = Transition(
        obs=obs,
        action=np.clip(u, -1, 1),
        reward=np.zeros(B, np.float32),
        discount=np.ones(B, np.float32),
        next_obs=obs,
        extras={"u": u, "log_prob": old_log_prob, "advantage": adv, "value": old_value, "return": ret},
    )
    policy_apply = lambda p, o: (o @ p["w"], jnp.broadcast_to(p["log_std"], (o.shape[0], A)))
    value_apply = lambda p, o: o @ p["v"]
    clip, value_clip, ent_coef, vf_coef = 0.2, 0.3, 0.01, 0.5
    loss = make_ppo_loss(
        policy_apply,
        value_apply,
        clip=clip,
        value_clip=value_clip,
        entropy_coef=ent_coef,
        value_coef=vf_coef,
        normalize_advantage=True,
    )
    total, m = maybe_jit(loss, jit)(params, batch)

    ratio = np.exp(log_prob - old_log_prob)
    a = (adv - adv.mean()) / (adv.std() + 1e-8)
    surrogate = np.minimum(ratio * a, np.clip(ratio, 1 - clip, 1 + clip) * a)
    v = obs @ params["value"]["v"]
    v_clipped = old_value + np.clip(v - old_value, -value_clip, value_clip)
    value_loss = np.mean(np.maximum((v - ret) ** 2, (v_clipped - ret) ** 2))
    entropy = scipy_norm.entropy(0.0, std).sum()
    expected = -surrogate.mean() + vf_coef * value_loss - ent_coef * entropy
    np.testing.assert_allclose(total, expected, rtol=1e-5)
    np.testing.assert_allclose(m["value_loss"], value_loss, rtol=1e-5)
    np.testing.assert_allclose(m["entropy"], entropy, rtol=1e-5)
    np.testing.assert_allclose(m["approx_kl"], np.mean(ratio - 1 - np.log(ratio)), rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(m["clip_fraction"], np.mean(np.abs(ratio - 1) > clip))
    assert 0 < float(m["clip_fraction"]) < 1  # the batch exercises both branches


# --- GAE


def gae_reference(r, v, nv, disc, done, gamma, lam):
    """A_t = sum_l (gamma lam)^l delta_{t+l}, summed up to and including the step that ends the episode."""
    T, E = r.shape
    adv = np.zeros((T, E))
    for e in range(E):
        for t in range(T):
            weight = 1.0
            for k in range(t, T):
                delta = r[k, e] + gamma * disc[k, e] * nv[k, e] - v[k, e]
                adv[t, e] += weight * delta
                if done[k, e]:
                    break
                weight *= gamma * lam
    return adv


@pytest.mark.parametrize("jit", [False, True])
def test_gae_hand_computed_termination_vs_truncation(jit):
    """T = 3, gamma 0.5, lambda 1; step 1 ends the episode by termination or by the time limit."""
    r, v, nv = jnp.array([1.0, 2.0, 3.0]), jnp.full(3, 0.5), jnp.array([10.0, 20.0, 30.0])
    done = jnp.array([0.0, 1.0, 0.0])
    fn = maybe_jit(lambda disc: gae(r, v, nv, disc, done, gamma=0.5, lam=1.0), jit)
    # termination: A_2 = 3 + 15 - 0.5; A_1 = 2 - 0.5 (no bootstrap); A_0 = 1 + 5 - 0.5 + 0.5 * A_1
    adv, ret = fn(jnp.array([1.0, 0.0, 1.0]))
    np.testing.assert_allclose(adv, [6.25, 1.5, 17.5])
    np.testing.assert_allclose(ret, np.asarray(adv) + 0.5)
    # truncation: A_1 bootstraps from V(final obs) = 20: 2 + 10 - 0.5
    adv, _ = fn(jnp.array([1.0, 1.0, 1.0]))
    np.testing.assert_allclose(adv, [11.25, 11.5, 17.5])


@pytest.mark.parametrize("jit", [False, True])
def test_gae_matches_python_loop(jit):
    rng = np.random.default_rng(1)
    T, E = 9, 4
    r, v, nv = (rng.normal(size=(T, E)).astype(np.float32) for _ in range(3))
    done = (rng.random((T, E)) < 0.3).astype(np.float32)
    truncated = done * (rng.random((T, E)) < 0.5)
    disc = 1.0 - done * (1.0 - truncated)
    assert 0 < truncated.sum() < done.sum()  # both kinds of episode end occur
    adv, ret = maybe_jit(lambda *a: gae(*a, gamma=0.9, lam=0.8), jit)(r, v, nv, disc, done)
    expected = gae_reference(r, v, nv, disc, done, 0.9, 0.8)
    np.testing.assert_allclose(adv, expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, expected + v, rtol=1e-5, atol=1e-5)


# --- the agent: what the on-policy trainer reads from it, and the networks' observation clip


def value_mlp_numpy(params: dict, obs: np.ndarray) -> np.ndarray:
    """PPO's value network (tanh hidden layers, linear output) in float64 numpy."""
    layers = params["params"]["OrthoMLP_0"]
    x = obs.astype(np.float64)
    for i in range(len(layers)):
        dense = layers[f"Dense_{i}"]
        x = x @ np.asarray(dense["kernel"], np.float64) + np.asarray(dense["bias"], np.float64)
        x = np.tanh(x) if i < len(layers) - 1 else x
    return x[..., 0]


def test_ppo_agent_carries_its_schedule_value_head_and_gae():
    """The `OnPolicyAgent` fields come from the `ppo.*` section; its value head and advantages match numpy."""
    section = {"ppo.unroll_length": 6, "ppo.minibatches": 3, "ppo.epochs": 5, "ppo.gae_lambda": 0.7}
    config = ppo(
        num_envs=4, hidden=(8, 8), activation="tanh", normalize_obs=False, **section, **{"ppo.normalize_reward": False}
    )
    agent = make_agent(config, 3, 2)
    assert isinstance(agent, OnPolicyAgent)
    assert (agent.unroll_length, agent.epochs, agent.minibatches, agent.normalize_reward) == (6, 5, 3, False)
    assert config.steps_per_chunk % agent.unroll_length == 0
    rng = np.random.default_rng(2)
    T, E = 6, 4
    r, v, nv = (rng.normal(size=(T, E)).astype(np.float32) for _ in range(3))
    done = (rng.random((T, E)) < 0.3).astype(np.float32)
    disc = 1.0 - done * (rng.random((T, E)) < 0.5)
    rollout = Transition(obs=None, action=None, reward=r, discount=disc, next_obs=None, extras={"done": done})
    adv, ret = agent.advantages(rollout, v, nv)
    expected = gae_reference(r, v, nv, disc, done, config.gamma, 0.7)
    np.testing.assert_allclose(adv, expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, expected + v, rtol=1e-5, atol=1e-5)
    state = agent.init(jax.random.PRNGKey(0))
    obs = rng.normal(size=(5, 3)).astype(np.float32)
    np.testing.assert_allclose(agent.value(state, obs), value_mlp_numpy(state.params["value"], obs), rtol=1e-5)


@pytest.mark.parametrize("normalize_obs", [True, False])
def test_networks_clip_the_normalized_observation(normalize_obs):
    """With `normalize_obs`, both networks see the observation clipped to +-OBS_CLIP (VecNormalize's clip_obs), so
    the trainer, the evaluation and a loaded policy all clip; raw observations are never clipped."""
    agent = make_agent(ppo(hidden=(8, 8), activation="tanh", normalize_obs=normalize_obs), 3, 2)
    state = agent.init(jax.random.PRNGKey(0))
    obs = np.array([[25.0, -0.5, -40.0], [3.0, 11.0, 0.2]], np.float32)
    clipped = np.clip(obs, -OBS_CLIP, OBS_CLIP)
    value, value_clipped = agent.value(state, obs), agent.value(state, clipped)
    np.testing.assert_allclose(value_clipped, value_mlp_numpy(state.params["value"], clipped), rtol=1e-5)
    key = jax.random.PRNGKey(1)
    u, u_clipped = agent.act(state, obs, key)[1]["u"], agent.act(state, clipped, key)[1]["u"]
    if normalize_obs:
        np.testing.assert_array_equal(value, value_clipped)
        np.testing.assert_array_equal(u, u_clipped)
        np.testing.assert_array_equal(agent.mode(state, obs), agent.mode(state, clipped))
    else:
        np.testing.assert_allclose(value, value_mlp_numpy(state.params["value"], obs), rtol=1e-5)
        assert not np.allclose(value, value_clipped) and not np.allclose(u, u_clipped)


# --- the rollout inside the trainer


def test_rollout_bootstraps_truncation_from_final_obs():
    """Time limit 5: the truncated step keeps discount 1 and bootstraps from V(pre-reset obs), not the reset obs."""
    config = ppo(
        episode_length=5,
        num_envs=4,
        **{"ppo.unroll_length": 12},
        normalize_obs=False,
        **{"ppo.normalize_reward": False},
    )
    trainer = make_trainer(config)
    _, data = jax.jit(trainer.rollout)(jax.jit(trainer.init)(jax.random.PRNGKey(0)))
    data = jax.tree.map(np.asarray, data)
    ex = data.extras
    ends = (np.arange(12) % 5 == 4)[:, None] & np.ones((1, 4), bool)  # pointmass cannot leave the arena in 5 steps
    np.testing.assert_array_equal(ex["done"] > 0, ends)
    np.testing.assert_array_equal(data.discount, 1.0)
    continuing = ~ends[:-1]
    np.testing.assert_allclose(data.next_obs[:-1][continuing], data.obs[1:][continuing], atol=1e-6)
    assert not np.any(np.all(np.isclose(data.next_obs[:-1][~continuing], data.obs[1:][~continuing]), axis=-1))
    np.testing.assert_allclose(ex["next_value"][:-1][continuing], ex["value"][1:][continuing], atol=1e-5)
    expected = gae_reference(
        data.reward, ex["value"], ex["next_value"], data.discount, ex["done"], config.gamma, config.ppo.gae_lambda
    )
    np.testing.assert_allclose(ex["advantage"], expected, rtol=1e-4, atol=1e-5)
    np.testing.assert_array_equal(data.action, np.clip(ex["u"], -1, 1))


def test_rollout_termination_does_not_bootstrap():
    """onestep terminates every step: the advantage is r - V(s)."""
    config = ppo(
        env="onestep",
        num_envs=4,
        **{"ppo.unroll_length": 3},
        **{"ppo.minibatches": 4},
        episode_length=10,
        **{"ppo.normalize_reward": False},
    )
    trainer = make_trainer(config)
    _, data = jax.jit(trainer.rollout)(jax.jit(trainer.init)(jax.random.PRNGKey(0)))
    np.testing.assert_array_equal(data.discount, 0.0)
    np.testing.assert_array_equal(data.extras["done"], 1.0)
    np.testing.assert_allclose(data.extras["advantage"], data.reward - data.extras["value"], atol=1e-6)


# --- learning, metrics, CLI, resume


@pytest.mark.slow
def test_ppo_learns_pointmass_past_threshold():
    """Random actions return ~27 and a PD controller ~93 (mnse_jax/envs/pointmass.py); 70 means learned."""
    config = ppo(
        num_envs=16,
        **{"ppo.unroll_length": 64},
        **{"ppo.epochs": 8},
        **{"ppo.lr": 1e-3},
        **{"ppo.log_std_init": -0.5},
        hidden=(64, 64),
        activation="tanh",
        total_steps=20_000,
        log_every=4096,
    )
    _, m = jax.jit(make_trainer(config).train)(jax.random.PRNGKey(0))
    m = jax.tree.map(np.asarray, m)
    returns = m["eval/episode_return"]
    assert returns[0] < 60 and returns[-1] > 70, returns
    for key in (*PPO_KEYS, "train/episode_return", "eval/next_state_entropy", "env_steps", "updates"):
        assert key in m and m[key].shape == (config.num_chunks,), key
    np.testing.assert_array_equal(np.diff(m["env_steps"]), config.chunk_env_steps)
    assert m["env_steps"][-1] == config.total_env_steps
    per_chunk = config.steps_per_chunk // config.ppo.unroll_length * config.ppo.epochs * config.ppo.minibatches
    np.testing.assert_array_equal(m["updates"], per_chunk * np.arange(1, config.num_chunks + 1))


RUN = dict(
    num_envs=8,
    **{"ppo.unroll_length": 16},
    **{"ppo.minibatches": 4},
    **{"ppo.epochs": 2},
    hidden=(16, 16),
    total_steps=512,
    log_every=128,
    eval_every=256,
    checkpoint_every=256,
    eval_episodes=4,
    nse_samples=16,
    progress=False,
)


@pytest.mark.slow
def test_resume_equals_uninterrupted_run(tmp_path):
    config = ppo(seeds=2, **RUN)
    assert config.num_chunks == 4
    full = run(config, run_dir=tmp_path / "full")
    first = run(config, run_dir=tmp_path / "split", max_chunks=3)
    assert first.chunks_done == 3
    resumed = run(config.replace(resume=str(tmp_path / "split")))
    assert resumed.chunks_done == full.chunks_done == 4
    for a, b in zip(jax.tree.leaves(full.state), jax.tree.leaves(resumed.state), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    strip = lambda rs: [{k: v for k, v in r.items() if k not in ("env_steps_per_s", "time_s")} for r in rs]
    full_records = read_metrics(tmp_path / "full" / "metrics.jsonl")
    assert strip(full_records) == strip(read_metrics(tmp_path / "split" / "metrics.jsonl"))
    assert [r["env_steps"] for r in full_records] == [128, 256, 384, 512]
    assert not np.allclose(*np.asarray(full_records[-1]["policy_loss"]))  # the two seeds differ


@pytest.mark.slow
def test_cli_trains_ppo_end_to_end(tmp_path):
    out = tmp_path / "cli"
    args = [f"{k}={list(v) if isinstance(v, tuple) else v}".replace(" ", "") for k, v in RUN.items()]
    proc = subprocess.run(
        [sys.executable, "-m", "mnse_jax.train", "preset=smoke", "algo=ppo", *args, f"run_dir={out}", "seeds=2"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "final eval return" in proc.stdout
    records = read_metrics(out / "metrics.jsonl")
    assert [r["env_steps"] for r in records] == [128, 256, 384, 512]
    for key in (*PPO_KEYS, "eval/episode_return"):
        assert len(records[-1][key]) == 2, key
    assert "algo: ppo" in (out / "config.yaml").read_text()


# --- configuration


def test_schedule_is_whole_rollouts_without_prefill():
    config = ppo(num_envs=16, **{"ppo.unroll_length": 64}, log_every=3000, learning_starts=5000)
    assert config.prefill_steps == 0
    assert config.steps_per_chunk == 192 and config.chunk_env_steps == 3072  # ceil(3000 / 1024) rollouts
    paper = TrainConfig.from_preset("ppo_paper")
    assert paper.algo == "ppo" and paper.num_envs * paper.ppo.unroll_length // paper.ppo.minibatches == 64
    mjx = TrainConfig.from_preset("ppo_mjx")
    assert mjx.num_envs >= 1024 and mjx.steps_per_chunk % mjx.ppo.unroll_length == 0


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(**{"ppo.minibatches": 7}), "ppo.minibatches=7 does not divide"),
        (dict(**{"ppo.gae_lambda": 1.5}), "ppo.gae_lambda=1.5 is out of range"),
        (dict(**{"ppo.clip": 0.0}), "ppo.clip=0.0 is out of range"),
        (dict(**{"ppo.value_clip": -1.0}), "ppo.value_clip=-1.0 is out of range"),
        (dict(**{"ppo.epochs": 0}), "ppo.epochs=0 is out of range"),
    ],
)
def test_bad_ppo_values_are_one_line_errors(kw, message):
    with pytest.raises(ConfigError, match=message):
        ppo(num_envs=16, **{"ppo.unroll_length": 32}, **kw)


def test_ppo_preset_needs_algo_ppo():
    with pytest.raises(ConfigError, match="preset='ppo_paper' does not fit algo='sac'"):
        TrainConfig.from_preset("ppo_paper", algo="sac")
