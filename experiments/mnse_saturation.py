"""MNSE against SAC behind a saturating actuator at eap 0.4: one configuration per process, K vmapped seeds.

    python -m experiments.mnse_saturation --out results/mnse_saturation --config ant_u_mnse
    python -m experiments.mnse_saturation --list

Configurations `<env>_<ctrl_cost_on>_<method>`: env ant or halfcheetah (saturation, eap 0.4), ctrl_cost_on y or u,
method sac, mnse (the default estimator, `model`) or mnse_paper (Eq. 13). Each call trains one configuration into
`--out/<config>/` (metrics.jsonl streams chunk by chunk, so a killed job keeps its finished chunks) and merges its
summary into `--out/summary.json`: final evaluation returns per seed with a 95 % bootstrap interval, evaluation
episode lengths, the redundant share of applied actions, the slope range of the map (MNSE) and the kNN next-state
entropy. Extra `key=value` arguments go to the TrainConfig (e.g. `total_steps=20000` for a smoke test).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from experiments.compare_algos import header, train_and_summarize
from mnse_jax.metrics import read_metrics

METHODS = {
    "sac": ["algo=sac"],
    "mnse": ["algo=mnse", "mnse.theta_estimator=model"],
    "mnse_paper": ["algo=mnse", "mnse.theta_estimator=paper"],
}
SETTINGS = {"ant_y": ("ant", "y"), "ant_u": ("ant", "u"), "halfcheetah_y": ("halfcheetah", "y")}
CONFIGS = {f"{s}_{m}": (s, m) for s in SETTINGS for m in METHODS}


def config_args(name: str, seeds: int, steps: int, env: str | None = None) -> list[str]:
    """The `key=value` arguments of configuration `name` (`env` replaces its environment, for a smoke test)."""
    setting, method = CONFIGS[name]
    env_name, cost_on = SETTINGS[setting]
    return run_keys(env or env_name, "saturation", method, seeds, steps, f"ctrl_cost_on={cost_on}")


def run_keys(env: str, actuator: str, method: str, seeds: int, steps: int, *extra: str) -> list[str]:
    """One configuration's `key=value` list: `env` behind `actuator` at eap 0.4, the `extra` keys, `seeds` vmapped
    seeds of `steps` env steps (a checkpoint only at the end) and the keys of `method` (a name of METHODS)."""
    return [
        f"env={env}",
        f"actuator={actuator}",
        "eap=0.4",
        *extra,
        f"seeds={seeds}",
        f"total_steps={steps}",
        f"checkpoint_every={10 * steps}",
        *METHODS[method],
    ]


def extra_metrics(run_dir: Path) -> dict:
    """Final evaluation episode lengths, and the map's slope range, training redundant share and training success
    rate where logged."""
    records = read_metrics(run_dir / "metrics.jsonl")
    last = lambda key: next((r[key] for r in reversed(records) if key in r), None)
    keys = ("eval/episode_length", "slope_min", "slope_max", "redundant_fraction", "train/success_rate")
    out = {key: last(key) for key in keys}
    lengths = out["eval/episode_length"]
    if lengths is not None:
        out["eval_episode_length_median"] = float(np.median(lengths))
    return out


def main() -> None:
    config_cli(__doc__, Path("results/mnse_saturation"), CONFIGS, config_args, env_option=True)


def config_cli(
    doc: str | None,
    default_out: Path,
    configs: Mapping[str, object],
    make_args: Callable[..., list[str]],
    env_option: bool = False,
) -> None:
    """The command line of a one-configuration-per-process experiment: ``--config NAME`` trains ``make_args(name,
    seeds, steps[, env])`` plus the extra ``key=value`` overrides into ``--out/NAME``; ``--list`` (or no
    ``--config``) prints the names. ``env_option`` adds ``--env`` (replace the configuration's env)."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=default_out)
    parser.add_argument("--config", choices=sorted(configs))
    parser.add_argument("--list", action="store_true", help="print the configuration names and exit")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=1_000_000)
    if env_option:
        parser.add_argument("--env", default=None, help="replace the configuration's env (pointmass: a smoke test)")
    parser.add_argument("overrides", nargs="*", help="extra key=value TrainConfig overrides")
    args = parser.parse_args()
    if args.list or args.config is None:
        print("\n".join(sorted(configs)))
        return
    env = (args.env,) if env_option else ()
    train_config(args.config, [*make_args(args.config, args.seeds, args.steps, *env), *args.overrides], args.out)


def train_config(name: str, keys: list[str], out: Path) -> None:
    """Train configuration ``name`` (its ``key=value`` list) into ``out/name`` and merge it into out/summary.json."""
    out.mkdir(parents=True, exist_ok=True)
    result = train_and_summarize(keys, out / name)
    result.update(extra_metrics(out / name))
    path = out / "summary.json"
    summary = json.loads(path.read_text()) if path.exists() else header()
    summary["runs"][name] = {**result, "header": header()}  # each config's own command, date and device
    path.write_text(json.dumps(summary, indent=2))
    print(name, json.dumps({k: v for k, v in result.items() if k not in ("config", "curves")}), flush=True)


if __name__ == "__main__":
    main()
