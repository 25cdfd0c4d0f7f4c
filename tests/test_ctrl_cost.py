"""Control-cost placement (envs.ctrl_cost): the reward under ctrl_cost_on="u" differs from "y" by exactly the env's
control-cost formula on y minus the same formula on u, with the weights Brax 0.14.2's sources set."""

from __future__ import annotations

import brax.envs
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mnse_jax.envs import build, registry
from mnse_jax.envs.action_wrappers import CtrlCostOnU
from mnse_jax.envs.actuators import apply_actuator
from mnse_jax.envs.ctrl_cost import check_ctrl_cost_on, cost_of, reward_correction

# Read by hand from brax/envs/<env>.py (ctrl_cost_weight defaults) and assets/humanoid.xml (ctrlrange -.4 .4).
WEIGHTS = {"ant": 0.5, "halfcheetah": 0.1, "hopper": 1e-3, "walker2d": 1e-3, "humanoid": 0.1}
HALF_RANGE = {"humanoid": 0.4}


@pytest.mark.parametrize("name", sorted(WEIGHTS))
def test_reward_correction_is_the_env_cost_difference(name: str) -> None:
    """Pure function, weights read from the Brax instance (built, never stepped), against a float64 formula."""
    env = brax.envs.get_environment(name, backend="mjx")
    cost = cost_of(name, env)
    assert cost is not None and cost.weight == WEIGHTS[name]
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, size=(64, env.action_size)).astype(np.float32)
    y = np.asarray(apply_actuator(jnp.asarray(u), 0.4, registry.ENVS[name].actuator), np.float64)
    c = HALF_RANGE.get(name, 1.0)  # symmetric range: the rescaled action is c * a
    expect = WEIGHTS[name] * (np.sum((c * y) ** 2, -1) - np.sum((c * u.astype(np.float64)) ** 2, -1))
    np.testing.assert_allclose(
        reward_correction(jnp.asarray(u), jnp.asarray(y, jnp.float32), cost), expect, rtol=1e-5, atol=1e-6
    )


@pytest.mark.parametrize("name", ["pointmass", "onestep"])
def test_toy_envs_have_no_control_cost_and_accept_the_option(name: str) -> None:
    env = build.make(name, eap=0.4, ctrl_cost_on="u", auto_reset=False)
    assert not isinstance(env.env, CtrlCostOnU)  # EpisodeWrapper(ActuatorWrapper(...)): nothing to move


def test_bad_ctrl_cost_on_raises() -> None:
    with pytest.raises(ValueError, match="ctrl_cost_on='x'"):
        check_ctrl_cost_on("x")
    with pytest.raises(ValueError, match="ctrl_cost_on"):
        build.make("onestep", ctrl_cost_on="a")


@pytest.mark.slow
def test_ant_reward_differs_by_exactly_the_control_cost_difference() -> None:
    """End to end on MJX ant (saturation, eap 0.4): same state and action, same next obs, reward(u) - reward(y) =
    0.5 (|y|^2 - |u|^2)."""
    env_y = build.make("ant", eap=0.4, auto_reset=False)
    env_u = build.make("ant", eap=0.4, auto_reset=False, base=build.traced(env_y), ctrl_cost_on="u")
    state = jax.jit(env_y.reset)(jax.random.PRNGKey(0))
    u = jnp.asarray(np.random.default_rng(1).uniform(-1, 1, size=8), jnp.float32)
    sy, su = jax.jit(env_y.step)(state, u), jax.jit(env_u.step)(state, u)
    np.testing.assert_array_equal(sy.obs, su.obs)
    y = np.clip(np.asarray(u, np.float64) / 0.4, -1, 1)
    expect = 0.5 * (np.sum(y**2) - np.sum(np.asarray(u, np.float64) ** 2))
    np.testing.assert_allclose(float(su.reward - sy.reward), expect, rtol=1e-5)
    np.testing.assert_allclose(float(su.metrics["reward_ctrl"] - sy.metrics["reward_ctrl"]), expect, rtol=1e-5)


@pytest.mark.parametrize("kind", ["saturation", "deadzone"])
def test_the_cost_on_u_uses_the_actuator_output_of_the_step(kind: str) -> None:
    """CtrlCostOnU reads y from the actuator wrapper's step (not a second actuator pass): the reward moves by exactly
    w (|y|^2 - |u|^2) with y the actuator's closed form in float64, under jit and vmap, and the state's info keys are
    those of the stack without it (the output is removed on the way out)."""
    from mnse_jax.envs.action_wrappers import ActuatorWrapper
    from mnse_jax.envs.ctrl_cost import CtrlCost
    from mnse_jax.envs.pointmass import PointMass

    eap, w = 0.4, 0.3
    plain = ActuatorWrapper(PointMass(), kind, eap)
    on_u = CtrlCostOnU(ActuatorWrapper(PointMass(), kind, eap), CtrlCost(w))
    keys = jax.random.split(jax.random.PRNGKey(0), 16)
    state = jax.vmap(plain.reset)(keys)
    u = jnp.asarray(np.random.default_rng(3).uniform(-1, 1, size=(16, 2)), jnp.float32)
    sy, su = jax.jit(jax.vmap(plain.step))(state, u), jax.jit(jax.vmap(on_u.step))(state, u)
    x = np.asarray(u, np.float64) / eap
    if kind == "saturation":
        y = np.clip(x, -1, 1)
    else:
        high = 1 / eap - 1
        y = np.where(np.abs(x) < high, 0.0, x - np.sign(x) * high)
    expect = w * (np.sum(y**2, -1) - np.sum(np.asarray(u, np.float64) ** 2, -1))
    np.testing.assert_allclose(np.asarray(su.reward - sy.reward), expect, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(su.obs, sy.obs)
    assert jax.tree_util.tree_structure(su) == jax.tree_util.tree_structure(sy)
