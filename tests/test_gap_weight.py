"""theta's gap weight (`mnse.gap_weight`): the joint gradient from its two terms against autodiff of the loss, the
Q-only control (w = 0) blind to the gap, the gradient diagnostics against explicit gradients, and the key's checks."""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from batches import random_batch

from mnse_jax.agents.mnse import losses as mnse

M, FLOOR = 20, 0.1


def _problem(seed: int = 0) -> tuple:
    rng = np.random.default_rng(seed)
    theta = jnp.asarray(rng.normal(size=(2, M)) * 0.5, jnp.float32)
    e_p = jnp.asarray(rng.uniform(-0.95, 0.95, size=(64, 2)), jnp.float32)
    e_s = jnp.asarray(rng.uniform(-0.95, 0.95, size=(64, 2)), jnp.float32)
    q_fn = lambda a: -jnp.sum((a - 0.3) ** 2, axis=-1)  # (B,)
    l_fn = lambda a: -jnp.sum(jnp.sin(3.0 * a) ** 2, axis=-1)  # (B,)
    return theta, e_p, e_s, q_fn, l_fn


@pytest.mark.parametrize("jit", [False, True], ids=["eager", "jit"])
@pytest.mark.parametrize("weight", [0.0, 0.5, 1.0, 3.0])
def test_joint_gradient_from_terms_equals_the_loss_gradient(weight: float, jit: bool) -> None:
    """-(g_q + w alpha g_gap) from the two terms equals jax.grad of the weighted joint loss."""
    theta, e_p, e_s, q_fn, l_fn = _problem()
    alpha = jnp.asarray(0.7)
    step = lambda th: mnse.joint_theta_gradient(th, e_p, q_fn, e_s, l_fn, alpha, FLOOR, weight)
    grad, metrics = (jax.jit(step) if jit else step)(theta)
    loss = lambda th: mnse.joint_theta_loss(th, e_p, q_fn, e_s, l_fn, alpha, FLOOR, weight)[0]
    np.testing.assert_allclose(np.asarray(grad), np.asarray(jax.grad(loss)(theta)), rtol=1e-5, atol=1e-7)
    value, parts = mnse.joint_theta_loss(theta, e_p, q_fn, e_s, l_fn, alpha, FLOOR, weight)
    np.testing.assert_allclose(-float(value), float(parts["theta_q"] + weight * alpha * parts["theta_gap"]), rtol=1e-6)
    np.testing.assert_allclose(float(metrics["theta_q"]), float(parts["theta_q"]), rtol=1e-6)


def test_q_only_gradient_ignores_the_gap_and_diagnostics_match_explicit_gradients() -> None:
    """With w = 0 a different gap function leaves the step unchanged; norms and cosine are those of the two
    explicitly differentiated terms (alpha-weighted gap), whatever w is."""
    theta, e_p, e_s, q_fn, l_fn = _problem(1)
    alpha = jnp.asarray(0.3)
    other = lambda a: -jnp.sum(jnp.cos(5.0 * a) ** 2, axis=-1)
    grads = {}
    for name, fn in (("sin", l_fn), ("cos", other)):
        grads[name], metrics = mnse.joint_theta_gradient(theta, e_p, q_fn, e_s, fn, alpha, FLOOR, 0.0)
        g_q = jax.grad(lambda th: jnp.mean(q_fn(mnse.action_map.forward(th, e_p, FLOOR))))(theta)
        g_gap = alpha * jax.grad(lambda th, fn=fn: jnp.mean(fn(mnse.action_map.forward(th, e_s, FLOOR))))(theta)
        np.testing.assert_allclose(float(metrics["theta_grad_q_norm"]), float(jnp.linalg.norm(g_q)), rtol=1e-5)
        np.testing.assert_allclose(float(metrics["theta_grad_gap_norm"]), float(jnp.linalg.norm(g_gap)), rtol=1e-5)
        cos = float(jnp.vdot(g_q, g_gap) / (jnp.linalg.norm(g_q) * jnp.linalg.norm(g_gap)))
        np.testing.assert_allclose(float(metrics["theta_grad_cosine"]), cos, atol=1e-5)
        np.testing.assert_allclose(np.asarray(grads[name]), -np.asarray(g_q), rtol=1e-5, atol=1e-8)
    np.testing.assert_array_equal(np.asarray(grads["sin"]), np.asarray(grads["cos"]))


def test_cosine_is_zero_when_a_term_has_no_gradient() -> None:
    theta, e_p, e_s, q_fn, _ = _problem(2)
    flat = lambda a: jnp.zeros(a.shape[0])
    _, metrics = mnse.joint_theta_gradient(theta, e_p, q_fn, e_s, flat, jnp.asarray(1.0), FLOOR, 1.0)
    assert float(metrics["theta_grad_gap_norm"]) == 0.0
    assert float(metrics["theta_grad_cosine"]) == 0.0


def test_gap_weight_key_is_validated() -> None:
    from mnse_jax.config import ConfigError, TrainConfig

    with pytest.raises(ConfigError, match=re.escape("mnse.gap_weight=-0.5 is out of range; allowed: 0 <= value")):
        TrainConfig.from_preset("smoke", algo="mnse", **{"mnse.gap_weight": -0.5})
    with pytest.raises(ConfigError, match=re.escape("mnse.gap_weight=0.0 does not fit mnse.objective='paper'")):
        TrainConfig.from_preset("smoke", algo="mnse", **{"mnse.gap_weight": 0.0, "mnse.objective": "paper"})
    assert TrainConfig.from_preset("smoke", algo="mnse", **{"mnse.gap_weight": 0.0}).mnse.gap_weight == 0.0


def test_q_only_agent_update_logs_the_gradient_terms_and_moves_theta() -> None:
    """The agent with w = 0: theta moves (the Q term), the gap term's gradient is still measured."""
    from mnse_jax.agents.mnse.agent import make_agent
    from mnse_jax.config import TrainConfig

    config = TrainConfig.from_preset(
        "smoke", env="pointmass", algo="mnse", hidden=(16,), **{"mnse.inverse_hidden": (16,), "mnse.gap_weight": 0.0}
    )
    agent = make_agent(config, 3, 2)
    state = agent.init(jax.random.PRNGKey(0))
    batch = random_batch(32, 3, 2)
    new, metrics = jax.jit(agent.update)(state, batch, jax.random.PRNGKey(3))
    for key in ("theta_grad_q_norm", "theta_grad_gap_norm", "theta_grad_cosine"):
        assert np.isfinite(float(metrics[key])), key
    assert float(metrics["theta_grad_gap_norm"]) > 0.0
    assert float(jnp.max(jnp.abs(new.theta - state.theta))) > 0.0
