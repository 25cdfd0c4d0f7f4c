"""Replay buffer and observation normalization."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mnse_jax.core import buffer as buffer_lib
from mnse_jax.core import normalization


def items(start: int, n: int) -> dict[str, jax.Array]:
    ids = jnp.arange(start, start + n, dtype=jnp.float32)
    return {"x": jnp.stack([ids, -ids], axis=-1), "id": ids}


@pytest.mark.parametrize("jit", [False, True])
def test_wraparound_overwrites_oldest(jit):
    add = jax.jit(buffer_lib.add) if jit else buffer_lib.add
    buf = buffer_lib.init({"x": jnp.zeros(2), "id": jnp.zeros(())}, capacity=5)
    buf = add(buf, items(0, 3))
    assert int(buf.size) == 3 and int(buf.position) == 3
    buf = add(buf, items(3, 3))  # rows 3, 4, then wraps to row 0
    assert int(buf.size) == 5 and int(buf.position) == 1
    np.testing.assert_array_equal(buf.data["id"], [5, 1, 2, 3, 4])
    np.testing.assert_array_equal(buf.data["x"][:, 1], -np.asarray([5, 1, 2, 3, 4]))
    buf = add(buf, items(6, 5))  # a full lap
    np.testing.assert_array_equal(buf.data["id"], [10, 6, 7, 8, 9])
    assert int(buf.position) == 1


def test_sample_only_from_filled_rows():
    buf = buffer_lib.init({"x": jnp.zeros(2), "id": jnp.zeros(())}, capacity=100)
    buf = buffer_lib.add(buf, items(0, 7))
    batch = jax.jit(buffer_lib.sample, static_argnums=2)(buf, jax.random.PRNGKey(0), 512)
    ids = np.asarray(batch["id"])
    assert ids.shape == (512,) and set(ids.tolist()) == set(range(7))
    np.testing.assert_array_equal(batch["x"][:, 0], ids)


@pytest.mark.perf
def test_add_is_in_place_in_compiled_program():
    """The insert lowers to one scatter (no full-buffer copy such as a concatenate or a roll of 1000 rows)."""
    buf = buffer_lib.init({"x": jnp.zeros(2), "id": jnp.zeros(())}, capacity=1000)
    hlo = jax.jit(buffer_lib.add, donate_argnums=0).lower(buf, items(0, 8)).as_text()
    assert hlo.count('"stablehlo.scatter"(') == 1
    full = [line for line in hlo.splitlines() if "tensor<1000x3xf32>" in line.split("->")[-1]]
    assert not any("concatenate" in line or "slice" in line for line in full), full


def test_rows_pack_every_field_and_restore_dtypes():
    """One row per item; fields come back in their shapes and dtypes, with leading axes (e.g. vmapped seeds)."""
    example = {"a": jnp.zeros((2, 3)), "n": jnp.zeros((), jnp.int32), "b": jnp.zeros(())}
    buf = buffer_lib.init(example, capacity=4)
    assert buf.rows.shape == (4, 8) and buf.rows.dtype == jnp.float32
    batch = {"a": jnp.arange(12.0).reshape(2, 2, 3), "n": jnp.array([7, 9], jnp.int32), "b": jnp.array([0.5, 1.5])}
    buf = jax.jit(buffer_lib.add)(buf, batch)
    out = buffer_lib.sample(buf, jax.random.PRNGKey(1), 16)
    assert out["n"].dtype == jnp.int32 and out["a"].shape == (16, 2, 3)
    for i in range(16):  # every sampled item is one of the two stored ones, whole
        j = 0 if int(out["n"][i]) == 7 else 1
        np.testing.assert_array_equal(out["a"][i], batch["a"][j])
        assert float(out["b"][i]) == float(batch["b"][j])
    stacked = jax.vmap(lambda _: buf)(jnp.arange(3))  # (3, capacity, width) rows unpack with the seed axis
    assert stacked.data["a"].shape == (3, 4, 2, 3)
    with pytest.raises(ValueError, match="no array fields"):
        buffer_lib.init({}, capacity=4)


def test_bad_capacity_and_oversized_batch():
    with pytest.raises(ValueError, match="capacity=0"):
        buffer_lib.init({"x": jnp.zeros(2)}, capacity=0)
    buf = buffer_lib.init({"x": jnp.zeros(2), "id": jnp.zeros(())}, capacity=2)
    with pytest.raises(ValueError, match="does not fit"):
        buffer_lib.add(buf, items(0, 3))


def test_running_stats_match_numpy_over_batches():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(300, 4)).astype(np.float32)
    stats = normalization.init(4)
    np.testing.assert_array_equal(normalization.normalize(stats, jnp.asarray(data[:2])), data[:2])
    for chunk in np.split(data, [10, 150, 151]):
        stats = jax.jit(normalization.update)(stats, jnp.asarray(chunk))
    np.testing.assert_allclose(stats.mean, data.mean(0), rtol=1e-5)
    np.testing.assert_allclose(stats.std, data.std(0), rtol=1e-4)
    normalized = normalization.normalize(stats, jnp.asarray(data))
    np.testing.assert_allclose(np.asarray(normalized).mean(0), 0.0, atol=1e-4)
    np.testing.assert_array_equal(normalization.normalize(stats, jnp.asarray(data), enabled=False), data)
