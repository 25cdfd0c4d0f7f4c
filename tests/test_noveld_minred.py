"""NovelD and MinRed against hand computations (bonus values, the reward each adds, MinRed's critic target),
the novelty of unseen vs trained states, the action model recovering a known conditional, the bonus sweep as
one vmapped program, and the CLI end to end for td3, noveld and minred."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from scipy import stats
from test_run import cli  # the same subprocess helper as the SAC / MNSE CLI tests

from mnse_jax.agents import bonus
from mnse_jax.agents.minred.agent import ActionModel
from mnse_jax.agents.minred.agent import make_agent as make_minred
from mnse_jax.agents.noveld.agent import OBS_CLIP
from mnse_jax.agents.noveld.agent import make_agent as make_noveld
from mnse_jax.agents.sac.agent import make_agent as make_sac
from mnse_jax.agents.sac.agent import make_sac_parts
from mnse_jax.agents.sac.losses import make_sac_losses
from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.core.networks import MLP
from mnse_jax.core.types import Transition
from mnse_jax.core.update import gradient_update

ROOT = Path(__file__).resolve().parents[1]


def maybe_jit(fn, jit: bool):
    return jax.jit(fn) if jit else fn


def random_batch(seed: int = 0, n: int = 16, obs_dim: int = 3, act_dim: int = 2) -> Transition:
    rng = np.random.default_rng(seed)
    return Transition(
        obs=jnp.asarray(rng.normal(size=(n, obs_dim)), jnp.float32),
        action=jnp.asarray(rng.uniform(-0.9, 0.9, size=(n, act_dim)), jnp.float32),
        reward=jnp.asarray(rng.normal(size=n), jnp.float32),
        discount=jnp.asarray(rng.uniform(size=n) > 0.2, jnp.float32),
        next_obs=jnp.asarray(rng.normal(size=(n, obs_dim)), jnp.float32),
        extras={"log_prob": jnp.asarray(rng.normal(size=n), jnp.float32)},
    )


def tiny(algo: str, **kw) -> TrainConfig:
    return TrainConfig.from_preset("smoke", algo=algo, **{"hidden": (8,), f"{algo}.hidden": (16,), **kw})


def tree_close(a, b, **kw) -> None:
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), **kw)


# --- NovelD


@pytest.mark.parametrize("jit", [False, True])
def test_noveld_bonus_matches_hand_computation(jit):
    """Linear predictor and target: n(s) = ||s (P - T)||, bonus max(n(s') - 0.5 n(s), 0)."""
    P = jnp.asarray([[1.0, 0.0], [0.0, 2.0]])
    T = jnp.asarray([[0.0, 0.0], [0.0, 1.0]])
    obs = jnp.asarray([[3.0, 4.0], [2.0, 0.0], [0.0, 0.0]])
    nxt = jnp.asarray([[1.0, 0.0], [0.0, 3.0], [0.0, 1.0]])

    def fn(obs, nxt):
        n = bonus.novelty(lambda p, x: x @ p, P, obs @ T, obs)
        n_next = bonus.novelty(lambda p, x: x @ p, P, nxt @ T, nxt)
        return n, n_next, bonus.noveld_bonus(n, n_next, 0.5)

    n, n_next, b = maybe_jit(fn, jit)(obs, nxt)
    # The rows of obs @ (P - T) are [3, 4], [2, 0] and [0, 0].
    np.testing.assert_allclose(n, [5.0, 2.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(n_next, [1.0, 3.0, 1.0], atol=1e-5)
    np.testing.assert_allclose(b, [0.0, 2.0, 1.0], atol=1e-5)  # max(1 - 2.5, 0), 3 - 1, 1 - 0


def test_running_mean_is_bias_corrected_ema():
    stats_ = bonus.running_mean_init()
    assert float(stats_.value) == 1.0  # nothing seen: dividing by it is the identity
    xs, rate = [2.0, 4.0, 3.0], 0.1
    for x in xs:
        stats_ = bonus.running_mean_update(stats_, jnp.asarray(x), rate)
    w = np.array([(1 - rate) ** 2, 1 - rate, 1.0]) * rate
    assert float(stats_.value) == pytest.approx(np.sum(w * xs) / np.sum(w), rel=1e-6)
    one = bonus.running_mean_update(bonus.running_mean_init(), jnp.asarray(7.0), rate)
    assert float(one.value) == pytest.approx(7.0, rel=1e-6)


@pytest.mark.parametrize("jit", [False, True])
def test_noveld_update_adds_normalized_bonus_to_sacs_reward(jit):
    """One NovelD update = SAC's update on r + coef * max(n' - alpha n, 0) / mean(n') with the same key."""
    config = tiny("noveld", **{"noveld.coef": 0.3}, **{"noveld.embed": 4})
    agent, sac = make_noveld(config, 3, 2), make_sac(config, 3, 2)
    state = agent.init(jax.random.PRNGKey(0))
    batch, key = random_batch().replace(next_obs=random_batch(1).next_obs * 3.0), jax.random.PRNGKey(5)
    new, metrics = maybe_jit(agent.update, jit)(state, batch, key)
    net = MLP(config.noveld.hidden, config.noveld.embed, config.activation)
    emb = lambda p, x: np.asarray(net.apply(p, jnp.clip(x, -OBS_CLIP, OBS_CLIP)), np.float64)
    n = np.linalg.norm(emb(state.predictor, batch.obs) - emb(state.target, batch.obs), axis=-1)
    n_next = np.linalg.norm(emb(state.predictor, batch.next_obs) - emb(state.target, batch.next_obs), axis=-1)
    expected = np.maximum(n_next - 0.5 * n, 0.0) / n_next.mean()  # one EMA update: the scale is mean(n')
    assert float(metrics["bonus_mean"]) == pytest.approx(expected.mean(), rel=1e-4)
    reward = batch.reward + 0.3 * jnp.asarray(expected, jnp.float32)
    sac_state, _ = sac.update(state.sac, batch.replace(reward=reward), key)
    tree_close(new.sac, sac_state, rtol=1e-4, atol=1e-6)
    tree_close(new.target, state.target, rtol=0, atol=0)  # the target network is never trained
    assert float(metrics["predictor_loss"]) == pytest.approx(np.mean(n_next**2), rel=1e-4)


def test_noveld_novelty_higher_on_unseen_states_than_trained_ones():
    """Train the agent on next states from one region; the novelty is then low there and high elsewhere."""
    config = tiny("noveld", **{"noveld.lr": 3e-3}, **{"noveld.hidden": (64, 64)})
    agent = make_noveld(config, 3, 2)
    rng = np.random.default_rng(0)
    seen = jnp.asarray(rng.normal(size=(256, 3)), jnp.float32)
    unseen = jnp.asarray(rng.normal(size=(256, 3)) + np.array([3.0, -3.0, 0.0]), jnp.float32)
    batch = random_batch(n=256).replace(obs=seen, next_obs=seen)

    def step(state, key):
        return agent.update(state, batch, key)[0], None

    state0 = agent.init(jax.random.PRNGKey(0))
    state, _ = jax.jit(lambda s: jax.lax.scan(step, s, jax.random.split(jax.random.PRNGKey(1), 300)))(state0)
    net = MLP(config.noveld.hidden, config.noveld.embed, config.activation)

    def n(s, x):
        return np.asarray(bonus.novelty(net.apply, s.predictor, net.apply(s.target, x), x))

    assert n(state, seen).mean() < 0.3 * n(state0, seen).mean()  # training lowered the novelty of seen states
    assert n(state, unseen).mean() > 3.0 * n(state, seen).mean()
    # Moving from a seen state to an unseen one pays more than moving between seen states.
    into_unseen = bonus.noveld_bonus(n(state, seen), n(state, unseen), 0.5)
    within_seen = bonus.noveld_bonus(n(state, seen), n(state, seen[::-1]), 0.5)
    assert float(np.mean(into_unseen)) > 5.0 * float(np.mean(within_seen))


# --- MinRed


def test_gaussian_log_prob_matches_scipy():
    loc, scale = np.array([[0.2, -0.5]]), np.array([[0.3, 1.5]])
    x = np.array([[0.0, 1.0], [0.9, -2.0]])
    got = bonus.gaussian_log_prob(jnp.asarray(loc), jnp.asarray(scale), jnp.asarray(x))
    np.testing.assert_allclose(got, stats.norm.logpdf(x, loc, scale).sum(-1), rtol=1e-5)


@pytest.mark.parametrize("jit", [False, True])
def test_minred_critic_target_has_no_entropy_term(jit):
    """soft_target=False: y = scale r + gamma d min Q'(s', a'), SAC's less gamma d alpha log pi(a'|s')."""
    rng = np.random.default_rng(0)
    policy = {"w": jnp.asarray(rng.normal(size=(3, 2)), jnp.float32), "b": jnp.asarray([-0.5, 0.2])}
    policy_apply = lambda p, obs: (obs @ p["w"], jnp.exp(p["b"]) * jnp.ones((obs.shape[0], 2)))
    q_apply = lambda p, obs, a: jnp.stack([p[i] * jnp.sum(obs, -1) - jnp.sum(a**2, -1) for i in range(2)])
    q, target_q = jnp.asarray([0.5, 0.7]), jnp.asarray([0.4, 0.9])
    batch, key, alpha, gamma, scale = random_batch(n=6), jax.random.PRNGKey(3), 0.2, 0.9, 2.0
    kw = dict(gamma=gamma, reward_scale=scale, target_entropy=-2.0)
    plain = make_sac_losses(policy_apply, q_apply, soft_target=False, **kw)
    soft = make_sac_losses(policy_apply, q_apply, **kw)
    critic = maybe_jit(lambda *args: plain.critic(*args, lambda e: e), jit)
    loss, aux = critic(q, policy, target_q, alpha, batch, key)
    loc, std = (np.asarray(x, np.float64) for x in policy_apply(policy, batch.next_obs))
    u = loc + std * np.asarray(jax.random.normal(key, loc.shape))
    s_next = np.asarray(batch.next_obs).sum(-1)
    q_next = np.minimum(*(float(target_q[i]) * s_next - (np.tanh(u) ** 2).sum(-1) for i in range(2)))
    y = scale * np.asarray(batch.reward) + gamma * np.asarray(batch.discount) * q_next
    s = np.asarray(batch.obs).sum(-1)
    q_now = [float(q[i]) * s - (np.asarray(batch.action) ** 2).sum(-1) for i in range(2)]
    assert float(loss) == pytest.approx(0.5 * sum(np.mean((qi - y) ** 2) for qi in q_now), rel=1e-5)
    assert float(aux["target_mean"]) == pytest.approx(y.mean(), rel=1e-5)
    logp = stats.norm.logpdf(u, loc, std).sum(-1) - np.log(1 - np.tanh(u) ** 2).sum(-1)
    _, soft_aux = soft.critic(q, policy, target_q, alpha, batch, key, lambda e: e)
    gap = float(aux["target_mean"] - soft_aux["target_mean"])
    assert gap == pytest.approx(np.mean(gamma * np.asarray(batch.discount) * alpha * logp), rel=1e-4)


@pytest.mark.parametrize("jit", [False, True])
def test_minred_update_is_sac_on_reward_plus_coef_times_bonus(jit):
    """g = log q(a|s,s') (after the model step) - log pi(a~|s) (fresh sample); SAC's step on r + coef g."""
    config = tiny("minred", **{"minred.coef": 0.2})
    agent = make_minred(config, 3, 2)
    parts = make_sac_parts(config, 3, 2, soft_target=False)
    state, batch, key = agent.init(jax.random.PRNGKey(0)), random_batch(), jax.random.PRNGKey(7)
    new, metrics = maybe_jit(agent.update, jit)(state, batch, key)
    fresh_key, sac_key = jax.random.split(key)
    model = ActionModel(2, config.minred.hidden, config.activation)
    loc, std = model.apply(new.action_model, batch.obs, batch.next_obs)
    log_q = stats.norm.logpdf(np.asarray(batch.action), np.asarray(loc), np.asarray(std)).sum(-1)
    _, log_pi = parts.sample(state.sac.policy, batch.obs, fresh_key)
    g = log_q - np.asarray(log_pi)
    assert float(metrics["bonus_mean"]) == pytest.approx(g.mean(), rel=1e-4, abs=1e-4)
    sac_state, _ = parts.update(state.sac, batch.replace(reward=batch.reward + 0.2 * jnp.asarray(g)), sac_key)
    tree_close(new.sac, sac_state, rtol=1e-4, atol=1e-6)
    # The model took one maximum-likelihood step: its loss went down on this batch.
    data = (batch.obs, batch.next_obs, batch.action)
    before = bonus.action_model_loss(state.action_model, model.apply, *data)[0]
    assert float(bonus.action_model_loss(new.action_model, model.apply, *data)[0]) < float(before)


def synthetic_conditional(rng: np.random.Generator, w: np.ndarray, n: int) -> list[np.ndarray]:
    """(s, s', a, mean, sigma) with a | s, s' ~ N(W [s, s'], sigma(s)^2), sigma heteroscedastic in s."""
    obs, nxt = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    mean = np.concatenate([obs, nxt], -1) @ w
    sigma = 0.05 + 0.25 / (1 + np.exp(-2 * obs[:, :1])) * np.array([1.0, 0.5])
    return [obs, nxt, mean + sigma * rng.normal(size=(n, 2)), mean, sigma]


def test_action_model_recovers_known_conditional():
    """Fit by maximum likelihood, the model's loc and scale match the true conditional on fresh samples."""
    rng = np.random.default_rng(0)
    w = rng.normal(size=(6, 2)) * 0.3
    data = [jnp.asarray(x, jnp.float32) for x in synthetic_conditional(rng, w, 16384)[:3]]
    model = ActionModel(2, (64, 64))
    params = model.init(jax.random.PRNGKey(0), data[0][:1], data[1][:1])
    step = gradient_update(lambda p, o, x, a: bonus.action_model_loss(p, model.apply, o, x, a), optax.adam(1e-3))

    def body(carry, idx):
        params, opt = carry
        params, opt, loss, _ = step(params, opt, *(d[idx] for d in data))
        return (params, opt), loss

    idx = jax.random.randint(jax.random.PRNGKey(1), (3000, 256), 0, data[0].shape[0])
    (params, _), _ = jax.jit(lambda c: jax.lax.scan(body, c, idx))((params, optax.adam(1e-3).init(params)))
    obs, nxt, action, mean, sigma = synthetic_conditional(rng, w, 4096)  # unseen samples
    loc, scale = (np.asarray(x, np.float64) for x in model.apply(params, jnp.asarray(obs), jnp.asarray(nxt)))
    assert np.mean(np.abs(loc - mean) / sigma) < 0.3  # the mean is off by well under one noise std
    assert np.median(np.abs(scale / sigma - 1)) < 0.12
    log_true, log_fit = (stats.norm.logpdf(action, m, s).sum(-1) for m, s in ((mean, sigma), (loc, scale)))
    excess = np.mean(log_true - log_fit)
    assert 0 < excess < 0.15  # the KL from the true conditional, in nats


@pytest.mark.parametrize("jit", [False, True])
def test_action_model_loss_importance_weights(jit):
    """Without weights the plain mean of -log q; with weights their self-normalized weighted mean."""
    model = ActionModel(2, (8,))
    batch = random_batch(n=6)
    params = model.init(jax.random.PRNGKey(0), batch.obs[:1], batch.obs[:1])
    loss_fn = maybe_jit(
        lambda p, w: bonus.action_model_loss(p, model.apply, batch.obs, batch.next_obs, batch.action, w)[0], jit
    )
    log_q = bonus.action_model_log_prob(model.apply, params, batch.obs, batch.next_obs, batch.action)
    assert float(loss_fn(params, None)) == pytest.approx(-float(jnp.mean(log_q)), rel=1e-6)
    # Weights: the self-normalized weighted mean of -log q.
    w = jnp.asarray([1.0, 2.0, 0.5, 0.0, 3.0, 1.0])
    wl = loss_fn(params, w)
    assert float(wl) == pytest.approx(-float(jnp.sum(w * log_q) / jnp.sum(w)), rel=1e-6)
    iw = bonus.importance_weights(jnp.asarray([0.0, 5.0, -20.0, 1.0]), jnp.asarray([0.0, 0.0, 0.0, 1.5]))
    np.testing.assert_allclose(iw, [1.0, 10.0, 1e-4, np.exp(-0.5)], rtol=1e-6)


def test_minred_acting_stores_behaviour_density_and_importance_option():
    config = tiny("minred", **{"minred.importance": True})
    agent = make_minred(config, 3, 2)
    state, key = agent.init(jax.random.PRNGKey(0)), jax.random.PRNGKey(1)
    obs = jax.random.normal(key, (5, 3))
    action, extras = agent.act(state, obs, key)
    loc, scale = make_sac_parts(config, 3, 2).policy_net.apply(state.sac.policy, obs)
    u = np.arctanh(np.asarray(action, np.float64))
    logp = stats.norm.logpdf(u, loc, scale).sum(-1) - np.log(1 - np.asarray(action, np.float64) ** 2).sum(-1)
    np.testing.assert_allclose(extras["log_prob"], logp, rtol=1e-3, atol=1e-3)
    _, rand_extras = agent.random_act(state, key, 4)
    np.testing.assert_allclose(rand_extras["log_prob"], -2 * np.log(2.0), rtol=1e-6)  # U[-1, 1]^2
    batch = random_batch().replace(extras={"log_prob": jnp.full((16,), 50.0)})  # mu >> pi: weights hit 1e-4
    _, metrics = agent.update(state, batch, key)
    assert float(metrics["importance_weight_mean"]) == pytest.approx(1e-4, rel=1e-3)


def test_bonus_config_validation_and_dispatch():
    with pytest.raises(ConfigError, match=r"noveld\.coef=-0\.1"):
        TrainConfig.from_preset("fast", algo="noveld", **{"noveld.coef": -0.1})
    with pytest.raises(ConfigError, match=r"minred\.hidden"):
        TrainConfig.from_preset("fast", algo="minred", **{"minred.hidden": ()})
    with pytest.raises(ConfigError, match="algo"):
        TrainConfig(algo="rnd")


# --- the sweep and the command line (each compiles a trainer: slow)


SWEEP_TINY = [
    "preset=smoke",
    "env=pointmass",
    "num_envs=8",
    "hidden=[16]",
    "minred.hidden=[16]",
    "total_steps=800",
    "learning_starts=400",
    "log_every=200",
    "eval_every=200",
    "episode_length=20",
    "eval_episodes=2",
    "nse_states=2",
    "nse_samples=8",
    "seeds=1",
    "progress=false",
    "compile_cache=null",
]


def test_bonus_coefs_config_grid_and_validation():
    config = TrainConfig.from_preset("fast", algo="noveld", seeds=2, seed=3, **{"noveld.coefs": (0.005, 0.5)})
    assert config.num_runs == 4
    assert config.run_seeds == (3, 4, 3, 4)  # coefficient-major
    assert config.run_sweep_values == (0.005, 0.005, 0.5, 0.5)
    assert TrainConfig(algo="noveld", seeds=2).run_sweep_values is None
    assert TrainConfig(algo="noveld", seeds=2).num_runs == 2
    with pytest.raises(ConfigError, match=r"^noveld\.coefs is a noveld setting; algo=td3 does not use it"):
        TrainConfig.from_preset("fast", algo="td3", **{"noveld.coefs": (0.1,)})
    with pytest.raises(ConfigError, match=r"minred.coefs=\[-0.1\]"):
        TrainConfig.from_preset("fast", algo="minred", **{"minred.coefs": (-0.1,)})
    with pytest.raises(ConfigError, match=r"minred.coefs=\[\]"):
        TrainConfig.from_preset("fast", algo="minred", **{"minred.coefs": ()})


@pytest.mark.slow
def test_bonus_sweep_vmapped_coefficients_equal_separate_runs(tmp_path):
    """Run 1 of a two-coefficient sweep is the separate run with that coefficient; the summary says so."""
    from experiments import bonus_sweep
    from mnse_jax.config.cli import parse_args
    from mnse_jax.runner.loop import run
    from mnse_jax.runner.metrics import read_metrics

    summary = bonus_sweep.main(
        ["--algo", "minred", "--out", str(tmp_path / "sweep"), "--coefs", "5e-3,5e-1", *SWEEP_TINY]
    )
    swept = read_metrics(tmp_path / "sweep" / "run" / "metrics.jsonl")
    run(parse_args([*SWEEP_TINY, "algo=minred", "minred.coef=0.5"]), run_dir=tmp_path / "single")
    single = read_metrics(tmp_path / "single" / "metrics.jsonl")
    assert [r["chunk"] for r in swept] == [r["chunk"] for r in single]
    for name in ("critic_loss", "bonus_mean", "eval/episode_return"):
        np.testing.assert_allclose(
            [r[name][1] for r in swept], [r[name] for r in single], rtol=2e-3, atol=1e-4, err_msg=name
        )
    assert not np.allclose([r["critic_loss"][0] for r in swept], [r["critic_loss"][1] for r in swept])
    assert summary["coefs"] == [5e-3, 5e-1] and summary["finished"]
    assert summary["results"]["0.5"]["final_eval_return"] == [swept[-1]["eval/episode_return"][1]]
    assert len(summary["results"]["0.005"]["eval_return_curve"]) == len(summary["env_steps"]) == 2
    again = bonus_sweep.main(["--algo", "minred", "--out", str(tmp_path / "sweep"), "--summarize-only"])
    assert again["results"] == summary["results"] and again["wall_s"] is None


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["td3", "noveld", "minred"])
def test_cli_end_to_end_on_pointmass(tmp_path, algo):
    run_dir = tmp_path / algo
    args = [
        "preset=smoke",
        "env=pointmass",
        f"algo={algo}",
        "num_envs=4",
        "hidden=[16]",
        *([] if algo == "td3" else [f"{algo}.hidden=[16]"]),
        "total_steps=600",
        "learning_starts=200",
        "log_every=200",
        "eval_every=400",
        "checkpoint_every=400",
        "episode_length=20",
        "eval_episodes=2",
        "nse_states=2",
        "nse_samples=8",
        "seeds=2",
        "progress=false",
        f"run_dir={run_dir}",
    ]
    proc = cli(*args, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "final eval return" in proc.stdout
    records = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert len(records) == 2 and records[-1]["env_steps"] == 600
    last = records[-1]
    assert len(last["eval/episode_return"]) == 2 and np.all(np.isfinite(last["eval/next_state_entropy"]))
    assert np.all(np.isfinite(last["critic_loss"]))
    if algo != "td3":
        assert np.all(np.isfinite(last["bonus_mean"]))
    assert (run_dir / "checkpoints").is_dir()
