"""Can the four programs of an mnse_jax run be XLA-compiled concurrently in threads? (start-up time)

    python -m benchmarks.compile_concurrency --json $OUT/ant.json --commit-abstract -- env=ant
    python -m benchmarks.compile_concurrency --modes seq,thread -- env=pointmass      # CPU

For every mode, a *fresh* trainer + fresh jitted functions (compile_trainer(make_trainer(config))) are built, so no
jaxpr / lowering / executable cache of an earlier mode can be hit:
  seq    : lower the four on the main thread (timed per program), then Lowered.compile() one after another.
  thread : lower the four on the main thread, then compile the four Lowered in a ThreadPoolExecutor(4).
  pipe   : lower program i on the main thread and submit its compile to the pool at once (trace of i+1
           overlaps the compile of i).
A GIL probe (a pure-Python counting loop on the main thread) runs while the thread-mode compiles are in flight.
Then each mode's executables run init -> prefill -> chunk -> evaluate and the leaves are compared bit for bit.
--reuse-check calls the *jitted* functions of the seq mode with real arrays as run.py does (commit() after init)
and reports, via jax.monitoring events, whether that call lowered and/or XLA-compiled again.
No persistent compilation cache is used (JAX_ENABLE_COMPILATION_CACHE=false, compile_cache=null).
"""

from __future__ import annotations

import os

os.environ["JAX_ENABLE_COMPILATION_CACHE"] = "false"
os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)

import argparse
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jax
import numpy as np

from mnse_jax.config.cli import parse_args
from mnse_jax.runner.provenance import provenance
from mnse_jax.training import make_trainer
from mnse_jax.training.programs import commit, committed_spec, compile_trainer, seed_keys

PROGRAMS = ("init", "prefill", "chunk", "evaluate")

# --- jax.monitoring: count lowerings / backend compiles (to see what a later jit call does)
EVENTS: list[tuple[str, float]] = []


def _listener(event: str, duration: float, **_: object) -> None:
    if "backend_compile" in event or "jaxpr_to_mlir" in event or "jaxpr_trace" in event:
        EVENTS.append((event, duration))


jax.monitoring.register_event_duration_secs_listener(_listener)


def lower_one(fns, name, arg):
    t = time.perf_counter()
    lowered = getattr(fns, name).lower(arg)
    return lowered, time.perf_counter() - t


COMMIT_ABSTRACT = False  # --commit-abstract: lower prefill/chunk/evaluate for committed args, as run.py passes


def next_arg(name, lowered):
    out = lowered.out_info
    out = out[0] if name == "chunk" else out  # chunk returns (state, metrics)
    return committed_spec(out) if COMMIT_ABSTRACT else out


def lower_all(fns, keys):
    lowered, lower_s = {}, {}
    arg = jax.ShapeDtypeStruct(keys.shape, keys.dtype)
    for name in PROGRAMS:
        lowered[name], lower_s[name] = lower_one(fns, name, arg)
        arg = next_arg(name, lowered[name])
    return lowered, lower_s


def system_busy_s():
    """CPU seconds all processes of the machine have used (user+nice+system+irq+softirq+steal), from /proc/stat."""
    f = Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]
    return sum(int(f[i]) for i in (0, 1, 2, 5, 6, 7)) / os.sysconf("SC_CLK_TCK")


def timed_compile(lowered):
    t0 = time.perf_counter()
    compiled = lowered.compile()
    return compiled, time.perf_counter() - t0, t0


class GilProbe:
    """Counts pure-Python loop iterations per second on the calling thread while started."""

    def measure(self, seconds=0.5):
        n, end = 0, time.perf_counter() + seconds
        while time.perf_counter() < end:
            n += 1
        return n / seconds


def mode_seq(config, keys):
    fns = compile_trainer(make_trainer(config))
    lowered, lower_s = lower_all(fns, keys)
    compiled, compile_s = {}, {}
    w0, c0 = time.perf_counter(), time.process_time()
    for name in PROGRAMS:
        compiled[name], compile_s[name], _ = timed_compile(lowered[name])
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return fns, compiled, dict(lower_s=lower_s, compile_s=compile_s, compile_wall_s=wall, compile_cpu_s=cpu)


def mode_thread(config, keys, probe_baseline):
    fns = compile_trainer(make_trainer(config))
    lowered, lower_s = lower_all(fns, keys)
    w0, c0 = time.perf_counter(), time.process_time()
    with ThreadPoolExecutor(max_workers=len(PROGRAMS)) as pool:
        futs = {name: pool.submit(timed_compile, lowered[name]) for name in PROGRAMS}
        probe = GilProbe().measure(0.5)  # main thread runs Python while 4 compiles are in flight
        results = {name: f.result() for name, f in futs.items()}
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    compiled = {n: r[0] for n, r in results.items()}
    return (
        fns,
        compiled,
        dict(
            lower_s=lower_s,
            compile_s_in_thread={n: r[1] for n, r in results.items()},
            compile_wall_s=wall,
            compile_cpu_s=cpu,
            gil_probe_ratio=probe / probe_baseline,  # ~1 (or ~0.5 on 2 busy cores) if the GIL is free; ~0 if held
        ),
    )


def mode_pipe(config, keys):
    fns = compile_trainer(make_trainer(config))
    w0, c0 = time.perf_counter(), time.process_time()
    lower_s, futs = {}, {}
    arg = jax.ShapeDtypeStruct(keys.shape, keys.dtype)
    with ThreadPoolExecutor(max_workers=len(PROGRAMS)) as pool:
        for name in PROGRAMS:
            lowered, lower_s[name] = lower_one(fns, name, arg)
            futs[name] = pool.submit(timed_compile, lowered)
            arg = next_arg(name, lowered)
        lowered_done = time.perf_counter() - w0
        results = {name: f.result() for name, f in futs.items()}
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return (
        fns,
        {n: r[0] for n, r in results.items()},
        dict(
            lower_s=lower_s,
            compile_s_in_thread={n: r[1] for n, r in results.items()},
            all_lowered_at_s=lowered_done,
            lower_plus_compile_wall_s=wall,
            cpu_s=cpu,
        ),
    )


def run_programs(compiled, keys):
    """init -> prefill -> chunk -> evaluate with the AOT executables; returns host copies of the results."""
    state = compiled["init"](keys)
    init_leaves = [np.asarray(x) for x in jax.tree.leaves(state)]
    state = compiled["prefill"](state)  # donated
    prefill_leaves = [np.asarray(x) for x in jax.tree.leaves(state)]
    state, metrics = compiled["chunk"](state)  # donated
    ev = compiled["evaluate"](state)
    return dict(
        init=init_leaves,
        prefill=prefill_leaves,
        chunk_state=[np.asarray(x) for x in jax.tree.leaves(state)],
        chunk_metrics=[np.asarray(x) for x in jax.tree.leaves(metrics)],
        evaluate=[np.asarray(x) for x in jax.tree.leaves(ev)],
    )


def same_bits(a, b):
    out = {}
    for k in a:
        ok = len(a[k]) == len(b[k]) and all(
            x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()
            for x, y in zip(a[k], b[k], strict=True)
        )
        out[k] = ok
    return out


def reuse_check(fns, keys, names):
    """Call the seq mode's jitted functions with real arrays, as run.py does; report relowering/recompiling."""
    out = {}
    state = None
    for name in PROGRAMS:
        fn = getattr(fns, name)
        if name == "init":
            arg = keys
        elif name == "prefill":
            arg = commit(state)
        else:
            arg = state
        if name not in names:
            break
        before_cache, before_ev = fn._cache_size(), len(EVENTS)
        t = time.perf_counter()
        res = jax.block_until_ready(fn(arg))
        dt = time.perf_counter() - t
        ev = EVENTS[before_ev:]
        out[name] = dict(
            first_call_s=dt,
            cache_size_before=before_cache,
            cache_size_after=fn._cache_size(),
            backend_compiles=sum("backend_compile" in e for e, _ in ev),
            backend_compile_s=sum(d for e, d in ev if "backend_compile" in e),
            lowerings=sum("jaxpr_to_mlir" in e for e, _ in ev),
            arg_committed=bool(jax.tree.leaves(arg)[0].committed),
        )
        state = res[0] if name == "chunk" else res
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--modes", default="seq,thread,pipe")
    ap.add_argument("--reuse-check", default="")
    ap.add_argument("--json", default=None)
    ap.add_argument("--commit-abstract", action="store_true")
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args()
    bad = [m for m in a.modes.split(",") if m not in ("seq", "thread", "pipe")]
    if bad:
        ap.error(f"--modes has {bad[0]!r}; allowed: seq, thread, pipe")
    if not a.overrides:
        ap.error("give the run's key=value overrides after --, e.g. -- env=ant")
    global COMMIT_ABSTRACT
    COMMIT_ABSTRACT = a.commit_abstract
    config = parse_args([*a.overrides, "compile_cache=null", "progress=false"])
    assert not jax.config.jax_compilation_cache_dir and not jax.config.jax_enable_compilation_cache
    keys = seed_keys(config)
    report = dict(
        provenance=provenance(),  # a copy without git metadata names its commit in MNSE_COMMIT
        argv=a.overrides,
        cpu_count=os.cpu_count(),
        commit_abstract=a.commit_abstract,
        loadavg_start=Path("/proc/loadavg").read_text().split()[:3],
    )
    probe_baseline = GilProbe().measure(0.5)
    results, compiled_by_mode, fns_by_mode = {}, {}, {}
    for mode in a.modes.split(","):
        t, busy0, own0 = time.perf_counter(), system_busy_s(), time.process_time()
        if mode == "seq":
            fns, compiled, rec = mode_seq(config, keys)
        elif mode == "thread":
            fns, compiled, rec = mode_thread(config, keys, probe_baseline)
        else:
            fns, compiled, rec = mode_pipe(config, keys)
        rec["mode_total_s"] = time.perf_counter() - t
        rec["other_processes_cpu_s"] = (system_busy_s() - busy0) - (time.process_time() - own0)  # noise check
        results[mode], compiled_by_mode[mode], fns_by_mode[mode] = rec, compiled, fns
        print(mode, json.dumps(rec, indent=1), flush=True)
    report["modes"] = results
    outs = {m: run_programs(c, keys) for m, c in compiled_by_mode.items()}
    ref = next(iter(outs))
    report["bitwise_equal_to_" + ref] = {m: same_bits(outs[ref], o) for m, o in outs.items() if m != ref}
    print("bitwise", json.dumps(report["bitwise_equal_to_" + ref]), flush=True)
    if a.reuse_check:
        report["reuse_check"] = reuse_check(fns_by_mode[ref], keys, a.reuse_check.split(","))
        print("reuse", json.dumps(report["reuse_check"], indent=1), flush=True)
    report["loadavg_end"] = Path("/proc/loadavg").read_text().split()[:3]
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    sys.exit(main())
