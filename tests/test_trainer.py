"""The compiled trainer end to end on the tiny environments: learning, storage, retracing, determinism, seeds."""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mnse_jax.config import TrainConfig
from mnse_jax.runner.checkpoint import Checkpointer
from mnse_jax.training import make_trainer
from mnse_jax.training.programs import commit

TINY = dict(
    algo="sac", env="pointmass", num_envs=8, hidden=(32, 32), total_steps=2_400, learning_starts=400, log_every=400
)


def tiny(**kw) -> TrainConfig:
    return TrainConfig.from_preset("smoke", **{**TINY, **kw})


def assert_trees_equal(a, b) -> None:
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_sac_learns_pointmass_past_threshold():
    """Random actions return ~27 and a PD controller ~93 (see mnse_jax/envs/pointmass.py); 70 means learned."""
    config = TrainConfig.from_preset("smoke", algo="sac", env="pointmass")
    _, metrics = jax.jit(make_trainer(config).train)(jax.random.PRNGKey(0))
    returns = np.asarray(metrics["eval/episode_return"])
    assert returns[0] < 60
    assert returns[-1] > 70, returns


def test_transitions_store_true_next_obs_and_discounts():
    """Time-limit truncation keeps discount 1 and stores the pre-reset observation as next_obs."""
    config = tiny(episode_length=5, learning_starts=8 * 20, buffer_size=1000)
    trainer = make_trainer(config)
    state = jax.jit(trainer.prefill)(jax.jit(trainer.init)(jax.random.PRNGKey(0)))
    data = jax.tree.map(np.asarray, state.buffer.data)
    n_envs, steps = config.num_envs, config.prefill_steps
    obs = data.obs[: steps * n_envs].reshape(steps, n_envs, -1)
    nxt = data.next_obs[: steps * n_envs].reshape(steps, n_envs, -1)
    disc = data.discount[: steps * n_envs].reshape(steps, n_envs)
    continuing = np.all(np.isclose(nxt[:-1], obs[1:]), axis=-1)  # (steps-1, E): next_obs is the next obs
    terminated = disc[:-1] == 0
    # Every step is either a continuation, a termination or a truncation (every 5th step of an episode).
    truncated = ~continuing & ~terminated
    assert truncated.sum() > 0 and continuing.sum() > 0
    assert np.all(disc[:-1][truncated] == 1.0)
    assert not np.any(np.all(np.isclose(nxt[:-1][truncated], obs[1:][truncated]), axis=-1))


def test_termination_on_onestep_stores_discount_zero():
    config = tiny(env="onestep", learning_starts=8 * 4, episode_length=10, normalize_obs=False)
    trainer = make_trainer(config)
    state = jax.jit(trainer.prefill)(jax.jit(trainer.init)(jax.random.PRNGKey(0)))
    rows = int(state.buffer.size)
    data = jax.tree.map(lambda x: np.asarray(x)[:rows], state.buffer.data)
    np.testing.assert_array_equal(data.discount, 0.0)
    np.testing.assert_allclose(data.next_obs[:, 0], np.maximum(data.action[:, 0], 0.0), atol=1e-6)
    np.testing.assert_array_equal(data.obs, 0.0)


def test_train_chunk_traces_once_including_after_restore(tmp_path):
    """Python traces counted by a side effect: one for fresh chunks and for a checkpoint restored from disk."""
    trainer = make_trainer(tiny())
    traces = []

    def counted_chunk(state):
        traces.append(1)  # runs only while jax traces the function
        return trainer.train_chunk(state)

    chunk = jax.jit(counted_chunk)
    state = jax.jit(trainer.prefill)(jax.jit(trainer.init)(jax.random.PRNGKey(0)))
    state = commit(state)  # restored arrays are committed to a device; so is the host loop's state
    for _ in range(3):
        state, _ = chunk(state)
    assert len(traces) == 1
    with Checkpointer(tmp_path) as ckpt:
        ckpt.save(1, state)
        restored = ckpt.restore(1, jax.eval_shape(trainer.init, jax.random.PRNGKey(0)))
    chunk(restored)
    assert len(traces) == 1


def test_same_seed_same_metrics_different_seed_differs():
    trainer = make_trainer(tiny())
    train = jax.jit(trainer.train)
    _, m0 = train(jax.random.PRNGKey(0))
    _, m0_again = train(jax.random.PRNGKey(0))
    _, m1 = train(jax.random.PRNGKey(1))
    assert_trees_equal(m0, m0_again)
    assert not np.allclose(m0["critic_loss"], m1["critic_loss"])


def test_vmapped_seeds_equal_seeds_run_one_by_one():
    trainer = make_trainer(tiny())
    keys = jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)])
    _, batched = jax.jit(jax.vmap(trainer.train))(keys)
    single = jax.jit(trainer.train)
    for i in range(2):
        _, alone = single(keys[i])
        for name in ("critic_loss", "alpha", "eval/episode_return", "train/episode_return"):
            np.testing.assert_allclose(batched[name][i], alone[name], rtol=2e-3, atol=1e-4, err_msg=name)


def test_metrics_have_documented_keys_and_counters():
    config = tiny()
    _, m = jax.jit(make_trainer(config).train)(jax.random.PRNGKey(0))
    for key in (
        "critic_loss",
        "actor_loss",
        "alpha",
        "entropy",
        "redundant_fraction",
        "train/episode_return",
        "eval/episode_return",
        "env_steps",
        "updates",
    ):
        assert key in m and m[key].shape == (config.num_chunks,), key
    steps = np.asarray(m["env_steps"])
    assert steps[-1] == config.total_env_steps
    np.testing.assert_array_equal(np.diff(steps), config.chunk_env_steps)
    assert int(m["updates"][-1]) == config.num_chunks * config.steps_per_chunk * config.updates_per_vector_step


@pytest.mark.parametrize("actuator", ["saturation", "deadzone"])
def test_redundant_fraction_reported_under_actuator(actuator):
    config = tiny(actuator=actuator, eap=0.3, total_steps=800, learning_starts=400)
    _, m = jax.jit(make_trainer(config).train)(jax.random.PRNGKey(0))
    frac = float(m["redundant_fraction"][-1])
    assert 0.2 < frac <= 1.0  # far from 0: with eap 0.3, 70% of a uniform action range is redundant


@pytest.mark.perf
def test_compiled_chunk_writes_the_buffer_in_place():
    """In the optimized program every buffer-sized value is a scatter into the (aliased) input: no full copy."""
    config = tiny(buffer_size=2_345, total_steps=4_000)
    trainer = make_trainer(config)
    abstract = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    hlo = jax.jit(trainer.train_chunk, donate_argnums=0).lower(abstract).compile().as_text()
    capacity = config.buffer_capacity
    assert capacity == 2_345
    # "%name = f32[2345,6]{1,0} opcode(...)": the opcode of every instruction whose result has the buffer's rows.
    pattern = re.compile(rf"%([\w.-]+) = \w+\[{capacity}[,\]]\S* ([\w-]+)\(")
    found = [m.groups() for m in map(pattern.search, hlo.splitlines()) if m]
    producers = {op if op != "fusion" or "scatter" in name else f"fusion:{name}" for name, op in found}
    assert "scatter" in producers
    # Only (wrapped) scatters write buffer-sized values; a roll, concatenate or copy-based insert would show up.
    assert producers <= {"scatter", "fusion", "get-tuple-element", "parameter", "tuple", "bitcast"}, producers
    assert "input_output_alias" in hlo


def test_evaluation_on_an_auto_resetting_env_equals_the_default_eval_env():
    """`evaluate` masks an episode after its first `done` and takes the entropy on the true next obs, so an
    auto-resetting eval env (here the training env) gives what the default one without auto-reset gives (onestep
    resets deterministically, like the MJX envs, and terminates every step: the masking is exercised)."""
    config = tiny(env="onestep", learning_starts=8 * 4, episode_length=10, eval_episodes=4, nse_samples=32)
    default = make_trainer(config)
    assert default.eval_env is not default.env
    shared = make_trainer(config, env=default.env, eval_env=default.env)
    state = jax.jit(default.prefill)(jax.jit(default.init)(jax.random.PRNGKey(0)))
    state, _ = jax.jit(default.train_chunk)(state)
    got, want = jax.jit(shared.evaluate)(state), jax.jit(default.evaluate)(state)
    assert got.keys() == want.keys()
    for k in got:
        np.testing.assert_allclose(got[k], want[k], rtol=1e-6, err_msg=k)
    assert float(got["eval/episode_length"]) == 1.0  # onestep: every episode ends after its first step


@pytest.mark.perf
def test_mnse_update_lowers_without_gather_or_scatter():
    """The action map and the inverse-dynamics likelihood use masked sums: no scatter-add in the gradient."""
    from mnse_jax.core.types import Transition
    from mnse_jax.training.off_policy import make_agent

    agent, b = make_agent(tiny(algo="mnse"), 4, 2), 16
    batch = Transition(
        obs=jnp.zeros((b, 4)),
        action=jnp.zeros((b, 2)),
        reward=jnp.zeros(b),
        discount=jnp.ones(b),
        next_obs=jnp.zeros((b, 4)),
        extras={"e": jnp.zeros((b, 2))},
    )
    state = agent.init(jax.random.PRNGKey(0))
    hlo = jax.jit(agent.update).lower(state, batch, jax.random.PRNGKey(1)).as_text()
    assert "scatter" not in hlo and "gather" not in hlo


def test_episode_bookkeeping_of_one_env_step():
    """`track_episodes`, shared by both trainers: returns reset where an episode ended, finished ones counted."""
    from types import SimpleNamespace

    from mnse_jax.training.base import track_episodes

    state = SimpleNamespace(episode_return=jnp.array([1.0, 2.0, 3.0]), env_steps=jnp.array(30, jnp.int32))
    nxt = SimpleNamespace(
        done=jnp.array([0.0, 1.0, 1.0]),
        reward=jnp.array([0.5, 0.25, -1.0]),
        info={"redundant_fraction": jnp.array([0.0, 0.5, 1.0])},
        metrics={},
    )
    fields, metrics = track_episodes(state, nxt)
    assert fields["env_state"] is nxt and int(fields["env_steps"]) == 33
    np.testing.assert_allclose(fields["episode_return"], [1.5, 0.0, 0.0])
    np.testing.assert_allclose(metrics["finished_return"], 2.25 + 2.0)
    assert float(metrics["finished_episodes"]) == 2.0
    np.testing.assert_allclose(metrics["redundant_fraction"], 0.5)
    assert "finished_success" not in metrics  # only for tasks with a success flag
    # A task with a success flag (Meta-World): the ended episodes that succeeded at some step are counted.
    nxt.metrics = {"episode_success": jnp.array([1.0, 1.0, 0.0])}  # env 0 succeeded but has not ended
    _, metrics = track_episodes(state, nxt)
    assert float(metrics["finished_success"]) == 1.0


def test_chunk_summary_success_rate_is_over_the_ended_episodes():
    """`summarize_chunk`: train/success_rate = succeeded / ended episodes of the chunk, only where it is counted."""
    from types import SimpleNamespace

    from mnse_jax.training.base import summarize_chunk

    state = SimpleNamespace(
        env_steps=jnp.array(60, jnp.int32), updates=jnp.array(3, jnp.int32), episode_return=jnp.zeros(2), agent={}
    )
    per_step = {
        "finished_return": jnp.array([2.0, 4.0, 0.0]),
        "finished_episodes": jnp.array([1.0, 2.0, 0.0]),
        "redundant_fraction": jnp.array([0.1, 0.2, 0.3]),
    }
    summary = summarize_chunk(state, {**per_step, "finished_success": jnp.array([1.0, 0.0, 0.0])})
    np.testing.assert_allclose(summary["train/success_rate"], 1.0 / 3.0, rtol=1e-6)
    np.testing.assert_allclose(summary["train/episode_return"], 2.0, rtol=1e-6)
    assert "finished_success" not in summary and not bool(summary["nonfinite/train/success_rate"])
    assert "train/success_rate" not in summarize_chunk(state, dict(per_step))
    # A chunk in which no episode ended has no success rate (NaN, written as null), and that is not a divergence.
    none_ended = {k: jnp.zeros(3) for k in per_step} | {"finished_success": jnp.zeros(3)}
    summary = summarize_chunk(state, none_ended)
    assert np.isnan(summary["train/success_rate"]) and not bool(summary["nonfinite/train/success_rate"])
