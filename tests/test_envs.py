"""Tests for the env stack: PointMass, OneStep, ActuatorWrapper, AutoResetWrapper/final_obs, make, spec."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import PipelineEnv
from brax.envs.wrappers.training import AutoResetWrapper as BraxAutoReset

from mnse_jax.envs import (
    ENV_NAMES,
    ENVS,
    ActuatorWrapper,
    AutoResetWrapper,
    OneStep,
    PointMass,
    make,
    make_pair,
    spec,
    traced,
)
from mnse_jax.envs.wrappers import EpisodeWrapper

KEY = jax.random.PRNGKey(0)


def _maybe_jit(fn, jit: bool):
    return jax.jit(fn) if jit else fn


def _rollout(env, key: jax.Array, actions: jax.Array):
    """Scan env.step over actions (T, act_dim); return the first state and the stacked step outputs."""
    state = env.reset(key)

    def body(s, a):
        ns = env.step(s, a)
        return ns, ns

    _, traj = jax.lax.scan(body, state, actions)
    return state, traj


@pytest.mark.parametrize("jit", [False, True])
@pytest.mark.parametrize("name", ["pointmass", "onestep"])
def test_reset_step_shapes_vmapped(name: str, jit: bool) -> None:
    env = make(name, eap=0.5)
    obs_size, act_size = spec(env)
    n = 8
    keys = jax.random.split(KEY, n)
    reset = _maybe_jit(jax.vmap(env.reset), jit)
    step = _maybe_jit(jax.vmap(env.step), jit)
    state = reset(keys)
    assert state.obs.shape == (n, obs_size)
    actions = jax.random.uniform(KEY, (n, act_size), minval=-1.0, maxval=1.0)
    for _ in range(3):
        state = step(state, actions)
    assert state.obs.shape == (n, obs_size)
    assert state.info["final_obs"].shape == (n, obs_size)
    for x in (state.reward, state.done, state.info["truncation"], state.info["redundant_fraction"]):
        assert x.shape == (n,)
    assert all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree.leaves(state))


def test_pointmass_dynamics_hand_computed() -> None:
    env = PointMass()
    state = env.reset(KEY)
    ps = state.pipeline_state
    assert float(jnp.max(jnp.abs(ps.pos))) <= 1.0 and float(jnp.max(jnp.abs(ps.goal))) <= 1.5
    np.testing.assert_allclose(np.asarray(state.obs), np.concatenate([ps.pos, [0.0, 0.0], ps.goal - ps.pos]))
    s1 = env.step(state, jnp.array([0.5, -1.0]))
    # f = 2 * a = (1, -2); v' = 0 + 0.1 * f = (0.1, -0.2); p' = p + 0.1 v'.
    pos1 = np.asarray(ps.pos) + np.array([0.01, -0.02])
    np.testing.assert_allclose(np.asarray(s1.pipeline_state.vel), [0.1, -0.2], atol=1e-6)
    np.testing.assert_allclose(np.asarray(s1.pipeline_state.pos), pos1, atol=1e-6)
    np.testing.assert_allclose(float(s1.reward), np.exp(-np.linalg.norm(np.asarray(ps.goal) - pos1)), rtol=1e-5)
    s2 = env.step(s1, jnp.array([0.0, 3.0]))  # a clipped to 1: v'' = v' + 0.1 (f - v') with f = (0, 2)
    np.testing.assert_allclose(np.asarray(s2.pipeline_state.vel), [0.09, -0.2 + 0.1 * 2.2], atol=1e-6)


def test_pointmass_termination_vs_truncation() -> None:
    # Truncation: standing still never leaves the arena; episode_length=5 ends the episode at step 5.
    env = make("pointmass", actuator="none", episode_length=5, auto_reset=False)
    _, traj = _rollout(env, KEY, jnp.zeros((5, 2)))
    np.testing.assert_array_equal(np.asarray(traj.done), [0, 0, 0, 0, 1])
    np.testing.assert_array_equal(np.asarray(traj.info["truncation"]), [0, 0, 0, 0, 1])
    np.testing.assert_array_equal(np.asarray(traj.info["steps"]), [1, 2, 3, 4, 5])
    # Termination: full push along +x leaves the arena well within 100 steps; truncation stays 0.
    env = make("pointmass", actuator="none", episode_length=100, auto_reset=False)
    _, traj = _rollout(env, KEY, jnp.tile(jnp.array([1.0, 0.0]), (40, 1)))
    done = np.asarray(traj.done)
    first = int(np.argmax(done))
    assert done[first] == 1 and np.all(done[:first] == 0) and 5 < first < 40
    assert float(jnp.max(jnp.abs(traj.pipeline_state.pos[first]))) > 2.0
    assert float(jnp.max(jnp.abs(traj.pipeline_state.pos[first - 1]))) <= 2.0
    assert np.all(np.asarray(traj.info["truncation"]) == 0)


@pytest.mark.parametrize("jit", [False, True])
def test_final_obs_and_auto_reset(jit: bool) -> None:
    """On done steps final_obs is the reached obs and obs the (different) reset obs; else they match."""
    env = make("pointmass", actuator="none", episode_length=4, fresh_reset=False)
    nojit = make("pointmass", actuator="none", episode_length=4, auto_reset=False)
    state = env.reset(KEY)
    ref = nojit.reset(KEY)
    step = _maybe_jit(env.step, jit)
    action = jnp.array([0.7, -0.4])
    for t in range(1, 9):
        state = step(state, action)
        ref = nojit.step(ref, action)
        np.testing.assert_allclose(np.asarray(state.info["final_obs"]), np.asarray(ref.obs), atol=1e-6)
        if t % 4 == 0:
            assert float(state.done) == 1.0 and float(state.info["truncation"]) == 1.0
            first = env.reset(KEY).obs
            np.testing.assert_allclose(np.asarray(state.obs), np.asarray(first))
            assert float(jnp.max(jnp.abs(state.obs - state.info["final_obs"]))) > 1e-3
            ref = nojit.reset(KEY)
        else:
            assert float(state.done) == 0.0
            np.testing.assert_array_equal(np.asarray(state.obs), np.asarray(state.info["final_obs"]))


def test_matches_brax_auto_reset() -> None:
    """With cached resets our wrapper reproduces brax's AutoResetWrapper exactly (plus final_obs)."""
    inner = EpisodeWrapper(ActuatorWrapper(PointMass(), "deadzone", 0.5), 7, 1)
    ours, theirs = AutoResetWrapper(inner), BraxAutoReset(inner)
    actions = jax.random.uniform(KEY, (30, 2), minval=-1.0, maxval=1.0)
    _, a = jax.jit(lambda k: _rollout(ours, k, actions))(KEY)
    _, b = jax.jit(lambda k: _rollout(theirs, k, actions))(KEY)
    for x, y in ((a.obs, b.obs), (a.reward, b.reward), (a.done, b.done), (a.info["steps"], b.info["steps"])):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert float(a.done.sum()) >= 4


def test_auto_reset_does_not_mutate_input() -> None:
    env = make("pointmass", episode_length=1)
    s0 = env.reset(KEY)
    steps_before = float(s0.info["steps"])
    s1 = env.step(s0, jnp.zeros(2))
    s2 = env.step(s1, jnp.zeros(2))  # steps reset to 0 inside, then 1
    assert float(s0.info["steps"]) == steps_before and float(s1.info["steps"]) == 1.0
    assert float(s2.info["steps"]) == 1.0


def test_fresh_reset_resamples_goal() -> None:
    actions = jnp.zeros((6, 2))
    goals = {}
    for fresh in (False, True):
        env = make("pointmass", episode_length=2, fresh_reset=fresh)
        _, traj = _rollout(env, KEY, actions)
        goals[fresh] = np.asarray(traj.pipeline_state.goal[1::2])  # goal right after each of 3 resets
        np.testing.assert_allclose(np.asarray(traj.obs[1::2, 2:4]), 0.0)  # velocity reset to 0
    assert np.allclose(goals[False], goals[False][0])
    assert np.min(np.linalg.norm(np.diff(goals[True], axis=0), axis=-1)) > 1e-3


def test_episode_metrics_hold_completed_return() -> None:
    """At done steps info['episode_metrics']['sum_reward'/'length'] equal an independent per-episode sum."""
    env = make("pointmass", actuator="none", episode_length=10)
    actions = jax.random.uniform(KEY, (60, 2), minval=-1.0, maxval=1.0)
    _, traj = jax.jit(lambda k: _rollout(env, k, actions))(KEY)
    rewards, done = np.asarray(traj.reward), np.asarray(traj.done)
    np.testing.assert_array_equal(np.asarray(traj.info["episode_done"]), done)
    acc, length, checked = 0.0, 0, 0
    for t in range(len(rewards)):
        acc, length = acc + rewards[t], length + 1
        if done[t]:
            np.testing.assert_allclose(traj.info["episode_metrics"]["sum_reward"][t], acc, rtol=1e-5)
            assert traj.info["episode_metrics"]["length"][t] == length
            acc, length, checked = 0.0, 0, checked + 1
    assert checked >= 5


def test_actuator_changes_effective_action() -> None:
    """Deadzone eap=0.5: u=0.3 does nothing; u=0.9 acts like the raw action 0.8."""
    base = PointMass()
    dz = ActuatorWrapper(base, "deadzone", 0.5)
    s_base, s_dz = base.reset(KEY), dz.reset(KEY)
    zero = base.step(s_base, jnp.zeros(2))
    small = dz.step(s_dz, jnp.array([0.3, -0.3]))
    np.testing.assert_array_equal(np.asarray(small.obs), np.asarray(zero.obs))
    big = dz.step(s_dz, jnp.array([0.9, -0.9]))
    raw = base.step(s_base, jnp.array([0.8, -0.8]))
    np.testing.assert_allclose(np.asarray(big.obs), np.asarray(raw.obs), atol=1e-6)
    assert float(jnp.max(jnp.abs(big.obs - zero.obs))) > 1e-3


@pytest.mark.parametrize("jit", [False, True])
@pytest.mark.parametrize(
    ("kind", "action", "expected"),
    [
        ("deadzone", [0.3, 0.9], 0.5),  # |u| < 1 - eap = 0.5 is dead
        ("deadzone", [-0.49, 0.1], 1.0),
        ("deadzone", [0.51, -0.6], 0.0),
        ("saturation", [0.3, 0.9], 0.5),  # |u| > eap = 0.5 is saturated
        ("saturation", [-0.7, 2.0], 1.0),  # out-of-range actions are clipped, then saturated
        ("none", [0.0, 1.0], 0.0),
    ],
)
def test_redundant_fraction(kind: str, action: list[float], expected: float, jit: bool) -> None:
    env = make("pointmass", actuator=kind, eap=0.5)
    state = env.reset(KEY)
    assert float(state.info["redundant_fraction"]) == 0.0
    state = _maybe_jit(env.step, jit)(state, jnp.array(action))
    assert float(state.info["redundant_fraction"]) == expected


@pytest.mark.parametrize("jit", [False, True])
def test_onestep(jit: bool) -> None:
    env = make("onestep")
    assert isinstance(env.unwrapped, OneStep) and ENVS["onestep"].actuator == "none"
    actions = jnp.array([[-0.7], [0.0], [0.42], [1.3]])
    states = _maybe_jit(jax.vmap(env.step), jit)(jax.vmap(env.reset)(jax.random.split(KEY, 4)), actions)
    np.testing.assert_allclose(np.asarray(states.info["final_obs"][:, 0]), [0.0, 0.0, 0.42, 1.0])
    np.testing.assert_array_equal(np.asarray(states.obs), np.zeros((4, 1)))
    np.testing.assert_array_equal(np.asarray(states.done), np.ones(4))
    np.testing.assert_array_equal(np.asarray(states.info["truncation"]), np.zeros(4))
    np.testing.assert_array_equal(np.asarray(states.reward), np.zeros(4))
    # Auto-reset starts the next one-step episode from [0] again.
    again = env.step(jax.tree.map(lambda x: x[2], states), jnp.array([0.25]))
    np.testing.assert_allclose(np.asarray(again.info["final_obs"]), [0.25])
    assert float(again.info["steps"]) == 1.0


def test_pointmass_random_vs_controller() -> None:
    """Measured returns quoted in pointmass.py / docs (episode_length=100, 1024 episodes)."""
    env = make("pointmass", actuator="none", episode_length=100, auto_reset=False)

    def episode_return(key: jax.Array, policy: str) -> jax.Array:
        k0, k1 = jax.random.split(key)

        def body(carry, k):
            s, ret, alive = carry
            if policy == "random":
                a = jax.random.uniform(k, (2,), minval=-1.0, maxval=1.0)
            else:  # PD controller toward the goal: obs = [pos, vel, goal - pos]
                a = jnp.clip(4.0 * s.obs[4:6] - 1.6 * s.obs[2:4], -1.0, 1.0)
            ns = env.step(s, a)
            return (ns, ret + alive * ns.reward, alive * (1.0 - ns.done)), None

        (_, ret, _), _ = jax.lax.scan(body, (env.reset(k0), 0.0, 1.0), jax.random.split(k1, 100))
        return ret

    keys = jax.random.split(KEY, 1024)
    rand = jax.jit(jax.vmap(lambda k: episode_return(k, "random")))(keys)
    pd = jax.jit(jax.vmap(lambda k: episode_return(k, "pd")))(keys)
    assert 20.0 < float(rand.mean()) < 35.0
    assert float(pd.mean()) > 88.0
    assert float(pd.mean()) - float(rand.mean()) > 3.0 * float(rand.std())


def test_make_validation() -> None:
    bad = [
        dict(name="cartpole"),
        dict(name="pointmass", actuator="dead"),
        dict(name="pointmass", eap=0.0),
        dict(name="pointmass", eap=1.2),
        dict(name="pointmass", episode_length=0),
        dict(name="pointmass", episode_length=2.5),
        dict(name="pointmass", solver_iterations=2),
        dict(name="onestep", ls_iterations=4),
        dict(name="hopper", solver_iterations=0),
        dict(name="hopper", backend="warp"),
    ]
    for kwargs in bad:
        name = kwargs.pop("name")
        with pytest.raises(ValueError, match=r"=|not one of"):
            make(name, **kwargs)
    assert set(ENVS) == set(ENV_NAMES)


def test_spec_never_calls_observation_size(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(self):  # pragma: no cover - only runs if spec misbehaves
        raise AssertionError("observation_size must not be called")

    monkeypatch.setattr(PipelineEnv, "observation_size", property(boom))
    monkeypatch.setattr(PointMass, "observation_size", property(boom))
    assert spec(make("pointmass")) == (6, 2)
    assert spec(make("onestep", auto_reset=False)) == (1, 1)
    t0 = time.perf_counter()
    assert spec(make("hopper")) == (11, 3)  # traced only: seconds, not an unjitted MJX reset
    assert time.perf_counter() - t0 < 20.0


def test_solver_override_lands_in_sys() -> None:
    """Cheap (no stepping): overrides reach env.sys.opt, None keeps brax's per-env settings."""
    hop = make("hopper", solver_iterations=2, ls_iterations=7)
    assert (hop.unwrapped.sys.opt.iterations, hop.unwrapped.sys.opt.ls_iterations) == (2, 7)
    only_ls = make("hopper", ls_iterations=9).unwrapped.sys.opt
    assert (only_ls.iterations, only_ls.ls_iterations) == (4, 9)  # MuJoCo default iterations kept
    ant = make("ant").unwrapped.sys.opt
    assert (ant.iterations, ant.ls_iterations) == (1, 4)  # brax's ant.py setting


@pytest.mark.slow
def test_mjx_hopper_deadzone_rollout() -> None:
    """Full stack on MJX hopper: deadzone eap=0.2, 4 vmapped envs, 300 steps in one lax.scan."""
    env = make("hopper", eap=0.2, episode_length=100)
    assert env.unwrapped.backend == "mjx" and env.kind == "deadzone"
    n, steps = 4, 300
    t0 = time.perf_counter()

    @jax.jit
    def run(key: jax.Array):
        k_reset, k_act = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(k_reset, n))

        def body(s, k):
            a = jax.random.uniform(k, (n, 3), minval=-1.0, maxval=1.0)
            ns = jax.vmap(env.step)(s, a)
            return ns, (ns.obs, ns.info["redundant_fraction"], ns.done)

        return jax.lax.scan(body, state, jax.random.split(k_act, steps))

    compiled = run.lower(KEY).compile()
    t1 = time.perf_counter()
    _, (obs, frac, done) = jax.block_until_ready(compiled(KEY))
    t2 = time.perf_counter()
    print(f"hopper: compile {t1 - t0:.1f}s, {steps}x{n} steps {t2 - t1:.1f}s")
    assert obs.shape == (steps, n, 11) and bool(jnp.all(jnp.isfinite(obs)))
    assert bool(jnp.all((frac >= 0.0) & (frac <= 1.0)))
    # Uniform u with eap=0.2: each component is dead with probability 0.8.
    assert abs(float(frac.mean()) - 0.8) < 0.05
    assert float(done.sum()) >= 3 * n  # episode_length=100 forces at least 3 ends per env


def test_train_and_eval_envs_share_one_trace_of_the_physics(monkeypatch):
    """make_pair builds both stacks on one TracedOnce: lowering the four programs and `spec` traces the inner
    env's reset and step once each (a TracedOnce per stack traced 4 resets and 2 steps)."""
    from mnse_jax import TrainConfig, make_trainer

    calls = {"reset": 0, "step": 0}
    reset, step = PointMass.reset, PointMass.step

    def counted_reset(self, rng):
        calls["reset"] += 1
        return reset(self, rng)

    def counted_step(self, state, action):
        calls["step"] += 1
        return step(self, state, action)

    monkeypatch.setattr(PointMass, "reset", counted_reset)
    monkeypatch.setattr(PointMass, "step", counted_step)
    config = TrainConfig.from_preset(
        "smoke",
        algo="sac",
        env="pointmass",
        num_envs=4,
        hidden=(16, 16),
        learning_starts=64,
        log_every=64,
        total_steps=128,
    )
    trainer = make_trainer(config)
    assert traced(trainer.env) is traced(trainer.eval_env)
    abstract = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    for fn in (trainer.prefill, trainer.train_chunk, trainer.evaluate):
        jax.jit(fn).lower(abstract)
    assert calls == {"reset": 1, "step": 1}


def test_traced_once_passes_outer_info_through_and_checks_its_base():
    """The outer wrappers' info keys bypass the shared jit and come back unchanged; a base must be TracedOnce."""
    env, eval_env = make_pair("pointmass", eap=0.5)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    own = set(traced(env)._own_keys())
    assert {"final_obs", "steps", "redundant_fraction"}.isdisjoint(own)
    nxt = jax.jit(env.step)(state, jnp.full((env.action_size,), 0.3))
    assert set(nxt.info) == set(state.info)
    assert float(nxt.info["steps"]) == 1.0 and float(nxt.info["redundant_fraction"]) > 0.0
    assert "final_obs" not in eval_env.reset(jax.random.PRNGKey(0)).info
    with pytest.raises(ValueError, match="base=PointMass is not allowed"):
        make("pointmass", base=traced(env).env)
    with pytest.raises(ValueError, match="base env fixes the physics"):
        make("ant", base=traced(env), solver_iterations=2)
    with pytest.raises(ValueError, match="auto_reset=False is not allowed"):
        make_pair("pointmass", auto_reset=False)
