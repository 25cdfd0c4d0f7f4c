"""theta's objectives as named parts (agents.mnse.objectives): one table entry per allowed (objective, estimator),
one signature, and the pathwise gap's shared chain rule against the direct pathwise loss through the forward model."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from batches import random_batch

from mnse_jax.agents.mnse import action_map
from mnse_jax.agents.mnse.config import THETA_ESTIMATORS
from mnse_jax.agents.mnse.losses import pathwise_theta_loss, residual_next_state
from mnse_jax.agents.mnse.objectives import THETA_OBJECTIVES, ThetaInputs, inverse_fit, theta_objective
from mnse_jax.config import ConfigError, TrainConfig

OBS, ACT, B = 4, 2, 16


def _config(**keys: object) -> TrainConfig:
    keys = {"hidden": (16,), "mnse.inverse_hidden": (16,), "mnse.mapping_bins": 5, "mnse.inverse_bins": 6, **keys}
    return TrainConfig.from_preset("smoke", algo="mnse", env="onestep", **keys)


def test_the_table_has_one_entry_per_allowed_pair() -> None:
    """Every (objective, estimator) that the configuration accepts has an objective, and no other pair has one."""
    for objective, estimator in itertools.product(("paper", "joint"), THETA_ESTIMATORS):
        try:
            config = _config(**{"mnse.objective": objective, "mnse.theta_estimator": estimator})
        except ConfigError:
            assert (objective, estimator) not in THETA_OBJECTIVES
            continue
        assert theta_objective(config.mnse) is THETA_OBJECTIVES[(objective, estimator)]
    bad = _config().mnse
    object.__setattr__(bad, "theta_estimator", "paper")  # a pair validation would refuse
    with pytest.raises(ValueError, match=r"\('joint', 'paper'\) is not allowed; allowed: "):
        theta_objective(bad)


def _inputs(keys: dict) -> tuple:
    """A built agent's parts, a non-identity theta, and every objective's inputs after this update's model steps."""
    from mnse_jax.agents.mnse.agent import make_agent

    config = _config(**keys)
    agent = make_agent(config, OBS, ACT)
    state = agent.init(jax.random.PRNGKey(0))
    parts, steps = agent.update.args
    theta = jnp.asarray(np.random.default_rng(0).normal(size=(ACT, 5)), jnp.float32)
    batch = random_batch(B, OBS, ACT, seed=4)
    fit = inverse_fit(parts.mnse, theta, batch, parts.floor)
    logits = parts.inverse_apply(state.inverse, batch.obs, batch.next_obs)
    model = getattr(state, "model", None)
    x = ThetaInputs(batch, fit.e, fit.pinv_fn(logits, fit.e), fit.pinv_fn, state.sac, state.inverse, model, jnp.ones(2))
    return parts, steps, theta, x


@pytest.mark.parametrize("pair", list(THETA_OBJECTIVES), ids=str)
def test_every_objective_takes_the_same_inputs_and_returns_a_gradient_of_thetas_shape(pair: tuple) -> None:
    parts, _, theta, x = _inputs({"mnse.objective": pair[0], "mnse.theta_estimator": pair[1]})
    x = x._replace(key=jax.random.PRNGKey(5))
    grad, metrics = THETA_OBJECTIVES[pair].grad(parts, theta, x)
    assert grad.shape == theta.shape and bool(jnp.all(jnp.isfinite(grad))) and float(jnp.linalg.norm(grad)) > 0
    assert isinstance(metrics, dict) and ("theta_q" in metrics) == (pair[0] == "joint")


@pytest.mark.parametrize("target", ["stored", "applied"])
def test_the_pathwise_gap_equals_the_pathwise_loss_through_the_residual_model(target: str) -> None:
    """objective=paper, estimator=model: the gradient by the chain rule at the batch (s'(f_theta(e)) = s'_t) equals
    autodiff of -mean log p_inv(e | s, s' + g(s, f_theta(e)) - g(s, a_t)) (losses.pathwise_theta_loss) at a
    non-identity theta, to float tolerance."""
    keys = {"mnse.objective": "paper", "mnse.theta_estimator": "model", "mnse.inverse_target": target}
    parts, _, theta, x = _inputs(keys)
    b = x.batch
    np.testing.assert_allclose(action_map.forward(theta, x.e, parts.floor), b.action, atol=2e-6)  # the premise

    def log_pinv_of_action(a: jax.Array) -> jax.Array:
        s_next = residual_next_state(lambda u: parts.model_apply(x.model, b.obs, u), a, b.action, b.next_obs)
        return x.pinv_fn(parts.inverse_apply(x.inverse, b.obs, s_next), x.e)

    want = jax.grad(pathwise_theta_loss)(theta, x.e, log_pinv_of_action, None, parts.floor)
    got, _ = THETA_OBJECTIVES[("paper", "model")].grad(parts, theta, x)
    assert float(jnp.linalg.norm(want)) > 1e-4
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-6)
