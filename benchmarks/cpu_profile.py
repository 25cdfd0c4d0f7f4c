"""Where a CPU training step goes: each compiled piece of a vector step timed on its own, in alternating rounds.

    PJRT_NPROC=1 python -m benchmarks.cpu_profile --algos sac,mnse --out results/cpu_profile   # the CPU table's ant
    PJRT_NPROC=1 python -m benchmarks.cpu_profile --algos sac --rounds 3 --out /tmp/p -- env=pointmass num_envs=8

The trainer of each entry (`algo[+key=value...]`, default the CPU table's settings: ant behind saturation at eap 0.4,
`ctrl_cost_on=u`, 128 envs, 2 vmapped seeds, 0.25 updates per env step, 16 evaluation episodes every 50k steps;
trailing `key=value` overrides apply to every entry) is split into programs, each vmapped over the seeds and
jitted as the training chunk runs it: the physics (`env.step` of every env), acting (the policy at the normalized
observations), the replay insert (one vector step's transitions, buffer donated), the replay sampling (the vector
step's minibatches, with normalization), the updates with their sampling (`make_update_agent`), one evaluation,
and the host work of one chunk (its metrics to the host and one JSON line). A few chunks of the real training
program (`train_chunk`) are timed beside them: its time per vector step against the pieces' sum says how much the
fused chunk saves or what the split misses. Every round times each piece once, the pieces taking turns, so that the
machine's load (shared) falls on all of them alike; the report gives medians, each piece's share of a vector step
(the evaluation and host work spread over the vector steps between them) and the load average beside them.
`--variant NAME` also times the update program with one change (`VARIANTS`), side by side in the same rounds.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from benchmarks.records import write_record
from benchmarks.update_cost import parse_entry
from mnse_jax import TrainConfig
from mnse_jax.core import buffer as buffer_lib
from mnse_jax.core.types import Transition
from mnse_jax.training.base import observation_norm
from mnse_jax.training.off_policy import make_off_policy_trainer, make_update_agent
from mnse_jax.training.programs import seed_keys

TABLE = dict(env="ant", actuator="saturation", eap=0.4, ctrl_cost_on="u", num_envs=128, seeds=2, eval_episodes=16)
TABLE_ALGOS = {"sac": {}, "mnse": {"mnse.objective": "joint", "mnse.entropy": "applied"}}
CHUNK_STEPS = 4  # vector steps of the timed training chunk
# name: (config overrides, XLA compiler options) of the update program's variant
VARIANTS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "unroll4": ({"update_unroll": 4}, {}),
    "xnnpack": ({}, {"xla_cpu_use_xnnpack": True}),
    "no_eigen_threads": ({}, {"xla_cpu_multi_thread_eigen": False}),
}


def load() -> float:
    """The 1-minute load average."""
    return float(Path("/proc/loadavg").read_text().split()[0])


def pieces(config: TrainConfig, variant: str | None = None) -> tuple[dict[str, Callable[[], Any]], Any]:
    """{name: a call that runs one piece and blocks}; the state they share is built by `init` and a chunk."""
    trainer = make_off_policy_trainer(config)
    agent, env, norm = trainer.agent, trainer.env, observation_norm(config)
    init = jax.jit(jax.vmap(trainer.init))
    chunk = jax.jit(jax.vmap(trainer.train_chunk), donate_argnums=0)
    box = {"state": init(seed_keys(config))}
    box["state"], metrics = chunk(box["state"])  # fills the buffer with CHUNK_STEPS vector steps
    n, k = config.num_envs, config.updates_per_vector_step
    key = jax.random.PRNGKey(5)
    keys = jax.random.split(key, config.seeds)  # (S, 2)

    one = jax.tree.map(lambda x: x[0], box["state"].agent)
    act_dim = jax.eval_shape(lambda: agent.random_act(one, key, 1))[0].shape[-1]

    def step_physics(env_state: Any, key: jax.Array) -> Any:
        return jax.vmap(env.step)(env_state, jax.random.uniform(key, (n, act_dim), minval=-1.0, maxval=1.0))

    def act(state: Any, key: jax.Array) -> Any:
        return agent.act(state.agent, norm(state.obs_stats, state.env_state.obs), key)

    def insert(buffer: Any, state: Any) -> Any:
        obs = state.env_state.obs  # (E, obs_dim)
        action, extras = agent.random_act(state.agent, jax.random.PRNGKey(0), n)
        row = Transition(obs=obs, action=action, reward=obs[:, 0], discount=obs[:, 0], next_obs=obs, extras=extras)
        return buffer_lib.add(buffer, row)

    def sample(state: Any, key: jax.Array) -> Any:
        def one(_: None, k_: jax.Array) -> tuple[None, Any]:
            b = buffer_lib.sample(state.buffer, k_, config.batch_size)
            return None, (norm(state.obs_stats, b.obs), norm(state.obs_stats, b.next_obs), b.action)

        return jax.lax.scan(one, None, jax.random.split(key, k))[1]

    def updater(cfg: TrainConfig) -> Callable[[Any, jax.Array], Any]:
        update_agent = make_update_agent(cfg, agent)
        return lambda state, key: update_agent(state, key)[0].agent

    v = jax.vmap
    jitted = {
        "physics": jax.jit(v(step_physics)),
        "act": jax.jit(v(act)),
        "insert": jax.jit(v(insert), donate_argnums=0),
        "sample": jax.jit(v(sample)),
        "update": jax.jit(v(updater(config))),
        "evaluate": jax.jit(v(trainer.evaluate)),
    }
    if variant:
        overrides, options = VARIANTS[variant]
        fn = jax.jit(v(updater(dataclasses.replace(config, **overrides))))
        compiled = fn.lower(box["state"], keys).compile(compiler_options=options or None)
        jitted["update_" + variant] = compiled

    def call(name: str) -> Callable[[], Any]:
        fn = jitted[name]
        if name == "insert":
            return lambda: box.update(
                state=box["state"].replace(buffer=jax.block_until_ready(fn(box["state"].buffer, box["state"])))
            )
        if name in ("physics",):
            return lambda: jax.block_until_ready(fn(box["state"].env_state, keys))
        if name == "evaluate":
            return lambda: jax.block_until_ready(fn(box["state"]))
        return lambda: jax.block_until_ready(fn(box["state"], keys))

    def run_chunk() -> None:
        box["state"], box["metrics"] = jax.block_until_ready(chunk(box["state"]))

    def host() -> None:
        values = jax.tree.map(lambda x: np.asarray(x).tolist(), jax.device_get(box["metrics"]))
        json.dumps({"env_steps": 0, **values})

    box["metrics"] = metrics
    calls = {name: call(name) for name in jitted}
    return {**calls, "chunk": run_chunk, "host": host}, box


PER_CALL = {"chunk": CHUNK_STEPS}  # vector steps one call covers (evaluation and host: set per config)


def summary(times: dict[str, list[float]], config: TrainConfig, table_log: int, table_eval: int) -> dict[str, Any]:
    """Median seconds per call and per vector step, and each piece's share of the pieces' vector step."""
    per_call = {name: float(np.median(t)) for name, t in times.items()}
    spread = {"evaluate": table_eval / config.num_envs, "host": table_log / config.num_envs, **PER_CALL}
    per_step = {name: s / spread.get(name, 1) for name, s in per_call.items()}
    per_step["update_only"] = per_step["update"] - per_step["sample"]  # the updates without their sampling
    parts = ("physics", "act", "insert", "sample", "update_only", "evaluate", "host")
    total = sum(per_step[p] for p in parts)
    out = {
        "seconds_per_call": per_call,
        "seconds_per_vector_step": per_step,
        "share_of_vector_step": {p: per_step[p] / total for p in parts},
        "pieces_sum_s": total,
        "chunk_over_pieces": per_step["chunk"] / (total - per_step["evaluate"] - per_step["host"]),
        "vector_steps_per_call": spread,
    }
    for name in per_step:
        if name.startswith("update_") and name != "update_only":
            out[f"{name}_over_update"] = per_call[name] / per_call["update"]
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algos", default="sac,mnse", help="comma-separated entries algo[+key=value...]")
    parser.add_argument("--rounds", type=int, default=5, help="rounds; each times every piece once")
    parser.add_argument("--variant", default=None, help=f"also time the update with one change: {', '.join(VARIANTS)}")
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("overrides", nargs="*", help="key=value settings for every entry (after --)")
    a = parser.parse_args(argv)
    if a.variant is not None and a.variant not in VARIANTS:
        parser.error(f"--variant={a.variant!r}: allowed are {', '.join(VARIANTS)}")
    if a.rounds < 1:
        parser.error(f"--rounds={a.rounds}: allowed is a positive number of rounds")
    common = dict(parse_entry("x+" + "+".join(a.overrides))[1]) if a.overrides else {}
    built, configs, loads = {}, {}, [load()]
    for entry in [x for x in a.algos.split(",") if x]:
        algo, keys = parse_entry(entry)
        settings = {**TABLE, **TABLE_ALGOS.get(algo, {}), **keys, **common}
        n = int(settings["num_envs"])
        try:
            configs[entry] = TrainConfig.from_preset(
                "fast", algo=algo, **{**settings, "log_every": n * CHUNK_STEPS, "eval_every": n * CHUNK_STEPS}
            )
        except (ValueError, TypeError) as err:
            print(f"error: --algos entry {entry!r}: {err}", file=sys.stderr)
            raise SystemExit(2) from None
        t0 = time.perf_counter()
        built[entry] = pieces(configs[entry], a.variant)[0]
        print(f"{entry}: built and compiled in {time.perf_counter() - t0:.0f} s", flush=True)
    for calls in built.values():  # the first call of a jitted piece compiles it: not timed
        for call in calls.values():
            call()
    times = {e: {name: [] for name in calls} for e, calls in built.items()}
    for _ in range(a.rounds):
        for entry, calls in built.items():
            for name, call in calls.items():
                t0 = time.perf_counter()
                call()
                times[entry][name].append(time.perf_counter() - t0)
        loads.append(load())
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "samples.json").write_text(json.dumps({"loadavg_1min": loads, "samples_s": times}, indent=2) + "\n")
    results = {}
    for entry in built:
        table = TrainConfig.from_preset("fast", **{**TABLE, **common})
        results[entry] = summary(times[entry], configs[entry], table.log_every, table.eval_every)
        r = results[entry]
        print(
            f"{entry}: s / vector step (share)  "
            + "  ".join(
                f"{p} {r['seconds_per_vector_step'][p]:.4f} ({s:.1%})" for p, s in r["share_of_vector_step"].items()
            )
        )
        print(
            f"  chunk {r['seconds_per_vector_step']['chunk']:.4f} s / vector step"
            f" = {r['chunk_over_pieces']:.3f} x its pieces"
        )
        for k, v in r.items():
            if k.endswith("_over_update"):
                print(f"  {k}: {v:.3f}")
    first = next(iter(results))
    for r in results.values():
        r["vector_step_over_first"] = (
            r["seconds_per_vector_step"]["chunk"] / results[first]["seconds_per_vector_step"]["chunk"]
        )
    return write_record(
        a.out,
        "cpu_profile.json",
        "benchmarks.cpu_profile",
        argv,
        settings={**TABLE, **common, "rounds": a.rounds, "chunk_vector_steps": CHUNK_STEPS},
        loadavg_1min=loads,
        pjrt_nproc=os.environ.get("PJRT_NPROC"),
        algos=results,
        samples_s=times,
    )


if __name__ == "__main__":
    main()
