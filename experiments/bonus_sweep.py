"""The bonus-coefficient sweep of NovelD or MinRed (paper App. E: 5e-3 to 5e-1) as ONE compiled program.

    python experiments/bonus_sweep.py --algo noveld --out results/sweep_noveld_ant -- env=ant eap=0.4 seeds=3
    python experiments/bonus_sweep.py --algo minred --smoke --out /tmp/sweep     # CPU, pointmass, 1-2 min

`bonus_coef` is a leaf of the agent state, so `train(key, coef)` is the trainer's whole run with that leaf set
after `init`; `jax.jit(jax.vmap(train))` over the flattened (coefficient, seed) grid trains every pair in one
program, the same way the host loop vmaps seeds. Extra `key=value` arguments after `--` go to the TrainConfig.
Writes `summary.json` under --out: command, date, device, config, and per coefficient the final evaluation
return and next-state entropy per seed (with rliable-style aggregates) and the mean evaluation curve.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mnse_jax.cli import parse_args
from mnse_jax.config import TrainConfig
from mnse_jax.stats import summarize
from mnse_jax.trainer import TrainState, make_trainer, scan_chunks
from mnse_jax.types import Metrics

COEFS = (5e-3, 1.5e-2, 5e-2, 1.5e-1, 5e-1)
SMOKE = (  # seconds on a CPU: pointmass, tiny networks, a few chunks
    "preset=smoke",
    "env=pointmass",
    "num_envs=8",
    "hidden=[32,32]",
    "bonus_hidden=[32,32]",
    "total_steps=2400",
    "learning_starts=400",
    "log_every=400",
    "episode_length=50",
    "eval_episodes=4",
    "nse_states=2",
    "nse_samples=16",
    "seeds=2",
)


def make_sweep_train(config: TrainConfig) -> Callable[[jax.Array, jax.Array], tuple[TrainState, Metrics]]:
    """`train(key, coef)`: the whole run of `config`, the agent's `bonus_coef` set to the traced `coef`."""
    if config.algo not in ("noveld", "minred"):
        raise ValueError(f"algo={config.algo!r} has no bonus_coef; allowed: noveld, minred")
    trainer = make_trainer(config)

    def train(key: jax.Array, coef: jax.Array) -> tuple[TrainState, Metrics]:
        state = trainer.init(key)
        state = state.replace(agent=state.agent.replace(bonus_coef=jnp.asarray(coef, jnp.float32)))
        return scan_chunks(trainer.prefill(state), trainer.train_chunk, trainer.evaluate, config.num_chunks)

    return train


def run_sweep(config: TrainConfig, coefs: Sequence[float]) -> Metrics:
    """Metrics with leading axes (len(coefs), config.seeds); seed i uses PRNGKey(config.seed + i)."""
    keys = jnp.stack([jax.random.PRNGKey(config.seed + i) for i in range(config.seeds)])  # (S, 2)
    grid_keys = jnp.tile(keys, (len(coefs), 1))  # (C * S, 2), coefficient-major
    grid_coefs = jnp.repeat(jnp.asarray(coefs, jnp.float32), config.seeds)  # (C * S,)
    _, metrics = jax.jit(jax.vmap(make_sweep_train(config)))(grid_keys, grid_coefs)
    return jax.tree.map(lambda x: np.asarray(x).reshape(len(coefs), config.seeds, *x.shape[1:]), metrics)


def summary_of(config: TrainConfig, coefs: Sequence[float], metrics: Metrics, wall_s: float) -> dict:
    """JSON-ready record of the sweep: final values per seed and mean curves per coefficient."""
    per_coef = {}
    for i, coef in enumerate(coefs):
        final = metrics["eval/episode_return"][i, :, -1].astype(float).tolist()
        per_coef[f"{coef:g}"] = {
            "final_eval_return": final,
            "final_eval_return_summary": summarize(final) if len(final) > 1 else None,
            "final_next_state_entropy": metrics["eval/next_state_entropy"][i, :, -1].astype(float).tolist(),
            "final_bonus_mean": metrics["bonus_mean"][i, :, -1].astype(float).tolist(),
            "eval_return_curve": metrics["eval/episode_return"][i].mean(axis=0).astype(float).tolist(),
        }
    return {
        "command": " ".join(sys.argv),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "device": str(jax.devices()[0].device_kind),
        "versions": {"jax": jax.__version__, "python": platform.python_version()},
        "wall_s": wall_s,
        "env_steps": metrics["env_steps"][0, 0].astype(int).tolist(),
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(config).items()},
        "coefs": list(coefs),
        "results": per_coef,
        "best_coef_by_mean_final_return": max(per_coef, key=lambda c: np.mean(per_coef[c]["final_eval_return"])),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=("noveld", "minred"), required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--coefs", default=",".join(f"{c:g}" for c in COEFS), help="comma-separated")
    parser.add_argument("--smoke", action="store_true", help="CPU smoke test on pointmass, tiny sizes")
    parser.add_argument("overrides", nargs="*", help="extra key=value TrainConfig overrides")
    args = parser.parse_args(argv)
    config = parse_args([*(SMOKE if args.smoke else ()), f"algo={args.algo}", "progress=false", *args.overrides])
    coefs = [float(c) for c in args.coefs.split(",")]
    start = time.perf_counter()
    metrics = run_sweep(config, coefs)
    summary = summary_of(config, coefs, metrics, time.perf_counter() - start)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    for coef, result in summary["results"].items():
        print(f"bonus_coef={coef}: final eval return {result['final_eval_return']}", flush=True)
    return summary


if __name__ == "__main__":
    main()
