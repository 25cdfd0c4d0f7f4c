"""Physics throughput of the Meta-World tasks on MJX-Warp: env steps/s of a jitted scan over vmapped env steps.

    python -m benchmarks.metaworld_physics --out results/metaworld_physics            # 128 and 1024 worlds
    python -m benchmarks.metaworld_physics --out /tmp/mw --worlds 4 --steps 5 --tasks pick-place   # CPU smoke

Per task and world count: one compile (timed), then `--repeats` timed scans of `--steps` env steps (each 5 physics
steps) with uniform random actions, bare env (no actuator or episode wrappers). Prints a table and writes
`--out/metaworld_physics.json` (with provenance) after every case, so a stopped run keeps what finished.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np

from mnse_jax.envs.metaworld import TASKS, make_sawyer
from mnse_jax.envs.metaworld.model import FRAME_SKIP
from mnse_jax.runner.provenance import provenance


def measure(name: str, worlds: int, steps: int, repeats: int) -> dict:
    """Compile and run `steps` vmapped env steps of task `name` over `worlds` worlds; seconds and rates."""
    env = make_sawyer(name, max_worlds=worlds)
    reset = jax.jit(jax.vmap(env.reset))

    @jax.jit
    def rollout(state, key):
        def body(s, k):
            action = jax.random.uniform(k, (worlds, 4), minval=-1.0, maxval=1.0)
            s = jax.vmap(env.step)(s, action)
            return s, s.reward

        return jax.lax.scan(body, state, jax.random.split(key, steps))

    state = jax.block_until_ready(reset(jax.random.split(jax.random.PRNGKey(0), worlds)))
    start = time.perf_counter()
    state, _ = jax.block_until_ready(rollout(state, jax.random.PRNGKey(1)))
    first = time.perf_counter() - start
    times = []
    for r in range(repeats):
        start = time.perf_counter()
        state, rewards = jax.block_until_ready(rollout(state, jax.random.PRNGKey(2 + r)))
        times.append(time.perf_counter() - start)
    best = min(times)
    return {
        "task": name,
        "worlds": worlds,
        "steps": steps,
        "compile_and_first_s": first,
        "seconds": times,
        "env_steps_per_s": worlds * steps / best,
        "physics_steps_per_s": worlds * steps * FRAME_SKIP / best,
        "finite": bool(np.all(np.isfinite(np.asarray(rewards)))),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    parser.add_argument("--worlds", type=int, nargs="+", default=[128, 1024])
    parser.add_argument("--steps", type=int, default=200, help="env steps per timed scan")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    command = None if argv is None else ["python", "-m", "benchmarks.metaworld_physics", *argv]
    result = {"provenance": provenance(command), "cases": []}
    print(f"{'task':<12} {'worlds':>6} {'compile s':>10} {'env steps/s':>12} {'physics steps/s':>16}")
    for name in args.tasks:
        for worlds in args.worlds:
            case = measure(name, worlds, args.steps, args.repeats)
            result["cases"].append(case)
            (args.out / "metaworld_physics.json").write_text(json.dumps(result, indent=2))
            print(
                f"{name:<12} {worlds:>6} {case['compile_and_first_s']:>10.1f} {case['env_steps_per_s']:>12.0f} "
                f"{case['physics_steps_per_s']:>16.0f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
