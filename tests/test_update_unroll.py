"""TrainConfig.update_unroll: unrolling the compiled update loop changes its structure, never its results."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.training import make_trainer

# 8 envs x 0.5 updates per step = 4 updates per vector step: not a multiple of 3, so unroll=3 leaves a remainder.
TINY = dict(
    algo="sac",
    env="pointmass",
    num_envs=8,
    updates_per_step=0.5,
    hidden=(32, 32),
    batch_size=32,
    learning_starts=64,
    log_every=24,
    total_steps=400,
)


def config(unroll: int) -> TrainConfig:
    return TrainConfig.from_preset("smoke", **TINY, update_unroll=unroll)


def test_update_unroll_gives_the_same_agent_and_update_count():
    config1, config3 = config(1), config(3)
    assert config1.updates_per_vector_step == config3.updates_per_vector_step == 4
    plain_trainer, unrolled_trainer = make_trainer(config1), make_trainer(config3)
    # Both chunks start from one prefilled state (the state's structure does not depend on the unroll).
    before = jax.jit(plain_trainer.prefill)(jax.jit(plain_trainer.init)(jax.random.PRNGKey(0)))
    plain, plain_metrics = jax.jit(plain_trainer.train_chunk)(before)
    unrolled, unrolled_metrics = jax.jit(unrolled_trainer.train_chunk)(before)
    expected_updates = int(before.updates) + config1.steps_per_chunk * 4
    assert int(plain.updates) == int(unrolled.updates) == expected_updates
    assert int(plain.env_steps) == int(unrolled.env_steps)
    leaves_before = jax.tree.leaves(before.agent)
    leaves_plain, leaves_unrolled = jax.tree.leaves(plain.agent), jax.tree.leaves(unrolled.agent)
    assert len(leaves_plain) == len(leaves_unrolled) == len(leaves_before)
    # The chunk did train (else equal parameters would prove nothing) ...
    assert any(not np.allclose(np.asarray(b), np.asarray(p)) for b, p in zip(leaves_before, leaves_plain, strict=True))
    # ... and the unrolled loop trained to the same parameters, optimizer state and temperature.
    for p, u in zip(leaves_plain, leaves_unrolled, strict=True):
        np.testing.assert_allclose(np.asarray(u), np.asarray(p), rtol=1e-4, atol=1e-5)
    for name in ("critic_loss", "actor_loss", "alpha"):
        np.testing.assert_allclose(unrolled_metrics[name], plain_metrics[name], rtol=1e-4, atol=1e-5, err_msg=name)


@pytest.mark.parametrize("bad", [0, -2])
def test_update_unroll_below_one_is_a_config_error(bad):
    with pytest.raises(ConfigError, match=f"update_unroll={bad}"):
        config(bad)
    with pytest.raises(ConfigError, match=f"update_unroll={bad}"):
        TrainConfig.from_preset("smoke", **TINY).replace(update_unroll=bad)
