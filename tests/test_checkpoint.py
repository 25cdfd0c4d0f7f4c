"""Checkpointer (bitwise round trips, retention, atomicity, validation); GracefulInterrupt (Ctrl-C)."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from brax.envs.base import State as BraxState
from flax import struct
from orbax.checkpoint._src.path import atomicity

from mnse_jax.runner.checkpoint import Checkpointer
from mnse_jax.runner.interrupt import GracefulInterrupt

K = 2  # vmapped seeds: every leaf has a leading K axis


@struct.dataclass
class TrainState:
    """Mimics the trainer state: params, optimiser, replay buffer, env state, keys, counters."""

    params: Any
    opt_state: optax.OptState
    buffer: jax.Array  # (K, rows, 30)
    env: BraxState
    key: jax.Array  # raw uint32 (K, 2)
    typed_key: jax.Array  # typed key<fry> (K,)
    step: jax.Array  # int32 (K,)
    flags: jax.Array  # bool (K, 4)
    half: jax.Array  # bfloat16 (K, 3)
    aux: Any  # empty nodes: None and ()


@jax.jit
@jax.vmap
def _init_params_and_opt(k: jax.Array) -> tuple[Any, optax.OptState]:
    """Flax params and an adam state after one update (non-trivial mu / nu / count), per seed."""
    params = nn.Dense(5).init(k, jnp.zeros((1, 3)))
    opt = optax.adam(1e-3)
    opt_state = opt.init(params)
    grads = jax.tree.map(jnp.ones_like, params)
    _, opt_state = opt.update(grads, opt_state, params)
    return params, opt_state


def make_state(rows: int = 8, seed: int = 0) -> TrainState:
    """A K-seed state with special float values (NaN, -0.0, inf) so that bitwise equality is meaningful."""
    keys = jax.random.split(jax.random.PRNGKey(seed), K)  # (K, 2) uint32
    params, opt_state = _init_params_and_opt(keys)
    rng = np.random.default_rng(seed)
    buf = rng.standard_normal((K, rows, 30), dtype=np.float32)
    buf[0, 0, :4] = [np.nan, -0.0, np.inf, -np.inf]
    env = BraxState(
        pipeline_state={"q": jnp.asarray(rng.standard_normal((K, 7)), jnp.float32)},
        obs=jnp.asarray(rng.standard_normal((K, 17)), jnp.float32),
        reward=jnp.asarray(rng.standard_normal(K), jnp.float32),
        done=jnp.zeros(K),
        metrics={"reward_forward": jnp.arange(K, dtype=jnp.float32)},
        info={
            "truncation": jnp.ones(K),
            "steps": jnp.arange(K, dtype=jnp.int32) + 7,
            "first_obs": jnp.full((K, 17), 0.5),
        },
    )
    return TrainState(
        params=params,
        opt_state=opt_state,
        buffer=jnp.asarray(buf),
        env=env,
        key=jax.random.split(jax.random.PRNGKey(seed + 1), K),
        typed_key=jax.random.split(jax.random.key(seed + 2), K),
        step=jnp.array([3, 2**31 - 1], dtype=jnp.int32),
        flags=jnp.asarray(rng.random((K, 4)) > 0.5),
        half=jnp.asarray(rng.standard_normal((K, 3)), jnp.bfloat16),
        aux={"none": None, "empty": ()},
    )


def _raw(x: Any) -> np.ndarray:
    """Host bytes view of a leaf; typed keys via their key data."""
    if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
        return np.asarray(jax.random.key_data(x))
    return np.asarray(x)


def assert_bitwise_equal(a: Any, b: Any) -> None:
    """Same tree structure, and every leaf has the same dtype, shape and bytes."""
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        assert x.dtype == y.dtype
        assert x.shape == y.shape
        assert _raw(x).tobytes() == _raw(y).tobytes()


def test_make_state_is_discriminating() -> None:
    """Sanity: the comparison detects a -0.0 -> +0.0 change, which == would not (so it can fail)."""
    s = make_state()
    assert_bitwise_equal(s, s)
    flipped = s.replace(buffer=s.buffer.at[0, 0, 1].set(0.0))  # -0.0 -> +0.0 compares equal with ==
    with pytest.raises(AssertionError):
        assert_bitwise_equal(s, flipped)


@pytest.mark.parametrize("template", ["eval_shape", "concrete"])
def test_round_trip_bitwise_large_buffer(tmp_path: Path, template: str) -> None:
    state = make_state(rows=100_000)
    with Checkpointer(tmp_path / "ckpt") as ck:
        ck.save(10, state, metadata={"env_steps": np.int64(10), "alpha": jnp.float32(0.25)})
    abstract = jax.eval_shape(lambda: make_state(rows=100_000)) if template == "eval_shape" else make_state(100_000, 9)
    with Checkpointer(tmp_path / "ckpt") as ck:  # fresh process-like reopen
        assert ck.latest_step() == 10
        restored = ck.restore(None, abstract)
        assert ck.metadata(10) == {"env_steps": 10, "alpha": 0.25}
    assert isinstance(restored, TrainState)
    assert isinstance(restored.env, BraxState)
    assert set(restored.env.info) == {"truncation", "steps", "first_obs"}
    assert_bitwise_equal(restored, state)
    assert jax.random.key_impl(restored.typed_key) == jax.random.key_impl(state.typed_key)
    # Restored keys drive randomness identically (behaviour, not only bytes).
    np.testing.assert_array_equal(
        jax.vmap(lambda k: jax.random.normal(k, (3,)))(restored.typed_key),
        jax.vmap(lambda k: jax.random.normal(k, (3,)))(state.typed_key),
    )


@pytest.mark.parametrize("jit", [False, True])
def test_restored_state_works_in_jitted_update(tmp_path: Path, jit: bool) -> None:
    """A restored optax state continues training exactly like the original."""
    state = make_state()
    opt = optax.adam(1e-3)

    def update(s: TrainState) -> Any:
        grads = jax.tree.map(lambda p: 0.5 * jnp.ones_like(p), s.params)
        upd, _ = jax.vmap(opt.update)(grads, s.opt_state, s.params)
        return optax.apply_updates(s.params, upd)

    fn = jax.jit(update) if jit else update
    with Checkpointer(tmp_path) as ck:
        ck.save(1, state)
        restored = ck.restore(1, jax.eval_shape(make_state))
    assert_bitwise_equal(fn(restored), fn(state))


def test_max_to_keep_and_latest_step(tmp_path: Path) -> None:
    with Checkpointer(tmp_path, max_to_keep=2) as ck:
        assert ck.latest_step() is None
        for step in (0, 5, 7, 100):
            ck.save(step, make_state(seed=step), metadata={"step": step})
            assert ck.latest_step() == step
        assert ck.all_steps() == [7, 100]
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.isdigit()) == ["100", "7"]
    with Checkpointer(tmp_path, max_to_keep=2) as ck:
        assert ck.latest_step() == 100
        assert ck.metadata() == {"step": 100}
        assert_bitwise_equal(ck.restore(7, jax.eval_shape(make_state)), make_state(seed=7))


def test_async_save_survives_donated_buffers(tmp_path: Path) -> None:
    """wait=False copies to host before returning: deleting (donating) the device arrays is safe."""
    state = make_state(rows=1000, seed=3)
    expected = jax.tree.map(lambda x: x, jax.device_get(state))
    copy = jax.tree.map(jnp.copy, state)
    with Checkpointer(tmp_path) as ck:
        ck.save(1, copy, wait=False)
        for leaf in jax.tree.leaves(copy):
            leaf.delete()
        ck.wait_until_finished()
        assert ck.latest_step() == 1
        restored = ck.restore(1, jax.eval_shape(lambda: make_state(rows=1000)))
    assert_bitwise_equal(restored, jax.tree.map(jnp.asarray, expected))


def test_latest_step_excludes_in_flight_save(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """While an async save is still writing, latest_step reports the previous committed step."""
    original = atomicity.AtomicRenameTemporaryPath.finalize

    async def slow_finalize(self: Any) -> None:
        await asyncio.sleep(1.0)
        await original(self)

    with Checkpointer(tmp_path) as ck:
        ck.save(1, make_state())
        monkeypatch.setattr(atomicity.AtomicRenameTemporaryPath, "finalize", slow_finalize)
        ck.save(2, make_state(seed=2), wait=False)
        assert ck.latest_step() == 1 and ck.all_steps() == [1]
        ck.wait_until_finished()
        assert ck.latest_step() == 2
        with pytest.raises(ValueError, match="step must be an int or None"):
            ck.metadata("2")  # type: ignore[arg-type]


def test_partial_tmp_dir_is_ignored(tmp_path: Path) -> None:
    with Checkpointer(tmp_path) as ck:
        ck.save(2, make_state(seed=2))
    junk = tmp_path / "9.orbax-checkpoint-tmp"  # what a crash mid-save leaves behind
    (junk / "default").mkdir(parents=True)
    (junk / "default" / "garbage").write_bytes(os.urandom(64))
    with Checkpointer(tmp_path) as ck:
        assert ck.latest_step() == 2
        assert ck.all_steps() == [2]
        assert_bitwise_equal(ck.restore(None, jax.eval_shape(make_state)), make_state(seed=2))


def test_crash_before_commit_leaves_previous_checkpoint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Simulate a crash after all data is written but before the atomic rename; then resume and re-save."""
    with Checkpointer(tmp_path) as ck:
        ck.save(1, make_state(seed=1))

    async def crash(self: Any) -> None:
        raise RuntimeError("simulated crash before rename")

    ck = Checkpointer(tmp_path)
    with monkeypatch.context() as m:
        m.setattr(atomicity.AtomicRenameTemporaryPath, "finalize", crash)
        with pytest.raises(RuntimeError, match="simulated crash"):
            ck.save(2, make_state(seed=2))
    assert ck.latest_step() == 1
    assert any(p.name.startswith("2.orbax-checkpoint-tmp") for p in tmp_path.iterdir())
    assert not (tmp_path / "2").exists()
    with Checkpointer(tmp_path) as ck2:  # the restarted run
        assert ck2.latest_step() == 1
        assert_bitwise_equal(ck2.restore(None, jax.eval_shape(make_state)), make_state(seed=1))
        ck2.save(2, make_state(seed=4))
        assert ck2.latest_step() == 2
        assert_bitwise_equal(ck2.restore(2, jax.eval_shape(make_state)), make_state(seed=4))


def test_metadata_conversion(tmp_path: Path) -> None:
    meta = {"cfg": {"lr": 3e-4, "layers": (256, 256)}, "ret": np.float32(np.nan), "k": jnp.arange(3)}
    with Checkpointer(tmp_path) as ck:
        ck.save(4, make_state(), metadata=meta)
        got = ck.metadata(4)
    assert got["cfg"]["layers"] == [256, 256]
    assert got["cfg"]["lr"] == pytest.approx(3e-4)
    assert got["ret"] is None
    assert got["k"] == [0, 1, 2]


def test_restore_rejects_mismatched_template(tmp_path: Path) -> None:
    state = make_state()
    with Checkpointer(tmp_path) as ck:
        ck.save(1, state)
        bad_dtype = jax.eval_shape(lambda: make_state().replace(buffer=jnp.zeros((K, 8, 30), jnp.bfloat16)))
        with pytest.raises(ValueError, match="buffer"):
            ck.restore(1, bad_dtype)
        bad_shape = jax.eval_shape(lambda: make_state(rows=9))
        with pytest.raises(ValueError, match=r"buffer.*\(2, 8, 30\)"):
            ck.restore(1, bad_shape)
        extra = jax.eval_shape(lambda: make_state().replace(env=make_state().env.replace(info={"x": jnp.ones(2)})))
        with pytest.raises(ValueError, match="info/truncation"):
            ck.restore(1, extra)
        with pytest.raises(ValueError, match="available steps"):
            ck.restore(3, jax.eval_shape(make_state))


def test_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="max_to_keep"):
        Checkpointer(tmp_path / "a", max_to_keep=0)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="not a directory"):
        Checkpointer(tmp_path / "file")
    with Checkpointer(tmp_path / "b") as ck:
        with pytest.raises(ValueError, match="nothing to restore"):
            ck.restore(None, jax.eval_shape(make_state))
        ck.save(5, make_state())
        with pytest.raises(ValueError, match="greater than the latest"):
            ck.save(5, make_state())
        with pytest.raises(ValueError, match="step must be"):
            ck.save(-1, make_state())
        with pytest.raises(ValueError, match="step must be an int"):
            ck.save(6.5, make_state())  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="metadata must be"):
            ck.save(6, make_state(), metadata=[1])  # type: ignore[arg-type]
        assert ck.all_steps() == [5]


# ------------------------------------------------------------------------------------------------ interrupt
def _send_sigint_and_wait(flag: Any = None) -> None:
    """SIGINT to this process; give the interpreter a few bytecodes to run the Python-level handler."""
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(200):
        if flag is None or flag.requested:
            return
        time.sleep(0.005)


@pytest.fixture
def sentinel_sigint() -> Any:
    """Install a recognisable SIGINT handler for the test and restore pytest's afterwards."""
    calls: list[int] = []

    def sentinel(signum: int, frame: Any) -> None:
        calls.append(signum)

    previous = signal.signal(signal.SIGINT, sentinel)
    try:
        yield sentinel, calls
    finally:
        signal.signal(signal.SIGINT, previous)


def test_graceful_interrupt_first_sets_flag_second_exits(sentinel_sigint: Any, capsys: Any) -> None:
    sentinel, calls = sentinel_sigint
    exits: list[tuple[str, int]] = []
    with GracefulInterrupt(exit_fn=lambda line, status: exits.append((line, status))) as stop:
        assert stop.active and not stop.requested
        assert signal.getsignal(signal.SIGINT) != sentinel
        _send_sigint_and_wait(stop)
        assert stop.requested
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "SIGINT" in err
        _send_sigint_and_wait()  # the second ends the process (here: the recording exit_fn), from the reader thread
        for _ in range(200):
            if exits:
                break
            time.sleep(0.005)
        assert len(exits) == 1 and exits[0][1] == 130 and exits[0][0].startswith("[SIGINT] ")
    assert signal.getsignal(signal.SIGINT) is sentinel and not stop.active
    _send_sigint_and_wait()
    time.sleep(0.05)
    assert calls == [signal.SIGINT]  # after exit, signals reach the previous handler again


def test_graceful_interrupt_restores_handler_on_exception(sentinel_sigint: Any) -> None:
    sentinel, _ = sentinel_sigint
    with pytest.raises(RuntimeError), GracefulInterrupt():
        raise RuntimeError("trainer crashed")
    assert signal.getsignal(signal.SIGINT) is sentinel


def test_graceful_interrupt_off_main_thread_is_noop(sentinel_sigint: Any) -> None:
    sentinel, _ = sentinel_sigint
    seen: dict[str, Any] = {}

    def body() -> None:
        with GracefulInterrupt() as stop:
            seen["active"], seen["handler"] = stop.active, signal.getsignal(signal.SIGINT)
        seen["requested"] = stop.requested

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert seen == {"active": False, "handler": sentinel, "requested": False}


def test_graceful_interrupt_then_checkpoint(tmp_path: Path, sentinel_sigint: Any) -> None:
    """The trainer pattern: Ctrl-C during chunk 3 -> chunk 3 finishes, is checkpointed, the loop exits."""
    state = make_state()
    with Checkpointer(tmp_path) as ck, GracefulInterrupt() as stop:
        for chunk in range(1, 10):
            state = state.replace(step=state.step + 1)  # "train"
            if chunk == 3:
                _send_sigint_and_wait(stop)
            ck.save(chunk, state)
            if stop.requested:
                break
    assert chunk == 3
    with Checkpointer(tmp_path) as ck:
        assert ck.latest_step() == 3
        restored = ck.restore(None, jax.eval_shape(make_state))
    np.testing.assert_array_equal(restored.step, make_state().step + 3)


def test_graceful_interrupt_bad_signals() -> None:
    with pytest.raises(ValueError, match="signals"):
        GracefulInterrupt(signals=())
    with pytest.raises(ValueError, match="signals"):
        GracefulInterrupt(signals=(10_000,))


def test_restore_on_other_topology(tmp_path: Path) -> None:
    """Saved from device cpu:1 of a 2-device process, restored here (1 device) via the fallback sharding."""
    code = (
        "import jax, jax.numpy as jnp\n"
        "from mnse_jax.runner.checkpoint import Checkpointer\n"
        "dev = jax.devices()[1]\n"
        "x = jax.device_put(jnp.arange(6.0).reshape(2, 3), dev)\n"
        "k = jax.device_put(jax.random.split(jax.random.key(3), 2), dev)\n"
        f"with Checkpointer({str(tmp_path)!r}) as ck: ck.save(1, {{'x': x, 'k': k}})\n"
    )
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=180, env=env)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    if len(jax.devices()) > 1:
        pytest.skip("this process has several devices; the topology would not differ")
    abstract = {
        "x": jax.ShapeDtypeStruct((2, 3), jnp.float32),
        "k": jax.eval_shape(lambda: jax.random.split(jax.random.key(0), 2)),
    }
    with Checkpointer(tmp_path) as ck:
        got = ck.restore(1, abstract)
    np.testing.assert_array_equal(got["x"], np.arange(6.0).reshape(2, 3))
    np.testing.assert_array_equal(
        jax.random.key_data(got["k"]), jax.random.key_data(jax.random.split(jax.random.key(3), 2))
    )
    assert got["x"].devices() == {jax.devices()[0]}


def test_zero_size_leaves_round_trip(tmp_path: Path) -> None:
    """MJX states carry zero-size arrays (e.g. `act` of a model without actuator state); orbax refuses those."""
    state = {
        "act": jnp.zeros((4, 0)),
        "qpos": jnp.arange(6.0).reshape(2, 3),
        "nested": {"empty": jnp.zeros((0,), jnp.int32)},
    }
    with Checkpointer(tmp_path) as ckpt:
        ckpt.save(1, state)
        restored = ckpt.restore(1, jax.eval_shape(lambda: state))
    assert restored["act"].shape == (4, 0) and restored["nested"]["empty"].dtype == jnp.int32
    np.testing.assert_array_equal(restored["qpos"], state["qpos"])
