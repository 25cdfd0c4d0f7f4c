"""Reward per step and episode length of fixed exploration policies behind an actuator (docs/results.md).

    python -m experiments.exploration_check --out results/ant_exploration_check            # CPU

For each eap in --eaps and each policy (zero action; uniform u in [-1, 1], as during learning starts; 0.3 x
uniform), it steps --envs environments of `mnse_jax.envs.make(env, actuator=..., eap=..., auto_reset=False)` for
--steps steps and reports the mean episode length (capped at --steps) and the mean reward per lived step. This is
what shows that uniform exploration behind saturation at eap 0.4 ends ant episodes early at a negative reward.
Writes `exploration_check.json` (with its provenance: command, date, device, versions, commit) and prints one line
per case.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp

from mnse_jax.envs import make
from mnse_jax.runner.provenance import provenance

POLICIES = {"zero": 0.0, "uniform": 1.0, "small": 0.3}  # scale of a uniform action in [-1, 1]


def check(env_name: str, actuator: str, eap: float, scale: float, n: int, steps: int, seed: int) -> dict:
    """Mean episode length and reward per lived step of `scale * uniform` actions, from `n` resets."""
    env = make(env_name, actuator=actuator, eap=eap, auto_reset=False)
    act_size = env.action_size

    def body(carry: tuple, key: jax.Array) -> tuple[tuple, None]:
        state, alive, total, length = carry
        u = scale * jax.random.uniform(key, (n, act_size), minval=-1.0, maxval=1.0)
        state = jax.vmap(env.step)(state, u)
        return (state, alive * (1.0 - state.done), total + alive * state.reward, length + alive), None

    @jax.jit
    def rollout(key: jax.Array) -> tuple[jax.Array, jax.Array]:
        reset_key, step_key = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(reset_key, n))
        ones = jnp.ones((n,))
        carry = (state, ones, 0.0 * ones, 0.0 * ones)
        (_, _, total, length), _ = jax.lax.scan(body, carry, jax.random.split(step_key, steps))
        return total, length

    total, length = rollout(jax.random.PRNGKey(seed))
    return {
        "episode_length": float(jnp.mean(length)),
        "reward_per_step": float(jnp.mean(total / length)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--env", default="ant")
    parser.add_argument("--actuator", default="saturation")
    parser.add_argument("--eaps", default="1.0,0.4")
    parser.add_argument("--envs", type=int, default=32)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {"provenance": provenance(), "cases": {}}
    for eap in (float(e) for e in args.eaps.split(",")):
        for name, scale in POLICIES.items():
            result = check(args.env, args.actuator, eap, scale, args.envs, args.steps, args.seed)
            summary["cases"][f"eap{eap:g}/{name}"] = result
            print(f"eap={eap:g} {name:<8} {json.dumps(result)}", flush=True)
            (args.out / "exploration_check.json").write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()
