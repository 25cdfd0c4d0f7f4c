"""MNSE's cheaper-model keys: `mnse.model_every` (the models step on every k-th update, a static cycle of the
trainer) and `mnse.model_dtype` (the models compute in bfloat16), their validation, and the trainer's cycle path."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from trees import tree_equal

from mnse_jax.agents.mnse.forward_model import ForwardModel
from mnse_jax.agents.mnse.inverse_dynamics import InverseDynamics, log_prob
from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.core import buffer as buffer_lib
from mnse_jax.core.types import Agent, Transition
from mnse_jax.training import make_trainer
from mnse_jax.training.off_policy import make_agent, make_off_policy_trainer, make_update_agent

ROOT = Path(__file__).resolve().parents[1]
# onestep, smoke: 16 envs x 0.5 = 8 updates per vector step.
TINY = dict(env="onestep", actuator="deadzone", eap=0.4, normalize_obs=False, algo="mnse", hidden=(16, 16))
TINY_MNSE = {"mnse.inverse_hidden": (16, 16), "mnse.mapping_bins": 5, "mnse.inverse_bins": 5}


def tiny(**keys) -> TrainConfig:
    return TrainConfig.from_preset("smoke", **{**TINY, **TINY_MNSE, **keys})


def random_batch(agent: Agent, state, key: jax.Array, obs: int, b: int = 32) -> Transition:
    k = jax.random.split(key, 4)
    action, extras = agent.random_act(state, k[0], b)
    return Transition(
        obs=jax.random.normal(k[1], (b, obs)),
        action=action,
        reward=jax.random.normal(k[2], (b,)),
        discount=jnp.ones((b,)),
        next_obs=jax.random.normal(k[3], (b, obs)),
        extras=extras,
    )


def test_model_every_1_builds_no_cycle_and_k_builds_one_full_then_light_updates():
    assert make_agent(tiny(), 1, 1).cycle == ()
    agent = make_agent(tiny(**{"mnse.model_every": 4}), 1, 1)
    assert len(agent.cycle) == 4 and agent.cycle[0] is agent.update
    assert len({id(f) for f in agent.cycle[1:]}) == 1 and agent.cycle[1] is not agent.update


def test_the_light_update_leaves_both_models_and_moves_theta_and_sac():
    agent = make_agent(tiny(**{"mnse.model_every": 2}), 1, 1)
    state = agent.init(jax.random.PRNGKey(0))
    batch = random_batch(agent, state, jax.random.PRNGKey(1), 1)
    full, light = agent.cycle
    after_full, full_metrics = jax.jit(full)(state, batch, jax.random.PRNGKey(2))
    after, metrics = jax.jit(light)(after_full, batch, jax.random.PRNGKey(3))
    for field in ("inverse", "inverse_opt", "model", "model_opt"):
        assert not tree_equal(getattr(state, field), getattr(after_full, field)), field  # the full update fits
        assert tree_equal(getattr(after_full, field), getattr(after, field)), field
    assert not np.array_equal(after.theta, after_full.theta)
    assert not tree_equal(after.sac.policy, after_full.sac.policy)
    assert not tree_equal(after.sac.q, after_full.sac.q)
    # No model losses or diagnostics in the light update; everything it reports, the full update reports too.
    assert set(metrics) < set(full_metrics)
    assert {"inv_nll", "model_mse", "bin_entropy", "mutual_info_bound"} & set(metrics) == set()
    assert {"critic_loss", "gap_term", "slope_min"} <= set(metrics)
    assert all(np.isfinite(v) for v in metrics.values())


def prefilled(config: TrainConfig):
    trainer = make_off_policy_trainer(config)
    state = jax.jit(lambda k: trainer.prefill(trainer.init(k)))(jax.random.PRNGKey(0))
    return trainer, state


def test_a_vector_step_fits_the_models_on_every_kth_update_only():
    """Adam counts its steps: after one vector step of 8 updates with k=2, p_inv and g stepped 4 times, theta and
    SAC's actor 8 times; the trainer's state is the cycle applied by hand on the same minibatches and keys."""
    config = tiny(**{"mnse.model_every": 2})
    trainer, state = prefilled(config)
    key = jax.random.PRNGKey(5)
    new, metrics = jax.jit(make_update_agent(config, trainer.agent))(state, key)
    n = config.updates_per_vector_step
    assert n == 8 and int(new.updates) == int(state.updates) + n
    counts = lambda opt: {int(x) for x in jax.tree.leaves(opt) if np.ndim(x) == 0 and np.issubdtype(x.dtype, np.int32)}
    assert counts(new.agent.inverse_opt) == counts(new.agent.model_opt) == {n // 2}
    assert counts(new.agent.theta_opt) == {n}
    by_hand = state.agent
    for i, k in enumerate(jax.random.split(key, n)):
        sample_key, loss_key = jax.random.split(k)
        batch = buffer_lib.sample(state.buffer, sample_key, config.batch_size)
        by_hand, _ = jax.jit(trainer.agent.cycle[i % 2])(by_hand, batch, loss_key)
    for got, want in zip(jax.tree.leaves(new.agent), jax.tree.leaves(by_hand), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    assert np.isfinite(metrics["inv_nll"]) and np.isfinite(metrics["critic_loss"])


def test_the_trainer_applies_a_cycle_in_order_on_its_own_minibatches_and_averages_what_each_reports():
    """A toy 2-function cycle (no MNSE): the state after one vector step is the cycle applied by hand, and a metric
    is the mean over the updates that report it."""
    config = TrainConfig.from_preset("smoke", env="onestep", algo="sac", normalize_obs=False)
    _, state = prefilled(config)

    def first(s, batch, key):
        x = s["x"] + jnp.sum(batch.reward) + jax.random.uniform(key)
        return {"x": x, "n": s["n"] + 1}, {"first": x, "both": jnp.float32(1.0)}

    def second(s, batch, key):
        x = 0.5 * s["x"] - jnp.sum(batch.obs) + jax.random.normal(key)
        return {"x": x, "n": s["n"] + 1}, {"second": x, "both": jnp.float32(3.0)}

    toy = Agent(init=None, act=None, mode=None, random_act=None, update=first, cycle=(first, second))
    start = state.replace(agent={"x": jnp.float32(0.0), "n": jnp.int32(0)})
    key = jax.random.PRNGKey(7)
    new, metrics = jax.jit(make_update_agent(config, toy))(start, key)
    n = config.updates_per_vector_step
    s, seen = start.agent, {"first": [], "second": []}
    for i, k in enumerate(jax.random.split(key, n)):
        sample_key, loss_key = jax.random.split(k)
        batch = buffer_lib.sample(state.buffer, sample_key, config.batch_size)
        s, m = (first, second)[i % 2](s, batch, loss_key)
        seen["first" if i % 2 == 0 else "second"].append(float(m.get("first", m.get("second"))))
    assert int(new.agent["n"]) == n and int(new.updates) == int(state.updates) + n
    np.testing.assert_allclose(new.agent["x"], s["x"], rtol=1e-6)
    np.testing.assert_allclose(metrics["first"], np.mean(seen["first"]), rtol=1e-5)
    np.testing.assert_allclose(metrics["second"], np.mean(seen["second"]), rtol=1e-5)
    np.testing.assert_allclose(metrics["both"], 2.0)  # 1 and 3, equally often


def vmapped_flops(config: TrainConfig) -> float:
    trainer = make_off_policy_trainer(config)
    states = jax.vmap(trainer.init)(jax.random.split(jax.random.PRNGKey(0), 2))
    update = jax.vmap(make_update_agent(config, trainer.agent))
    compiled = jax.jit(update).lower(states, jax.random.split(jax.random.PRNGKey(1), 2)).compile()
    cost = compiled.cost_analysis()
    return float((cost[0] if isinstance(cost, list) else cost)["flops"])


@pytest.mark.slow
def test_under_vmapped_seeds_the_light_updates_compute_no_model_steps():
    """The cycle is static: two vmapped seeds compute each light update only (a cond on a batched counter would be
    a select that computes both branches, and the FLOPs would not drop). XLA counts a loop's body once, so the
    whole vector step (8 updates) is unrolled into one iteration."""
    wide = {"mnse.inverse_hidden": (64, 64), "update_unroll": 8}  # the models' share large enough to see
    every = vmapped_flops(tiny(**wide))
    half = vmapped_flops(tiny(**wide, **{"mnse.model_every": 2}))
    assert half < 0.9 * every, (every, half)


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (["mnse.model_every=0"], "error: mnse.model_every=0 is out of range; allowed: >= 1"),
        (
            ["mnse.model_every=3", "num_envs=64", "updates_per_step=0.5"],
            "error: mnse.model_every=3 does not divide the 32 updates per vector step (num_envs=64 x "
            "updates_per_step=0.5); allowed: a divisor of 32",
        ),
        (
            ["mnse.model_dtype=float16"],
            "error: mnse.model_dtype='float16' is not allowed; allowed: float32, bfloat16",
        ),
    ],
)
def test_bad_approximation_keys_exit_2_with_one_line(args, line):
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    cmd = [sys.executable, "-m", "mnse_jax.train", "algo=mnse", *args]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [line]


def test_model_every_must_divide_the_updates_per_vector_step_at_construction():
    with pytest.raises(ConfigError, match="model_every=3 does not divide the 8 updates"):
        tiny(**{"mnse.model_every": 3})
    assert tiny(**{"mnse.model_every": 8}).mnse.model_every == 8


@pytest.mark.parametrize("jit", [False, True])
def test_bfloat16_models_return_float32_close_to_the_float32_models(jit):
    obs_dim, act_dim, bins = 6, 3, 10
    k = jax.random.split(jax.random.PRNGKey(0), 4)
    obs, next_obs = jax.random.normal(k[0], (64, obs_dim)), jax.random.normal(k[1], (64, obs_dim))
    action = jax.random.uniform(k[2], (64, act_dim), minval=-1, maxval=1)
    call = jax.jit if jit else lambda f: f
    for make, inputs in (
        (lambda d: InverseDynamics(act_dim, bins, (64, 64), dtype=d), (obs, next_obs)),
        (lambda d: ForwardModel(obs_dim, (64, 64), dtype=d), (obs, action)),
    ):
        params = make(jnp.float32).init(k[3], *inputs)
        assert make(jnp.bfloat16).init(k[3], *inputs) is not None
        want = call(make(jnp.float32).apply)(params, *inputs)
        got = call(make(jnp.bfloat16).apply)(params, *inputs)
        assert got.dtype == jnp.float32 and want.dtype == jnp.float32
        scale = float(jnp.max(jnp.abs(want)))
        np.testing.assert_allclose(got, want, rtol=3e-2, atol=3e-2 * scale)
        assert not np.array_equal(got, want)  # bfloat16 did compute: the float32 path would be exact
    # The gradient through the map (d log p_inv / d s') is float32 and close to float32's.
    net = lambda d: InverseDynamics(act_dim, bins, (64, 64), dtype=d)
    params = net(jnp.float32).init(k[3], obs, next_obs)
    grad = lambda d: call(jax.grad(lambda s: jnp.mean(log_prob(net(d).apply(params, obs, s), action))))(next_obs)
    g16, g32 = grad(jnp.bfloat16), grad(jnp.float32)
    assert g16.dtype == jnp.float32
    # Relative in norm: a ReLU whose pre-activation is near 0 may switch under bfloat16 and change a row's gradient.
    assert float(jnp.linalg.norm(g16 - g32) / jnp.linalg.norm(g32)) < 0.1


def test_the_models_parameters_stay_float32_under_bfloat16():
    agent = make_agent(tiny(**{"mnse.model_dtype": "bfloat16"}), 1, 1)
    state = agent.init(jax.random.PRNGKey(0))
    assert {x.dtype for x in jax.tree.leaves((state.inverse, state.model))} == {jnp.dtype(jnp.float32)}


def test_a_smoke_run_with_both_approximations_trains_with_finite_metrics():
    config = tiny(total_steps=3_000, **{"mnse.model_every": 2, "mnse.model_dtype": "bfloat16"})
    state, metrics = jax.jit(make_trainer(config).train)(jax.random.PRNGKey(0))
    for key in ("critic_loss", "inv_nll", "model_mse", "gap_term", "bin_entropy"):
        assert np.all(np.isfinite(np.asarray(metrics[key]))), key
    assert int(state.updates) == config.total_updates


def test_update_cost_counts_a_cycle_per_update(tmp_path):
    """`benchmarks.update_cost` gives a cycle's FLOPs per update: (full + light) / 2 with k=2, each compiled here."""
    from benchmarks import update_cost

    sizes = ["--obs", "4", "--act", "2", "--batch", "32", "--hidden", "16,16", "--out", str(tmp_path)]
    record = update_cost.main(["--algos", "mnse,mnse+mnse.model_every=2", *sizes])["algos"]
    every, half = record["mnse"], record["mnse+mnse.model_every=2"]
    assert "cycle" not in every and half["cycle"] == 2
    config = TrainConfig.from_preset(
        "fast", env="ant", algo="mnse", batch_size=32, hidden=(16, 16), **{"mnse.inverse_hidden": (16, 16)}
    )
    agent = make_agent(config.replace(**{"mnse.model_every": 2}), 4, 2)
    args = (agent.init(jax.random.PRNGKey(0)), update_cost.zero_batch(config, 4, 2), jax.random.PRNGKey(1))
    flops = [jax.jit(f).lower(*args).compile().cost_analysis() for f in agent.cycle]
    full, light = (float((c[0] if isinstance(c, list) else c)["flops"]) for c in flops)
    assert light < full
    np.testing.assert_allclose(every["flops"], full, rtol=1e-9)
    np.testing.assert_allclose(half["flops"], (full + light) / 2, rtol=1e-9)
