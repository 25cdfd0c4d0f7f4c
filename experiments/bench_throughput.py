"""Throughput benchmark (issue 6): MJX physics limit, training env steps/s of Brax SAC, our SAC and our MNSE,
vmapped seeds, compile time and memory, and the latency of one fused gradient update. One process, one device.

    python experiments/bench_throughput.py --out results/bench_throughput            # GPU, ~8 minutes
    python experiments/bench_throughput.py --quick --skip-brax --out /tmp/bench      # CPU smoke, pointmass

Everything is timed after a warm-up call, synchronized with `block_until_ready`, as the median of repeats. The
JSON (`--out DIR/bench_throughput.json`) is rewritten after every case, so a time-out keeps what finished;
`--budget-s` skips the cases that would not fit. Sections (`--sections`, run in the order given):
compile, update, train, seeds, physics. docs/performance.md describes the method and the targets.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_variants import pick, variant
from profile_summary import profiled

from mnse_jax.agents import make_agent
from mnse_jax.cli import FIELDS
from mnse_jax.config import TrainConfig
from mnse_jax.envs import make as make_env
from mnse_jax.envs import spec
from mnse_jax.training import make_trainer
from mnse_jax.training.off_policy import make_update_agent
from mnse_jax.training.programs import commit, compile_ahead, compile_trainer, parallel_compile_on, seed_keys
from mnse_jax.types import Transition

# Default order: compile first, so its numbers are those of a cold process (as a user's first run); physics
# last, the least likely to change between commits, so a tight --budget-s cuts it first.
SECTIONS = ("compile", "update", "train", "seeds", "physics")
JSON_NAME = "bench_throughput.json"
# Defaults of the full (GPU) run and of --quick (CPU, pointmass, tiny); a flag given on the command line wins.
FULL: dict[str, Any] = dict(
    physics_envs="ant,halfcheetah",
    physics_num_envs="128,1024,4096",
    raw_num_envs="1024",
    physics_steps=100,
    train_env="ant",
    train_num_envs="128,1024",
    ratios="0.25,1.0",
    algos="sac,mnse",
    seeds="1,16,4",
    seeds_num_envs=128,
    seeds_ratio=0.25,
    update_seeds="1,16",
    update_k=200,
    update_variants="unroll4,cmdbuf_while,cmdbuf_none,unroll4_cmdbuf_while",
    train_variants="auto",
    chunk_updates=2048,
    hidden="256,256",
    batch_size=256,
    buffer_size=1_000_000,
    episode_length=1000,
    compile_env="ant",
    repeats=5,
    budget_s=480.0,
)
QUICK: dict[str, Any] = dict(
    physics_envs="pointmass",
    physics_num_envs="16,64",
    raw_num_envs="",
    physics_steps=20,
    train_env="pointmass",
    train_num_envs="8",
    ratios="0.25",
    algos="sac,mnse",
    seeds="1,2",
    seeds_num_envs=8,
    seeds_ratio=0.25,
    update_seeds="1",
    update_k=5,
    update_variants="unroll4,cmdbuf_none",
    train_variants="unroll4",
    chunk_updates=16,
    hidden="32,32",
    batch_size=32,
    buffer_size=10_000,
    episode_length=100,
    compile_env="pointmass",
    repeats=2,
    budget_s=1e9,
)


def ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


def floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def words(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


@dataclass
class Bench:
    """The run's arguments, results (the JSON) and clock."""

    args: argparse.Namespace
    path: Path
    results: dict[str, Any]
    start: float = field(default_factory=time.perf_counter)

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def fits(self, estimate_s: float) -> bool:
        """Whether a case expected to take `estimate_s` still fits in --budget-s."""
        return self.elapsed() + estimate_s <= self.args.budget_s

    def save(self) -> None:
        self.results["meta"]["elapsed_s"] = self.elapsed()
        self.results["summary"] = summarize(self.results["sections"])
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.results, indent=2, default=float))
        tmp.replace(self.path)

    def cases(self, section: str) -> dict[str, Any]:
        return self.results["sections"].setdefault(section, {})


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
    """With `--profile`: {"profile": one more call traced, per update (profile_summary.py)}; else {}."""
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


def device_memory() -> dict[str, int] | None:
    """Process-wide device memory counters (peak is cumulative since start); None on CPU."""
    stats = jax.devices()[0].memory_stats()
    if not stats:
        return None
    return {k: int(stats[k]) for k in ("peak_bytes_in_use", "bytes_in_use", "bytes_limit") if k in stats}


def run_cases(bench: Bench, section: str, cases: list[tuple[str, Callable[[], dict[str, Any]]]]) -> None:
    """Run each (name, fn) unless the budget is spent; a case's estimate is the slowest case so far."""
    results, slowest = bench.cases(section), 0.0
    for name, fn in cases:
        if name in results:  # already measured in this run (e.g. 1 seed in the train section)
            continue
        if not bench.fits(slowest):
            when = f"at {bench.elapsed():.0f} s, a ~{slowest:.0f} s case ends past {bench.args.budget_s:g} s"
            results[name] = {"skipped": f"budget: {when}"}
            print(f"  {section}/{name}: skipped (budget)", flush=True)
            bench.save()
            continue
        t = time.perf_counter()
        try:
            results[name] = {**fn(), "case_wall_s": time.perf_counter() - t, "device_memory": device_memory()}
        except Exception as err:  # keep the other cases; record what failed
            traceback.print_exc()
            results[name] = {"error": f"{type(err).__name__}: {err}"[:2000]}
        slowest = max(slowest, time.perf_counter() - t)
        print(f"  {section}/{name}: {brief(results[name])}  [{bench.elapsed():.0f} s]", flush=True)
        bench.save()


def brief(record: dict[str, Any]) -> str:
    keys = ("env_steps_per_s", "ms_per_update", "to_first_eval_s", "compile_s", "skipped", "error")
    return "  ".join(
        f"{k}={record[k]:.4g}" if isinstance(record[k], float) else f"{k}={record[k]}" for k in keys if k in record
    )


# --- physics ------------------------------------------------------------------------------------------------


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


def section_physics(bench: Bench) -> None:
    a, cases = bench.args, []
    for name in words(a.physics_envs):
        env = make_env(name, actuator="none")  # the training env stack: AutoReset(Episode(Actuator(base)))
        cases += [
            (f"{name}/{n}", lambda e=env, n=n: physics_case(e, n, a.physics_steps, a.repeats))
            for n in ints(a.physics_num_envs)
        ]
        if name in ("ant", "halfcheetah", "hopper", "walker2d", "humanoid"):
            import brax.envs

            raw = brax.envs.get_environment(name, backend="mjx")  # no wrappers: no auto-reset, no time limit
            cases += [
                (f"{name}/{n}/raw_brax", lambda e=raw, n=n: physics_case(e, n, a.physics_steps, a.repeats))
                for n in ints(a.raw_num_envs)
            ]
    run_cases(bench, "physics", cases)


# --- one fused update ---------------------------------------------------------------------------------------


def overrides(a: argparse.Namespace) -> dict[str, Any]:
    """`--set KEY=VALUE` pairs, values read as Python literals where they parse as one."""
    import ast

    out = {}
    for item in a.set or []:
        key, sep, text = item.partition("=")
        if not sep or key not in FIELDS:
            raise ValueError(f"--set {item!r} is not KEY=VALUE with KEY a TrainConfig field (mnse_jax.train --help)")
        try:
            out[key] = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            out[key] = text
    return out


def base_config(a: argparse.Namespace, env: str, **kw: Any) -> TrainConfig:
    hidden = tuple(ints(a.hidden))
    sizes = dict(
        hidden=hidden,
        inverse_hidden=hidden,
        batch_size=a.batch_size,
        buffer_size=a.buffer_size,
        episode_length=a.episode_length,
        total_steps=max(a.buffer_size, 20_000),  # above the fast preset's 10k learning starts
        progress=False,
    )
    return TrainConfig.from_preset("fast", env=env, **{**sizes, **overrides(a), **kw})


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

    def k_updates(state: Any, batch: Transition, key: jax.Array) -> tuple[Any, jax.Array]:
        def body(s: Any, k: jax.Array) -> tuple[Any, jax.Array]:
            s, metrics = agent.update(s, batch, k)
            return s, metrics["critic_loss"]

        state, losses = jax.lax.scan(body, state, jax.random.split(key, a.update_k), unroll=config.update_unroll)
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


def section_update(bench: Bench) -> None:
    """Every algo at every seed count, then the speed variants of the first algo (`<algo>/seeds<n>/<variant>`)."""
    a = bench.args
    cases = [
        (f"{algo}/seeds{s}", lambda algo=algo, s=s: update_case(a, algo, s))
        for s in ints(a.update_seeds)
        for algo in words(a.algos)
    ]
    first = words(a.algos)[0]
    cases += [
        (f"{first}/seeds{s}/{v}", lambda s=s, v=v: update_case(a, first, s, v))
        for s in ints(a.update_seeds)
        for v in words(a.update_variants)
    ]
    n = ints(a.train_num_envs)[0]
    cases += [(f"{algo}/sampled{n}", lambda algo=algo: sampled_case(a, algo)) for algo in words(a.algos)]
    run_cases(bench, "update", cases)


def train_variants(bench: Bench) -> list[str]:
    """`--train-variants`: names, or `auto` = the update section's fastest variant if it beats base by 5 %."""
    names = words(bench.args.train_variants)
    if names != ["auto"]:
        for v in names:
            variant(v)  # unknown names fail here, before any case runs
        return names
    best = pick(bench.cases("update"), words(bench.args.algos)[0])
    return [best] if best else []


# --- training throughput ------------------------------------------------------------------------------------


def train_config(a: argparse.Namespace, algo: str, n: int, ratio: float, seeds: int) -> TrainConfig:
    """Matched settings; a chunk holds about `chunk_updates` updates (at least 2 vector steps)."""
    vector_steps = max(2, math.ceil(a.chunk_updates / round(n * ratio)))
    chunk = vector_steps * n
    return base_config(
        a,
        a.train_env,
        algo=algo,
        num_envs=n,
        updates_per_step=ratio,
        seeds=seeds,
        learning_starts=0,
        log_every=chunk,
        eval_every=chunk,
        checkpoint_every=chunk,
    )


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


def ours_case(a: argparse.Namespace, algo: str, n: int, ratio: float, seeds: int, name: str = "base") -> dict:
    """Our compiled chunk (the program `mnse_jax.training.loop` runs), vmapped over seeds, timed after a warm-up chunk.

    No prefill: each vector step stores its transitions before its updates sample: the buffer is never empty.
    `name` is a speed variant (bench_variants.py): config overrides and XLA compiler options.
    """
    var = variant(name)
    config = train_config(a, algo, n, ratio, seeds).replace(**var.config)
    t = time.perf_counter()
    trainer = make_trainer(config)
    fns, keys, make_s = compile_trainer(trainer), seed_keys(config), time.perf_counter() - t
    init, init_compile_s = cached_init(config, fns, keys)
    state = jax.block_until_ready(commit(init(keys)))
    chunk, chunk_compile_s = compile_timed(fns.chunk, state, options=var.compiler_options)
    step = lambda s: chunk(s)[0]
    state, times = timed(step, state, a.repeats)
    updates = config.steps_per_chunk * config.updates_per_vector_step
    return {
        **maybe_profile(a, step, state, updates),
        "env_steps_per_s": config.chunk_env_steps * seeds / median(times),
        "ms_per_update": 1e3 * median(times) / updates,
        "times_s": times,
        "seeds": seeds,
        "variant": name,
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


def brax_case(a: argparse.Namespace, n: int, ratio: float) -> dict[str, Any]:
    """Brax's `brax.training.agents.sac.train` at the same settings; median `training/sps` after epoch 1.

    Benchmark-only changes to Brax, none inside its timed epochs: `brax_shim` (jax >= 0.11), its evaluator
    replaced by a no-op (its `training/sps` excludes evaluation anyway), and `observation_size` precomputed
    with `jax.eval_shape` instead of Brax's unjitted reset (tens of seconds for MJX ant).
    """
    import brax_shim

    shim_used = brax_shim.install()
    import brax.envs
    from brax.training import acting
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
            network_factory=_brax_networks(tuple(ints(a.hidden))),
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


def _brax_networks(hidden: tuple[int, ...]) -> Callable[..., Any]:
    import functools

    from brax.training.agents.sac import networks as sac_networks

    return functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=hidden)


def section_train(bench: Bench) -> None:
    """Per setting: ours, Brax, then ours with each train variant (`<algo>+<variant>/<n>/<ratio>`)."""
    a, cases, extra = bench.args, [], train_variants(bench)
    bench.results["meta"]["train_variants"] = extra
    for n in ints(a.train_num_envs):
        for ratio in floats(a.ratios):
            cases += [
                (f"{algo}/{n}/{ratio:g}", lambda algo=algo, n=n, r=ratio: ours_case(a, algo, n, r, 1))
                for algo in words(a.algos)
            ]
            if not a.skip_brax:
                cases.append((f"brax/{n}/{ratio:g}", lambda n=n, r=ratio: brax_case(a, n, r)))
            cases += [
                (f"{algo}+{v}/{n}/{ratio:g}", lambda algo=algo, n=n, r=ratio, v=v: ours_case(a, algo, n, r, 1, v))
                for v in extra
                for algo in words(a.algos)
            ]
    run_cases(bench, "train", cases)


def section_seeds(bench: Bench) -> None:
    a, n, ratio = bench.args, bench.args.seeds_num_envs, bench.args.seeds_ratio
    cases = bench.cases("seeds")
    for algo in words(a.algos):  # 1 seed is the train section's program: reuse its number
        same = bench.cases("train").get(f"{algo}/{n}/{ratio:g}", {})
        if 1 in ints(a.seeds) and "env_steps_per_s" in same:
            cases[f"{algo}/seeds1"] = {**same, "reused_from": f"train/{algo}/{n}/{ratio:g}"}
    run_cases(
        bench,
        "seeds",
        [
            (f"{algo}/seeds{s}", lambda algo=algo, s=s: ours_case(a, algo, n, ratio, s))
            for s in ints(a.seeds)
            for algo in words(a.algos)
        ],
    )


# --- compile time and memory --------------------------------------------------------------------------------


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


def section_compile(bench: Bench) -> None:
    a = bench.args
    run_cases(
        bench,
        "compile",
        [(f"{algo}/{a.compile_env}", lambda algo=algo: compile_case(a, algo)) for algo in words(a.algos)],
    )


# --- summary, table, main -----------------------------------------------------------------------------------


def summarize(sections: dict[str, Any]) -> dict[str, Any]:
    """Ratios and the issue's targets from whatever sections finished (None where a number is missing)."""
    sps = lambda sec, name: sections.get(sec, {}).get(name, {}).get("env_steps_per_s")
    div = lambda x, y: x / y if x is not None and y else None
    train, out = (
        sections.get("train", {}),
        {"ours_over_brax": {}, "mnse_time_over_sac": {}, "seeds_speedup": {}},
    )
    algos = sorted({name.split("/", 1)[0] for name in train} - {"brax"})  # sac, mnse, sac+<variant>, ...
    for setting in sorted({name.split("/", 1)[1] for name in train}):
        for algo in algos:
            out["ours_over_brax"][f"{algo}/{setting}"] = div(
                sps("train", f"{algo}/{setting}"), sps("train", f"brax/{setting}")
            )
        out["mnse_time_over_sac"][setting] = div(sps("train", f"sac/{setting}"), sps("train", f"mnse/{setting}"))
        for v in {a.split("+", 1)[1] for a in algos if "+" in a}:  # each variant against base, per algo
            for algo in ("sac", "mnse"):
                out.setdefault("variant_speedup", {})[f"{algo}+{v}/{setting}"] = div(
                    sps("train", f"{algo}+{v}/{setting}"), sps("train", f"{algo}/{setting}")
                )
    for name in sections.get("seeds", {}):
        algo = name.split("/seeds")[0]
        out["seeds_speedup"][name] = div(sps("seeds", name), sps("seeds", f"{algo}/seeds1"))
    update = sections.get("update", {})
    for name, case in update.items():  # in-program sampling + normalization cost over the isolated update
        algo, _, rest = name.partition("/")
        if rest.startswith("sampled"):
            isolated = update.get(f"{algo}/seeds1", {}).get("ms_per_update")
            sampled = case.get("ms_per_update")
            out.setdefault("sampled_minus_isolated_ms", {})[name] = (
                sampled - isolated if sampled is not None and isolated is not None else None
            )
    compiled = [c.get("startup_s") for k, c in sections.get("compile", {}).items() if k.startswith("sac/")]
    check = lambda v, ok: {"value": v, "met": None if v is None else bool(ok(v))}
    sac_brax = [v for k, v in out["ours_over_brax"].items() if k.startswith("sac/") and v is not None]
    mnse = [v for v in out["mnse_time_over_sac"].values() if v is not None]
    speed16 = [v for k, v in out["seeds_speedup"].items() if k.endswith("seeds16") and v is not None]
    out["targets"] = {
        "sac_over_brax>=2.5 (min over settings)": check(min(sac_brax, default=None), lambda v: v >= 2.5),
        "mnse_time_over_sac<=1.15 (max over settings)": check(max(mnse, default=None), lambda v: v <= 1.15),
        "seeds16_speedup>=5 (min over algos)": check(min(speed16, default=None), lambda v: v >= 5.0),
        "sac_startup_to_first_eval_s<30": check(compiled[0] if compiled else None, lambda v: v < 30.0),
    }
    return out


def table(results: dict[str, Any]) -> str:
    """One line per case: the section, the case and its main numbers."""
    lines = [f"{'section':<8} {'case':<26} {'env steps/s':>12} {'ms/update':>10} {'compile s':>10} {'note'}"]
    for section, cases in results["sections"].items():
        for name, r in cases.items():
            comp = r.get("compile_s", r.get("chunk_compile_s"))
            cells = [r.get("env_steps_per_s"), r.get("ms_per_update"), comp]
            text = [
                f"{c:>{w}.4g}" if isinstance(c, float) else f"{'-':>{w}}"
                for c, w in zip(cells, (12, 10, 10), strict=True)
            ]
            note = (
                r.get("skipped")
                or r.get("error")
                or (
                    f"first eval {r['to_first_eval_s']:.1f} s, startup {r['startup_s']:.1f} s"
                    if "startup_s" in r
                    else ""
                )
            )
            lines.append(f"{section:<8} {name:<26} {' '.join(text)} {note}")
    lines.append("targets: " + json.dumps(results["summary"]["targets"]))
    return "\n".join(lines)


def versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("jax", "jaxlib", "jax-cuda12-plugin", "brax", "mujoco", "mujoco-mjx", "flax", "optax"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out


def git_commit() -> dict[str, Any]:
    """The checkout's commit and whether it has uncommitted changes (read-only git; None outside one)."""
    try:
        run = lambda *cmd: subprocess.run(["git", *cmd], capture_output=True, text=True, check=True, timeout=10)
        return {
            "commit": run("rev-parse", "HEAD").stdout.strip(),
            "dirty": bool(run("status", "--porcelain").stdout),
        }
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("results/bench_throughput"), help="output directory")
    p.add_argument("--quick", action="store_true", help="tiny CPU variant on pointmass (defaults in QUICK)")
    p.add_argument("--sections", default=",".join(SECTIONS), help=f"comma list, run in order, of {SECTIONS}")
    p.add_argument("--skip-brax", action="store_true", help="no Brax SAC baseline in the train section")
    p.add_argument("--profile", action="store_true", help="trace one more call of each update/train case")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="TrainConfig override for our programs")
    for name, value in FULL.items():
        kind = type(value) if not isinstance(value, str) else str
        p.add_argument(
            "--" + name.replace("_", "-"),
            type=kind,
            default=None,
            help=f"default {value!r} (quick {QUICK[name]!r})",
        )
    args = p.parse_args(argv)
    for name, value in (QUICK if args.quick else FULL).items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    bad = [s for s in words(args.sections) if s not in SECTIONS]
    if bad:
        raise ValueError(f"--sections {bad} not allowed; allowed: {', '.join(SECTIONS)}")
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the selected sections, print the table, return (and write) the results."""
    args = parse(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    meta = {
        "command": " ".join([sys.executable, *sys.argv] if argv is None else ["bench_throughput.py", *argv]),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "device": jax.devices()[0].device_kind,
        "platform": jax.devices()[0].platform,
        "device_count": jax.device_count(),
        "versions": versions(),
        "git": git_commit(),
        "xla_flags": os.environ.get("XLA_FLAGS"),
        "args": {k: str(v) for k, v in vars(args).items()},
    }
    bench = Bench(args, args.out / JSON_NAME, {"meta": meta, "sections": {}})
    bench.save()
    runners = {
        "compile": section_compile,
        "physics": section_physics,
        "update": section_update,
        "train": section_train,
        "seeds": section_seeds,
    }
    for section in words(args.sections):
        t = time.perf_counter()
        print(f"== {section} (at {bench.elapsed():.0f} s)", flush=True)
        runners[section](bench)
        meta.setdefault("section_s", {})[section] = time.perf_counter() - t
        print(f"== {section}: {time.perf_counter() - t:.1f} s", flush=True)
        bench.save()
    print(table(bench.results), flush=True)
    return bench.results


if __name__ == "__main__":
    main()
