"""The run's four compiled programs: per-run keys, vmapped and jitted trainer functions, ahead-of-time compilation.

`compile_trainer` vmaps the trainer's pure per-seed functions over the runs (seeds, times the values of a sweep
such as `noveld.coefs`) and jits them; `compile_ahead` compiles all four concurrently before a run starts. The host
loop (`runner.loop`) and the benchmarks both build their programs here.
"""

from __future__ import annotations

import time
from collections.abc import Collection
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from mnse_jax.config import TrainConfig
from mnse_jax.envs.eap_state import with_eap
from mnse_jax.training.base import Trainer


def seed_keys(config: TrainConfig) -> jax.Array:
    """(num_runs, 2) keys; seed i of a vmapped run is the same key as a single run with seed + i.

    In a sweep the seeds repeat for every value (coefficient-major, see `TrainConfig.run_seeds`).
    """
    return jnp.stack([jax.random.PRNGKey(s) for s in config.run_seeds])


@dataclass(frozen=True)
class Compiled:
    """The trainer's functions vmapped over seeds and jitted; the chunk donates its input state."""

    init: Any
    prefill: Any
    chunk: Any
    evaluate: Any


def commit(tree: Any) -> Any:
    """Place every leaf on the default device explicitly, as a restored checkpoint is.

    jit caches committed and uncommitted arguments separately; committing the fresh state too means the chunk
    program is traced once, also across a resume.
    """
    return jax.device_put(tree, jax.devices()[0])


def _init_runs(trainer: Trainer) -> Any:
    """`init(keys)` of every run: in a sweep (`TrainConfig.sweep_leaf`) run i gets its own value of the leaf (its
    agent's, or its env states' EAP)."""
    values, leaf = trainer.config.run_sweep_values, trainer.config.sweep_leaf
    if values is None:
        return jax.vmap(trainer.init)

    def init_with_value(key: jax.Array, value: jax.Array) -> Any:
        state = trainer.init(key)
        if leaf == "eap":  # `eaps`: the EAP is a traced value of the run's env states
            return state.replace(env_state=with_eap(state.env_state, value))
        return state.replace(agent=state.agent.replace(**{leaf: value}))

    per_run = jnp.asarray(values, jnp.float32)  # (num_runs,)
    return lambda keys: jax.vmap(init_with_value)(keys, per_run)


_NAMES = ("init", "prefill", "chunk", "evaluate")


def compile_trainer(trainer: Trainer) -> Compiled:
    """The trainer's four functions vmapped over the runs of its configuration and jitted."""
    return Compiled(
        init=jax.jit(_init_runs(trainer)),
        prefill=jax.jit(jax.vmap(trainer.prefill), donate_argnums=0),
        chunk=jax.jit(jax.vmap(trainer.train_chunk), donate_argnums=0),
        evaluate=jax.jit(jax.vmap(trainer.evaluate)),
    )


def committed_spec(tree: Any) -> Any:
    """Abstract values of `tree` placed on the default device, as the host loop's (and a restored) state is."""
    device = jax.sharding.SingleDeviceSharding(jax.devices()[0])
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=device), tree)


def compile_ahead(
    fns: Compiled,
    keys: jax.Array,
    *,
    threads: int = 4,
    skip: Collection[str] = (),
    timings: dict[str, dict[str, float]] | None = None,
    spec: Any = committed_spec,
) -> Compiled:
    """The four executables, each XLA-compiled in a thread pool as soon as this thread has lowered it.

    Tracing and lowering hold the GIL, XLA compilation releases it, so the compiles overlap each other and the
    lowering of the next program; no program runs before all are compiled. On a many-core GPU host this shortens MJX
    ant's compilation (docs/performance.md); on a 2-core CPU it gains nothing (XLA's CPU compiler
    already uses both cores). The executables are returned and called directly: a jitted function would lower
    again for arguments whose avals differ in detail (weak types, placement). Each takes the committed state that
    the host loop passes (`commit`, or a restored checkpoint) and donates it where the jitted one does.

    Programs named in `skip` (a resumed run never calls `init` or `prefill`) are lowered, for the avals of the
    next, but not compiled: they stay the jitted functions of `fns`.

    `evaluate`, the program that takes longest to compile, is lowered second (on init's output avals, which every
    later state shares), so its compile overlaps the lowering of `prefill` and `chunk` instead of following it; it
    is lowered again in the unexpected case that the chunk's output avals differ.

    `timings`, if given, receives per program the seconds since the call when its lowering started and ended and
    when its compile ended (`lower_start`, `lower_end`, `compiled`), to show the critical path.

    `spec` gives the abstract state the next program is lowered for (`runner.sharding.Layout.spec` when sharded).
    """
    start = time.perf_counter()
    clock = lambda: time.perf_counter() - start
    with ThreadPoolExecutor(max_workers=threads) as pool:
        programs: dict[str, Any] = {}

        def compile_timed(name: str, lowered: Any) -> Any:
            compiled = lowered.compile()
            if timings is not None:
                timings[name]["compiled"] = clock()
            return compiled

        def submit(name: str, arg: Any) -> Any:
            """Lower `name` for `arg`, queue its compile unless skipped; the committed avals of its state output."""
            jitted, lower_start = getattr(fns, name), clock()
            lowered = jitted.lower(arg)
            if timings is not None:
                timings[name] = {"lower_start": lower_start, "lower_end": clock()}
            programs[name] = jitted if name in skip else pool.submit(compile_timed, name, lowered)
            return spec(lowered.out_info[0] if name == "chunk" else lowered.out_info)  # chunk: (state, m)

        state = submit("init", keys)
        submit("evaluate", state)
        chunk_out = submit("chunk", submit("prefill", state))
        same = jax.tree.structure(chunk_out) == jax.tree.structure(state)
        if not same or jax.tree.leaves(chunk_out) != jax.tree.leaves(state):
            submit("evaluate", chunk_out)
        return Compiled(**{name: programs[name] if name in skip else programs[name].result() for name in _NAMES})


def parallel_compile_on(config: TrainConfig) -> bool:
    """`config.parallel_compile`, with null meaning: on unless the default backend is the CPU."""
    if config.parallel_compile is not None:
        return config.parallel_compile
    return jax.default_backend() != "cpu"
