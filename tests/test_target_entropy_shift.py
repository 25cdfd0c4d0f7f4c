"""Noise-matched SAC (`sac.target_entropy_shift=actuator`): the shift from the oracle map's slope against finite
differences of the map, the target the temperature loss uses, and the key's one-line errors."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import jax
import numpy as np
import pytest
from batches import random_batch

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.envs.actuators import oracle_log_slope, oracle_map, redundant_mask


@pytest.mark.parametrize("kind", ["saturation", "deadzone"])
@pytest.mark.parametrize("eap", [0.2, 0.4, 0.9])
def test_log_slope_is_the_oracle_maps_numerical_slope_on_the_effective_range(kind: str, eap: float) -> None:
    """Central differences of oracle_map (float64) at points of the policy range whose image is effective."""
    jax.config.update("jax_enable_x64", True)
    try:
        e = np.array([-0.83, -0.4, -0.05, 0.12, 0.5, 0.9])
        h = 1e-6
        slope = (np.asarray(oracle_map(e + h, eap, kind)) - np.asarray(oracle_map(e - h, eap, kind))) / (2 * h)
        assert not np.any(np.asarray(redundant_mask(oracle_map(e, eap, kind), eap, kind)))
        np.testing.assert_allclose(np.log(slope), oracle_log_slope(eap, kind), rtol=1e-6)
    finally:
        jax.config.update("jax_enable_x64", False)
    assert oracle_log_slope(eap, "none") == 0.0


def _sac(**keys) -> TrainConfig:
    return TrainConfig.from_preset("smoke", algo="sac", **keys)


def test_ant_at_eap_04_targets_minus_15_33_in_the_temperature_loss() -> None:
    """-8 + 8 ln 0.4 = -15.33 for ant; the built agent's alpha loss is -alpha (mean log pi + target)."""
    from mnse_jax.agents.sac.agent import make_agent
    from mnse_jax.agents.sac.config import actuator_log_slope

    config = _sac(env="ant", actuator="saturation", eap=0.4, hidden=(16,), **{"sac.target_entropy_shift": "actuator"})
    target = config.sac.target_entropy_for(8, actuator_log_slope(config))
    np.testing.assert_allclose(target, -8.0 + 8.0 * np.log(0.4), rtol=1e-12)
    assert round(target, 2) == -15.33
    assert _sac(env="ant", actuator="saturation", eap=0.4).sac.target_entropy_for(8, np.log(0.4)) == -8.0
    shifted = _sac(
        env="ant",
        actuator="saturation",
        eap=0.4,
        **{"sac.target_entropy": -4.0, "sac.target_entropy_shift": "actuator"},
    )
    np.testing.assert_allclose(shifted.sac.target_entropy_for(8, actuator_log_slope(shifted)), -4.0 + 8 * np.log(0.4))
    agent = make_agent(config, 5, 8)
    batch = random_batch(16, 5, 8, seed=0, inner=False)
    _, m = jax.jit(agent.update)(agent.init(jax.random.PRNGKey(0)), batch, jax.random.PRNGKey(1))
    used = float(m["entropy"]) - float(m["alpha_loss"]) / float(m["alpha"])  # alpha_loss = -alpha (-H + target)
    np.testing.assert_allclose(used, target, rtol=1e-4)


def test_dead_zone_shift_and_wrong_values_are_one_line_config_errors() -> None:
    config = _sac(env="hopper", actuator="deadzone", eap=0.2, **{"sac.target_entropy_shift": "actuator"})
    from mnse_jax.agents.sac.config import actuator_log_slope

    np.testing.assert_allclose(actuator_log_slope(config), np.log(0.2))
    with pytest.raises(
        ConfigError, match=re.escape("sac.target_entropy_shift='oracle' is not allowed; allowed: none, actuator")
    ):
        _sac(**{"sac.target_entropy_shift": "oracle"})
    with pytest.raises(ConfigError, match=r"^sac\.target_entropy_shift='actuator' needs an actuator nonlinearity"):
        _sac(env="pointmass", actuator="none", **{"sac.target_entropy_shift": "actuator"})
    with pytest.raises(ConfigError, match=r"^sac\.target_entropy_shift='actuator' does not fit an eaps sweep"):
        _sac(env="pointmass", actuator="saturation", eaps=(0.2, 0.4), **{"sac.target_entropy_shift": "actuator"})


def test_wrong_value_on_the_command_line_exits_2_with_one_line() -> None:
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run(
        [sys.executable, "-m", "mnse_jax.train", "algo=sac", "sac.target_entropy_shift=ln"],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "sac.target_entropy_shift='ln' is not allowed; allowed: none, actuator" in lines[0]


def test_sac_noise_is_a_named_method_of_the_saturation_experiment() -> None:
    from experiments.mnse_saturation import CONFIGS, config_args
    from mnse_jax.config.cli import parse_args

    assert "ant_u_sac_noise" in CONFIGS
    config = parse_args(config_args("ant_u_sac_noise", 2, 50_000))
    assert (config.algo, config.sac.target_entropy_shift, config.eap) == ("sac", "actuator", 0.4)
