"""XLA's cost analysis of one gradient update per algorithm: FLOPs and bytes accessed (the MNSE cost target).

    python -m benchmarks.update_cost --out results/update_cost            # ant sizes, batch 256, 256x256
    python -m benchmarks.update_cost --algos sac,mnse,td3 --obs 17 --act 6 --out /tmp/c
    python -m benchmarks.update_cost --algos sac,mnse,mnse+mnse.objective=paper+mnse.entropy=inner --time-reps 200

An entry `algo+key=value+...` is that algorithm with the TrainConfig overrides (labelled by the whole entry).

Lowers and compiles `agent.update` (the fused update the training program runs, on a zero batch) for each
algorithm with the given sizes and prints, per algorithm, XLA's FLOP and byte counts of the compiled program and
their ratio to the first algorithm's. An agent whose updates take turns (`Agent.cycle`, e.g. MNSE with
`mnse.model_every=k`) counts its cycle's total over the cycle's length, each distinct function compiled once, and
the JSON names that length as `cycle`. These counts fix what a compute- or bandwidth-bound update (many vmapped seeds)
can cost at best, whatever the kernels: MNSE's second network (the inverse-dynamics model, its step and its second
forward) is arithmetic SAC does not have. Runs on any backend (the counts are the compiled program's, so they can
differ slightly between backends). `--time-reps N` also times N calls of each compiled update, the entries taking
turns in rounds of 10 so that they share the machine's load, and reports the median seconds per update and its ratio
to the first entry's (a ratio measured in one process, the only speed comparison this supports). Writes
`--out/update_cost.json` with its provenance (command, date, device, versions, commit).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

from benchmarks.records import write_record
from benchmarks.throughput.settings import hidden_sizes
from mnse_jax import TrainConfig
from mnse_jax.core.types import Transition
from mnse_jax.training.off_policy import make_agent


def zero_batch(config: TrainConfig, obs: int, act: int) -> Transition:
    """A minibatch of zeros with the fields every off-policy agent reads (MNSE also the inner action `e`)."""
    b = config.batch_size
    extras = {"e": jnp.zeros((b, act))} if config.algo == "mnse" else {}
    return Transition(
        obs=jnp.zeros((b, obs)),
        action=jnp.zeros((b, act)),
        reward=jnp.zeros(b),
        discount=jnp.ones(b),
        next_obs=jnp.zeros((b, obs)),
        extras=extras,
    )


def update_cost(programs: list[tuple[Any, tuple[Any, ...], float]]) -> dict[str, float]:
    """FLOPs and bytes accessed of one update, from `compiled_cycle`'s programs (XLA's cost analysis): for an agent
    with a `cycle`, the cycle's total over its length."""
    out = {"flops": 0.0, "bytes_accessed": 0.0}
    for compiled, _, share in programs:
        cost = compiled.cost_analysis()
        cost = cost[0] if isinstance(cost, list) else cost
        out["flops"] += share * float(cost["flops"])
        out["bytes_accessed"] += share * float(cost.get("bytes accessed", 0.0))
    return out


def parse_entry(entry: str) -> tuple[str, dict[str, Any]]:
    """`algo+key=value+...` -> (algo, overrides); values are read as YAML scalars (numbers, booleans, strings)."""
    import yaml

    algo, *pairs = entry.split("+")
    overrides = {}
    for pair in pairs:
        key, eq, value = pair.partition("=")
        if not eq:
            raise ValueError(f"--algos entry {entry!r}: {pair!r} is not key=value")
        overrides[key] = yaml.safe_load(value)
    return algo, overrides


def compiled_cycle(config: TrainConfig, obs: int, act: int) -> tuple[list[tuple[Any, tuple[Any, ...], float]], int]:
    """(compiled function, its arguments, its share of the updates) for each distinct function of the agent's
    `update_cycle` (`[(agent.update, args, 1.0)]` without a cycle), and the length of its `cycle` (0 without one)."""
    agent = make_agent(config, obs, act)
    args = (agent.init(jax.random.PRNGKey(0)), zero_batch(config, obs, act), jax.random.PRNGKey(1))
    cycle = agent.update_cycle
    distinct = {id(fn): fn for fn in cycle}
    programs = [
        (jax.jit(fn).lower(*args).compile(), args, sum(f is fn for f in cycle) / len(cycle)) for fn in distinct.values()
    ]
    return programs, len(agent.cycle)


def time_updates(programs: dict[str, list[tuple[Any, tuple[Any, ...], float]]], reps: int) -> dict[str, float]:
    """Median seconds per update of each entry (`compiled_cycle`'s programs); they take turns in rounds of 10 calls."""
    import time

    import numpy as np

    samples: dict[str, list[float]] = {label: [] for label in programs}
    for parts in programs.values():
        for fn, args, _ in parts:
            jax.block_until_ready(fn(*args))  # warm up
    for _ in range(max(1, reps // 10)):
        for label, parts in programs.items():
            seconds = 0.0  # a cycle's mean over its functions, each weighted by its share
            for fn, args, share in parts:
                t0 = time.perf_counter()
                for _ in range(10):
                    out = fn(*args)
                jax.block_until_ready(out)
                seconds += share * (time.perf_counter() - t0) / 10
            samples[label].append(seconds)
    return {label: float(np.median(v)) for label, v in samples.items()}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algos", default="sac,mnse", help="comma-separated off-policy algos; the first is the base")
    parser.add_argument("--obs", type=int, default=27, help="observation size (ant: 27)")
    parser.add_argument("--act", type=int, default=8, help="action size (ant: 8)")
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--hidden", default="256,256", help="hidden widths of every network")
    parser.add_argument("--time-reps", type=int, default=0, help="also time this many calls of each update")
    parser.add_argument("--out", required=True, type=Path)
    a = parser.parse_args(argv)
    hidden = tuple(int(w) for w in a.hidden.split(","))
    algos = [x for x in a.algos.split(",") if x]
    if not algos or any(x.split("+")[0] == "ppo" for x in algos):
        parser.error(f"--algos={a.algos!r}: allowed are comma-separated off-policy algos (sac, mnse, td3, ...)")
    results: dict[str, dict[str, float]] = {}
    programs = {}
    for entry in algos:
        algo, overrides = parse_entry(entry)
        keys = {**hidden_sizes(algo, hidden), **overrides}  # an entry's own keys win over --hidden
        config = TrainConfig.from_preset("fast", env="ant", algo=algo, batch_size=a.batch, **keys)
        programs[entry], cycle = compiled_cycle(config, a.obs, a.act)
        results[entry] = {**update_cost(programs[entry]), **({"cycle": cycle} if cycle else {})}
    for entry, seconds in (time_updates(programs, a.time_reps) if a.time_reps else {}).items():
        results[entry]["seconds_per_update"] = seconds
    base = results[algos[0]]
    width = max(8, *(len(x) for x in algos))
    print(f"{'algo':{width}s} {'MFLOP / update':>15s} {'MB accessed':>12s} {'FLOPs / base':>12s} {'time / base':>12s}")
    for entry, r in results.items():
        r["flops_over_base"] = r["flops"] / base["flops"]
        r["bytes_over_base"] = r["bytes_accessed"] / max(base["bytes_accessed"], 1.0)
        if "seconds_per_update" in r:
            r["time_over_base"] = r["seconds_per_update"] / base["seconds_per_update"]
        ratio = f"{r['time_over_base']:12.3f}" if "time_over_base" in r else f"{'-':>12s}"
        mflop, mb = r["flops"] / 1e6, r["bytes_accessed"] / 1e6
        print(f"{entry:{width}s} {mflop:15.1f} {mb:12.1f} {r['flops_over_base']:12.3f} {ratio}")
    sizes = {"obs": a.obs, "act": a.act, "batch": a.batch, "hidden": list(hidden)}
    return write_record(a.out, "update_cost.json", "benchmarks.update_cost", argv, sizes=sizes, algos=results)


if __name__ == "__main__":
    main()
