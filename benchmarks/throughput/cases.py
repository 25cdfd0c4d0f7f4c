"""The measured programs: the physics alone, one fused update (isolated and as the training program samples it),
our training chunk, Brax's SAC at the same settings, and a fresh trainer compiled to its first evaluation. Each
returns one JSON-ready record. Every program is timed after a warm-up call, synchronized, as the median of repeats."""

from __future__ import annotations

import argparse
import functools
import math
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.profile_summary import profiled
from benchmarks.throughput.settings import base_config, floats, ints, train_config, variant
from mnse_jax.config import TrainConfig
from mnse_jax.core.types import Transition
from mnse_jax.envs import make as make_env
from mnse_jax.envs import spec
from mnse_jax.training import make_trainer
from mnse_jax.training.off_policy import make_agent, make_update_agent
from mnse_jax.training.programs import commit, compile_ahead, compile_trainer, parallel_compile_on, seed_keys


def median(times: list[float]) -> float:
    return float(np.median(times))


def timed(fn: Callable[[Any], Any], carry: Any, repeats: int, warmup: int = 1) -> tuple[Any, list[float]]:
    """Call `carry = fn(carry)` `warmup` times, then `repeats` times, each synchronized; the timed seconds."""
    for _ in range(warmup):
        carry = jax.block_until_ready(fn(carry))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        carry = jax.block_until_ready(fn(carry))
        times.append(time.perf_counter() - t)
    return carry, times


def compile_timed(jitted: Any, *args: Any, options: dict[str, Any] | None = None) -> tuple[Any, float]:
    """lower + compile of a jitted function for `args` with XLA compiler `options`; (executable, seconds)."""
    t = time.perf_counter()
    compiled = jitted.lower(*args).compile(compiler_options=options or None)
    return compiled, time.perf_counter() - t


def maybe_profile(a: argparse.Namespace, fn: Callable[[Any], Any], carry: Any, updates: int) -> dict[str, Any]:
    """With `--profile`: {"profile": one more call traced, per update (benchmarks/profile_summary.py)}; else {}."""
    if not a.profile:
        return {}
    return {"profile": profiled(fn, carry, updates)[1]}


def program_memory(compiled: Any) -> dict[str, int] | None:
    """XLA's memory analysis of one executable (argument/output/temp bytes), None where unavailable."""
    try:
        stats = compiled.memory_analysis()
    except Exception:  # not implemented on every backend
        return None
    names = ("argument", "output", "alias", "temp", "generated_code")
    out = {n: int(getattr(stats, f"{n}_size_in_bytes")) for n in names if hasattr(stats, f"{n}_size_in_bytes")}
    return out or None


def physics_case(env: Any, n: int, steps: int, repeats: int) -> dict[str, Any]:
    """`steps` vector steps of `n` envs with uniform random actions in one scan; env steps/s."""
    one = jax.jit(env.reset)(jax.random.PRNGKey(0))
    # All envs start from one reset state (one reset program per env, not one per n): MJX's cost does not
    # depend on the state, and the random actions separate the copies after one step.
    state = jax.jit(lambda s: jax.tree.map(lambda x: jnp.broadcast_to(x, (n, *x.shape)), s))(one)
    step, act_size = jax.vmap(env.step), env.action_size

    def rollout(carry: tuple[Any, jax.Array]) -> tuple[Any, jax.Array]:
        def body(c: tuple[Any, jax.Array], _: None) -> tuple[tuple[Any, jax.Array], None]:
            s, key = c
            key, act_key = jax.random.split(key)
            action = jax.random.uniform(act_key, (n, act_size), minval=-1.0, maxval=1.0)  # (n, act)
            return (step(s, action), key), None

        return jax.lax.scan(body, carry, None, length=steps)[0]

    compiled, compile_s = compile_timed(jax.jit(rollout, donate_argnums=0), (state, jax.random.PRNGKey(1)))
    _, times = timed(compiled, (state, jax.random.PRNGKey(1)), repeats)
    return {
        "env_steps_per_s": n * steps / median(times),
        "times_s": times,
        "compile_s": compile_s,
        "num_envs": n,
        "steps_per_call": steps,
    }


def update_case(a: argparse.Namespace, algo: str, seeds: int, name: str = "base") -> dict[str, Any]:
    """`update_k` agent updates in a lax.scan on one fixed synthetic batch (no buffer, no physics)."""
    var = variant(name)
    config = base_config(a, a.train_env, algo=algo, **var.config)
    obs_size, act_size = spec(make_env(a.train_env))
    agent, b = make_agent(config, obs_size, act_size), a.batch_size

    def setup(key: jax.Array) -> tuple[Any, Transition]:
        """A fresh agent state and one synthetic batch (random obs, uniform actions)."""
        k = jax.random.split(key, 5)
        state = agent.init(k[0])
        action, extras = agent.random_act(state, k[1], b)  # (B, act), extras e.g. MNSE's e
        batch = Transition(
            obs=jax.random.normal(k[2], (b, obs_size)),
            action=action,
            reward=jax.random.normal(k[3], (b,)),
            discount=jnp.ones((b,)),
            next_obs=jax.random.normal(k[4], (b, obs_size)),
            extras=extras,
        )
        return state, batch

    cycle = agent.update_cycle  # an agent's cycle (MNSE's mnse.model_every) is timed as the trainer runs it
    if a.update_k % len(cycle):
        raise SystemExit(f"error: update_k={a.update_k} is not a multiple of the agent's cycle of {len(cycle)}")

    def k_updates(state: Any, batch: Transition, key: jax.Array) -> tuple[Any, jax.Array]:
        def body(s: Any, round_keys: jax.Array) -> tuple[Any, jax.Array]:
            for update, k in zip(cycle, round_keys, strict=True):
                s, metrics = update(s, batch, k)
            return s, metrics["critic_loss"]

        keys = jax.random.split(key, a.update_k)  # as the trainer: one key per update, in rounds of the cycle
        rounds = keys.reshape(a.update_k // len(cycle), len(cycle), *keys.shape[1:])
        state, losses = jax.lax.scan(body, state, rounds, unroll=max(1, config.update_unroll // len(cycle)))
        return state, losses[-1]

    keys = jax.random.split(jax.random.PRNGKey(0), seeds)
    states, batches = jax.jit(jax.vmap(setup))(keys)
    fn, compile_s = compile_timed(
        jax.jit(jax.vmap(k_updates), donate_argnums=0), states, batches, keys, options=var.compiler_options
    )
    step = lambda s: fn(s, batches, keys)[0]
    states, times = timed(step, states, a.repeats)
    ms = 1e3 * median(times) / a.update_k
    return {
        **maybe_profile(a, step, states, a.update_k),
        "ms_per_update": ms,
        "ms_per_update_per_seed": ms / seeds,
        "seeds": seeds,
        "updates_per_call": a.update_k,
        "variant": name,
        "times_s": times,
        "compile_s": compile_s,
        "memory": program_memory(fn),
    }


# Compiled init programs by configuration, less the fields init does not read (the ratio, the chunk length),
# so the cases of one (algo, num_envs, seeds) share one init program.
INIT_CACHE: dict[TrainConfig, Any] = {}


def _init_key(config: TrainConfig) -> TrainConfig:
    n = config.num_envs
    return config.replace(updates_per_step=1.0, log_every=n, eval_every=n, checkpoint_every=n)


def cached_init(config: TrainConfig, fns: Any, keys: jax.Array) -> tuple[Any, float | None]:
    """The compiled init program of `config`, compiled here on first use; (program, compile seconds or None)."""
    init_key = _init_key(config)
    if init_key in INIT_CACHE:
        return INIT_CACHE[init_key], None
    INIT_CACHE[init_key], compile_s = compile_timed(fns.init, keys)
    return INIT_CACHE[init_key], compile_s


def ours_case(a: argparse.Namespace, algo: str, n: int, ratio: float, seeds: int) -> dict:
    """Our compiled chunk (the program the host loop runs), vmapped over seeds, timed after a warm-up chunk.

    No prefill: each vector step stores its transitions before its updates sample: the buffer is never empty.
    """
    config = train_config(a, algo, n, ratio, seeds)
    t = time.perf_counter()
    trainer = make_trainer(config)
    fns, keys, make_s = compile_trainer(trainer), seed_keys(config), time.perf_counter() - t
    init, init_compile_s = cached_init(config, fns, keys)
    state = jax.block_until_ready(commit(init(keys)))
    chunk, chunk_compile_s = compile_timed(fns.chunk, state)
    step = lambda s: chunk(s)[0]
    state, times = timed(step, state, a.repeats)
    updates = config.steps_per_chunk * config.updates_per_vector_step
    return {
        **maybe_profile(a, step, state, updates),
        "env_steps_per_s": config.chunk_env_steps * seeds / median(times),
        "ms_per_update": 1e3 * median(times) / updates,
        "times_s": times,
        "seeds": seeds,
        "env_steps_per_chunk": config.chunk_env_steps,
        "updates_per_chunk": updates,
        "make_s": make_s,
        "init_compile_s": init_compile_s,
        "chunk_compile_s": chunk_compile_s,
        "memory": program_memory(chunk),
    }


def sampled_case(a: argparse.Namespace, algo: str) -> dict[str, Any]:
    """The updates as the training program runs them, less the physics: `make_update_agent` on a full buffer.

    The update half of the train section's first setting (its num_envs and ratio, 1 seed): minibatches sampled
    from a buffer of `buffer_capacity` rows (zeros: the cost does not depend on the values), normalized, updated,
    about `update_k` updates in a scan. Set beside the isolated update it shows what sampling and normalization
    add; beside the train section, what acting, the physics and inserting add.
    """
    config = train_config(a, algo, ints(a.train_num_envs)[0], floats(a.ratios)[0], 1)
    trainer = make_trainer(config)
    fns, keys = compile_trainer(trainer), seed_keys(config)
    state = commit(cached_init(config, fns, keys)[0](keys))
    state = state.replace(buffer=state.buffer.replace(size=jnp.full_like(state.buffer.size, config.buffer_capacity)))
    update_agent = make_update_agent(config, trainer.agent)
    vector_steps = max(1, math.ceil(a.update_k / config.updates_per_vector_step))

    def steps(state: Any) -> Any:
        def body(s: Any, _: None) -> tuple[Any, None]:
            key, update_key = jax.random.split(s.key)
            return update_agent(s.replace(key=key), update_key)[0], None

        return jax.lax.scan(body, state, None, length=vector_steps)[0]

    fn, compile_s = compile_timed(jax.jit(jax.vmap(steps), donate_argnums=0), state)
    state, times = timed(fn, state, a.repeats)
    updates = vector_steps * config.updates_per_vector_step
    return {
        **maybe_profile(a, fn, state, updates),
        "ms_per_update": 1e3 * median(times) / updates,
        "updates_per_call": updates,
        "updates_per_vector_step": config.updates_per_vector_step,
        "buffer_rows": config.buffer_capacity,
        "seeds": 1,
        "times_s": times,
        "compile_s": compile_s,
    }


def compile_case(a: argparse.Namespace, algo: str) -> dict[str, Any]:
    """A fresh trainer as `python -m mnse_jax.train` builds it: each program compiled, to the first eval."""
    if a.quick:  # the train section's program, so the test's compilation cache can serve it
        config = train_config(a, algo, ints(a.train_num_envs)[0], floats(a.ratios)[0], 1)
        config = config.replace(learning_starts=2 * config.num_envs, eval_episodes=4)
    else:
        config = base_config(a, a.compile_env, algo=algo, total_steps=1_000_000)  # the fast preset's schedule
    rec: dict[str, Any] = {
        "num_envs": config.num_envs,
        "learning_starts": config.learning_starts,
        "env_steps_per_chunk": config.chunk_env_steps,
        "chunks_to_first_eval": config.chunks_per_eval,
    }
    start = time.perf_counter()
    trainer = make_trainer(config)
    fns, keys = compile_trainer(trainer), seed_keys(config)
    rec["make_s"] = time.perf_counter() - start
    compile_s, run_s, memory = {}, {}, {}
    # As `run` does: with parallel_compile on, all four are lowered in turn and compiled concurrently up front
    # (one total, no per-program split); otherwise each is lowered and compiled just before its first call.
    rec["parallel_compile"] = parallel_compile_on(config)
    if rec["parallel_compile"]:
        t, rec["compile_timeline_s"] = time.perf_counter(), {}
        fns = compile_ahead(fns, keys, timings=rec["compile_timeline_s"])
        compile_s["all four, concurrently"] = time.perf_counter() - t

    def stage(name: str, program: Any, arg: Any) -> Any:
        if rec["parallel_compile"]:
            compiled = program
        else:
            compiled, compile_s[name] = compile_timed(program, arg)
        memory[name] = program_memory(compiled)
        t = time.perf_counter()
        out = jax.block_until_ready(compiled(arg))
        run_s[name] = time.perf_counter() - t
        return compiled, out

    _, state = stage("init", fns.init, keys)
    _, state = stage("prefill", fns.prefill, commit(state))
    chunk, (state, _) = stage("chunk", fns.chunk, state)
    t = time.perf_counter()
    for _ in range(config.chunks_per_eval - 1):
        state, _ = jax.block_until_ready(chunk(state))
    run_s["chunk"] += time.perf_counter() - t
    stage("evaluate", fns.evaluate, state)
    rec["to_first_eval_s"] = time.perf_counter() - start
    rec["startup_s"] = rec["to_first_eval_s"] - run_s["chunk"]  # everything but the training itself
    rec.update(
        compile_s=sum(compile_s.values()),
        compile_s_by_program=compile_s,
        run_s_by_program=run_s,
        memory_by_program=memory,
    )
    return rec


def brax_case(a: argparse.Namespace, n: int, ratio: float) -> dict[str, Any]:
    """Brax's `brax.training.agents.sac.train` at the same settings; median `training/sps` after epoch 1.

    Benchmark-only changes to Brax, none inside its timed epochs: `brax_shim` (jax >= 0.11), its evaluator
    replaced by a no-op (its `training/sps` excludes evaluation anyway), and `observation_size` precomputed
    with `jax.eval_shape` instead of Brax's unjitted reset (tens of seconds for MJX ant).
    """
    from benchmarks import brax_shim

    shim_used = brax_shim.install()
    import brax.envs
    from brax.training import acting
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as brax_sac

    from mnse_jax.envs import PointMass

    env = PointMass() if a.train_env == "pointmass" else brax.envs.get_environment(a.train_env, backend="mjx")
    obs_size = int(jax.eval_shape(env.reset, jax.random.PRNGKey(0)).obs.shape[-1])
    env.__class__ = type(type(env).__name__, (type(env),), {"observation_size": property(lambda self: obs_size)})
    vector_steps = train_config(a, "sac", n, ratio, 1).steps_per_chunk
    epochs = 1 + a.repeats
    sps: list[float] = []

    def progress(step: int, metrics: dict[str, Any]) -> None:
        if "training/sps" in metrics:  # absent from the initial (step 0) call
            sps.append(float(metrics["training/sps"]))

    networks = functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=tuple(ints(a.hidden)))
    original, start = acting.Evaluator, time.perf_counter()
    acting.Evaluator = _NoEvaluator
    try:
        brax_sac.train(
            environment=env,
            num_timesteps=n + epochs * vector_steps * n,
            episode_length=a.episode_length,
            num_envs=n,
            num_eval_envs=1,
            learning_rate=3e-4,
            discounting=0.99,
            seed=0,
            batch_size=a.batch_size,
            num_evals=epochs + 1,
            normalize_observations=True,
            reward_scaling=1.0,
            tau=0.005,
            min_replay_size=n,
            max_replay_size=a.buffer_size,
            grad_updates_per_step=round(n * ratio),
            deterministic_eval=True,
            network_factory=networks,
            progress_fn=progress,
        )
    finally:
        acting.Evaluator = original
    updates = vector_steps * round(n * ratio)
    steady = sps[1:] or sps
    return {
        "env_steps_per_s": median(steady),
        "ms_per_update": 1e3 * vector_steps * n / median(steady) / updates,
        "epoch_sps": sps,
        "env_steps_per_epoch": vector_steps * n,
        "updates_per_epoch": updates,
        "wall_s": time.perf_counter() - start,
        "shim_used": shim_used,
    }


class _NoEvaluator:
    """Stands in for Brax's `acting.Evaluator` during the benchmark: passes the training metrics through."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def run_evaluation(self, params: Any, training_metrics: dict, aggregate_episodes: bool = True) -> dict:
        return dict(training_metrics)
