"""`critic_layer_norm` (off: the critics exactly as before; on: LayerNorm before each hidden activation) and
`preset=throughput` (fits sac and mnse; its seeds still vmap, at CPU size)."""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.core.networks import TwinQ
from mnse_jax.runner.loop import run


class MLP(nn.Module):  # networks.MLP before critic_layer_norm (898b584)
    hidden: Sequence[int]
    out: int

    @nn.compact
    def __call__(self, x):
        for width in self.hidden:
            x = nn.relu(nn.Dense(width, kernel_init=nn.initializers.lecun_uniform())(x))
        return nn.Dense(self.out, kernel_init=nn.initializers.lecun_uniform())(x)


class _OldTwinQ(nn.Module):
    @nn.compact
    def __call__(self, obs, action):
        critics = nn.vmap(
            MLP, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None, out_axes=0, axis_size=2
        )
        return critics((32, 32), 1)(jnp.concatenate([obs, action], axis=-1))[..., 0]


def _inputs():
    obs, act = jax.random.normal(jax.random.PRNGKey(1), (5, 7)), jax.random.normal(jax.random.PRNGKey(2), (5, 3))
    return jax.random.PRNGKey(0), obs, act


def test_layer_norm_off_is_bitwise_the_old_critic():
    key, obs, act = _inputs()
    old, new = _OldTwinQ().init(key, obs, act), TwinQ((32, 32)).init(key, obs, act)
    assert jax.tree.structure(old) == jax.tree.structure(new)
    for a, b in zip(jax.tree.leaves(old), jax.tree.leaves(new), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(_OldTwinQ().apply(old, obs, act), TwinQ((32, 32)).apply(new, obs, act))


def test_layer_norm_on_normalizes_before_each_activation():
    key, obs, act = _inputs()
    net = TwinQ((32, 32), layer_norm=True)
    params = net.init(key, obs, act)["params"]["VmapMLP_0"]
    assert sorted(params) == ["Dense_0", "Dense_1", "Dense_2", "LayerNorm_0", "LayerNorm_1"]
    x = jnp.concatenate([obs, act], axis=-1)
    for c in range(2):
        p = jax.tree.map(lambda leaf, c=c: leaf[c], params)
        h = x
        for i in range(2):
            h = h @ p[f"Dense_{i}"]["kernel"] + p[f"Dense_{i}"]["bias"]
            h = nn.relu(nn.LayerNorm().apply({"params": p[f"LayerNorm_{i}"]}, h))
        q = (h @ p["Dense_2"]["kernel"] + p["Dense_2"]["bias"])[..., 0]
        np.testing.assert_allclose(net.apply({"params": {"VmapMLP_0": params}}, obs, act)[c], q, rtol=1e-5, atol=1e-5)


def test_throughput_preset_fits_sac_and_mnse_only():
    config = TrainConfig.from_preset("throughput", algo="sac")
    assert (config.num_envs, config.batch_size, config.updates_per_vector_step) == (1024, 8192, 4)
    assert config.critic_layer_norm and config.gamma == 0.97 and config.sac.init_alpha == 0.001
    assert TrainConfig.from_preset("throughput", algo="mnse").critic_layer_norm
    assert not TrainConfig.from_preset("fast", algo="sac").critic_layer_norm
    with pytest.raises(ConfigError, match="does not fit"):
        TrainConfig.from_preset("throughput", algo="td3")


def test_seeds_vmap_with_the_scaled_down_preset(tmp_path):
    small = {"num_envs": 16, "batch_size": 64, "updates_per_step": 0.125, "learning_starts": 256}
    small |= {"hidden": (32, 32), "episode_length": 50, "log_every": 800, "eval_every": 800, "total_steps": 2000}
    config = TrainConfig.from_preset(
        "throughput", algo="mnse", env="pointmass", seeds=2, progress=False, compile_cache=None, **small
    )
    result = run(config, run_dir=tmp_path / "r", max_chunks=1)
    q = result.state.agent.sac.q if hasattr(result.state.agent, "sac") else result.state.agent.q
    scale = q["params"]["VmapMLP_0"]["LayerNorm_0"]["scale"]
    assert scale.shape[:2] == (2, 2)  # (seeds, critics, width)
    assert not np.allclose(
        q["params"]["VmapMLP_0"]["Dense_0"]["kernel"][0], q["params"]["VmapMLP_0"]["Dense_0"]["kernel"][1]
    )
