"""Checks that need an accelerator (skipped on CPU machines by tests/conftest.py)."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from mnse_jax.config import TrainConfig
from mnse_jax.runner.loop import run


@pytest.mark.gpu
@pytest.mark.parametrize("algo", ["sac", "mnse"])
def test_mjx_ant_trains_on_the_accelerator_and_resumes(tmp_path, algo):
    """A short MJX ant run with two vmapped seeds on the GPU; resuming reproduces the uninterrupted run."""
    config = TrainConfig.from_preset(
        "fast",
        env="ant",
        actuator="saturation",
        eap=0.4,
        algo=algo,
        seeds=2,
        total_steps=30_000,
        learning_starts=5_000,
        log_every=5_000,
        eval_every=10_000,
        eval_episodes=8,
        progress=False,
    )
    full = run(config, run_dir=tmp_path / "full")
    assert jax.tree.leaves(full.state)[0].devices().pop().platform != "cpu"
    run(config, run_dir=tmp_path / "split", max_chunks=2)
    resumed = run(config.replace(resume=str(tmp_path / "split")))
    for a, b in zip(jax.tree.leaves(full.state), jax.tree.leaves(resumed.state), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
