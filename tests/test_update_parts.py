"""The per-part cost analysis of an update (benchmarks.update_parts), its repeat counter and the CPU profile's sums."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import pytest

from benchmarks import cpu_profile, repeats, update_parts
from mnse_jax import TrainConfig

SAC_PARTS = {"critic", "actor", "alpha", "target", "measures"}
MNSE_PARTS = SAC_PARTS | {"inverse", "model", "theta", "diagnostics"}


def test_repeats_counts_an_exact_repeat_and_its_closed_form_flops():
    x, w, v = jnp.ones((5, 3)), jnp.ones((3, 4)), jnp.ones((3, 4))
    twice = jax.jit(lambda x, w: x @ w)  # a nested jaxpr, inlined: its second call is the same product
    out = repeats.dot_products(lambda x, w, v: twice(x, w) + twice(x, w) + x @ v, x, w, v, names={(3, 4): "net/k"})
    assert out["net/k"]["dots"] == 3
    assert out["net/k"]["flops"] == 3 * 2 * 5 * 3 * 4
    assert out["net/k"]["repeats"] == 1  # x @ v has other inputs: not a repeat
    assert out["net/k"]["repeat_flops"] == 2 * 5 * 3 * 4


def test_repeats_names_kernels_and_labels_weight_gradients_by_their_shape():
    params = {"net": {"params": {"Dense_0": {"kernel": jnp.ones((3, 4)), "bias": jnp.ones(4)}}}}
    names = repeats.kernel_names(params)
    assert names == {(3, 4): "net/Dense_0"}
    x = jnp.ones((5, 3))
    grad = jax.grad(lambda w: jnp.sum(x @ w))
    out = repeats.dot_products(grad, jnp.ones((3, 4)), names=names)
    assert out["net/Dense_0"]["dots"] >= 1 and "other" not in out


def test_update_parts_at_tiny_sizes_add_up_to_the_fused_update(tmp_path, capsys):
    args = ["--algos", "sac,mnse", "--obs", "4", "--act", "2", "--batch", "8", "--hidden", "16", "--out", str(tmp_path)]
    record = update_parts.main(args)
    sac, mnse = record["algos"]["sac"], record["algos"]["mnse"]
    assert set(sac["parts"]) == SAC_PARTS and set(mnse["parts"]) == MNSE_PARTS
    for r in (sac, mnse):
        assert all(p["flops"] > 0 for p in r["parts"].values())
        total = sum(p["flops"] for p in r["parts"].values())
        assert r["sum_of_parts"]["flops"] == pytest.approx(total)
        assert sum(p["flops_share"] for p in r["parts"].values()) == pytest.approx(1.0)
        # the fused update is the parts in one program: XLA may share across them, but adds nothing
        assert 0.5 * total <= r["fused"]["flops"] <= 1.05 * total
    assert mnse["fused"]["flops"] > 1.5 * sac["fused"]["flops"]  # MNSE's two models and theta's step
    assert {"critic/Dense_0", "inverse/Dense_0"} <= set(mnse["dot_products"])
    written = json.loads((tmp_path / "update_parts.json").read_text())
    assert written["provenance"]["command"] == "python -m benchmarks.update_parts " + " ".join(args)
    assert "theta" in capsys.readouterr().out


@pytest.mark.parametrize("algos", ["ppo", "sac,td3", ""])
def test_update_parts_rejects_other_algos_with_usage_status(tmp_path, algos, capsys):
    with pytest.raises(SystemExit) as exc:
        update_parts.main(["--algos", algos, "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "allowed are comma-separated entries of sac and mnse" in capsys.readouterr().err


def test_cpu_profile_summary_spreads_evaluation_and_host_over_their_vector_steps():
    config = TrainConfig.from_preset("fast", env="pointmass", num_envs=8, seeds=1)
    times = {"physics": [1.0, 3.0, 2.0], "act": [0.5], "insert": [0.5], "sample": [1.0], "update": [5.0]}
    times |= {"evaluate": [100.0], "host": [2.0], "chunk": [36.0], "update_xnnpack": [2.5]}
    r = cpu_profile.summary(times, config, table_log=100, table_eval=1000)
    step = r["seconds_per_vector_step"]
    assert step["physics"] == 2.0  # the median
    assert step["evaluate"] == pytest.approx(100.0 / 125)  # one evaluation per 1000 / 8 vector steps
    assert step["host"] == pytest.approx(2.0 / 12.5)
    assert step["update_only"] == pytest.approx(4.0)
    assert step["chunk"] == pytest.approx(36.0 / cpu_profile.CHUNK_STEPS)
    assert r["pieces_sum_s"] == pytest.approx(2.0 + 0.5 + 0.5 + 1.0 + 4.0 + 0.8 + 0.16)
    assert sum(r["share_of_vector_step"].values()) == pytest.approx(1.0)
    assert r["chunk_over_pieces"] == pytest.approx(9.0 / 8.0)
    assert r["update_xnnpack_over_update"] == pytest.approx(0.5)


def test_cpu_profile_rejects_an_unknown_variant_with_usage_status(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cpu_profile.main(["--variant", "fastest", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "--variant='fastest': allowed are unroll4" in capsys.readouterr().err
