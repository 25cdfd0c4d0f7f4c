"""XLA's cost analysis of one gradient update per algorithm: FLOPs and bytes accessed (the MNSE cost target).

    python -m benchmarks.update_cost --out results/update_cost            # ant sizes, batch 256, 256x256
    python -m benchmarks.update_cost --algos sac,mnse,td3 --obs 17 --act 6 --out /tmp/c

Lowers and compiles `agent.update` (the fused update the training program runs, on a zero batch) for each
algorithm with the given sizes and prints, per algorithm, XLA's FLOP and byte counts of the compiled program and
their ratio to the first algorithm's. These counts fix what a compute- or bandwidth-bound update (many vmapped seeds)
can cost at best, whatever the kernels: MNSE's second network (the inverse-dynamics model, its step and its second
forward) is arithmetic SAC does not have. No timing; runs on any backend (the counts are the compiled program's,
so they can differ slightly between backends). Writes `--out/update_cost.json` with its provenance (command, date,
device, versions, commit).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

from benchmarks.throughput.settings import hidden_sizes
from mnse_jax import TrainConfig
from mnse_jax.agents import make_agent
from mnse_jax.provenance import provenance
from mnse_jax.types import Transition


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


def update_cost(config: TrainConfig, obs: int, act: int) -> dict[str, float]:
    """FLOPs and bytes accessed of one compiled `agent.update` (XLA's cost analysis)."""
    agent = make_agent(config, obs, act)
    state = agent.init(jax.random.PRNGKey(0))
    compiled = jax.jit(agent.update).lower(state, zero_batch(config, obs, act), jax.random.PRNGKey(1)).compile()
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return {"flops": float(cost["flops"]), "bytes_accessed": float(cost.get("bytes accessed", 0.0))}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algos", default="sac,mnse", help="comma-separated off-policy algos; the first is the base")
    parser.add_argument("--obs", type=int, default=27, help="observation size (ant: 27)")
    parser.add_argument("--act", type=int, default=8, help="action size (ant: 8)")
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--hidden", default="256,256", help="hidden widths of every network")
    parser.add_argument("--out", required=True, type=Path)
    a = parser.parse_args(argv)
    hidden = tuple(int(w) for w in a.hidden.split(","))
    algos = [x for x in a.algos.split(",") if x]
    if not algos or any(x == "ppo" for x in algos):
        parser.error(f"--algos={a.algos!r}: allowed are comma-separated off-policy algos (sac, mnse, td3, ...)")
    results: dict[str, dict[str, float]] = {}
    for algo in algos:
        config = TrainConfig.from_preset("fast", env="ant", algo=algo, batch_size=a.batch, **hidden_sizes(algo, hidden))
        results[algo] = update_cost(config, a.obs, a.act)
    base = results[algos[0]]
    print(f"{'algo':8s} {'MFLOP / update':>15s} {'MB accessed':>12s} {'FLOPs / ' + algos[0]:>12s}")
    for algo, r in results.items():
        r["flops_over_base"] = r["flops"] / base["flops"]
        r["bytes_over_base"] = r["bytes_accessed"] / max(base["bytes_accessed"], 1.0)
        print(f"{algo:8s} {r['flops'] / 1e6:15.1f} {r['bytes_accessed'] / 1e6:12.1f} {r['flops_over_base']:12.3f}")
    record = {
        "provenance": provenance(None if argv is None else ["python", "-m", "benchmarks.update_cost", *argv]),
        "sizes": {"obs": a.obs, "act": a.act, "batch": a.batch, "hidden": list(hidden)},
        "algos": results,
    }
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "update_cost.json").write_text(json.dumps(record, indent=2) + "\n")
    return record


if __name__ == "__main__":
    main()
