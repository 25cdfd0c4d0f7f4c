"""MNSE, SAC and their controls behind a nonlinear actuator: one configuration per process, K vmapped seeds.

    python -m experiments.mnse_saturation --out results/mnse_saturation --config ant_u_mnse
    python -m experiments.mnse_saturation --list

Configurations `<setting>_<method>`: settings ant_y, ant_u, halfcheetah_y (saturation at eap 0.4, the control cost on
y or u) and hopper_dz (dead zone at eap 0.2, table 2); methods sac, sac_oracle (SAC through the fixed map onto the
actuator's effective range), mnse (the gap alone through the forward model), mnse_paper (Eq. 13), mnse_joint
(Eq. 9: theta on Q + alpha * gap, applied-action entropy), mnse_joint_inner (the same, inner-policy entropy), mnse_q
(the joint objective with gap weight 0: theta on Q alone) and mnse_frozen (theta held at the identity). Each call trains one configuration into `--out/<config>/` (metrics.jsonl
streams chunk by chunk, so a killed job keeps its finished chunks) and merges its summary into `--out/summary.json`:
final evaluation returns per seed with a 95 % bootstrap interval, evaluation episode lengths, the redundant share of
applied actions, the slope range of the map (MNSE), alpha, the entropies, q_mean (training, last chunk) and the kNN
next-state entropy. Extra `key=value` arguments go to the TrainConfig (e.g. `total_steps=20000` for a smoke test).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from experiments.compare_algos import header, train_and_summarize
from mnse_jax.agents.mnse.config import ALGORITHM_1_KEYS
from mnse_jax.host.metrics import read_metrics

METHODS = {
    "sac": ["algo=sac"],
    "sac_oracle": ["algo=sac", "oracle_map=true"],  # the fixed map onto the effective range: the ceiling
    "sac_noise": ["algo=sac", "sac.target_entropy_shift=actuator"],  # the oracle's torque noise, no map
    # Algorithm 1 names its objective and its entropy: the package's defaults are now joint and applied.
    "mnse": ["algo=mnse", "mnse.theta_estimator=model", *ALGORITHM_1_KEYS],  # the gap alone
    "mnse_paper": ["algo=mnse", "mnse.theta_estimator=paper", *ALGORITHM_1_KEYS],  # Eq. 13
    "mnse_joint": ["algo=mnse", "mnse.theta_estimator=model", "mnse.objective=joint", "mnse.entropy=applied"],
    "mnse_q": [
        "algo=mnse",
        "mnse.theta_estimator=model",
        "mnse.objective=joint",
        "mnse.entropy=applied",
        "mnse.gap_weight=0",
    ],  # theta on Q alone: the control for next-state entropy
    "mnse_joint_inner": ["algo=mnse", "mnse.theta_estimator=model", "mnse.objective=joint", "mnse.entropy=inner"],
    "mnse_frozen": ["algo=mnse", "mnse.theta_lr=0"],  # theta stays the identity: must match SAC
}
# setting -> (env, ctrl_cost_on, actuator, eap)
SETTINGS = {
    "ant_y": ("ant", "y", "saturation", 0.4),
    "ant_u": ("ant", "u", "saturation", 0.4),
    "halfcheetah_y": ("halfcheetah", "y", "saturation", 0.4),
    "hopper_dz": ("hopper", "y", "deadzone", 0.2),  # paper table 2's setting for hopper
}
CONFIGS = {f"{s}_{m}": (s, m) for s in SETTINGS for m in METHODS}


def config_args(name: str, seeds: int, steps: int, env: str | None = None) -> list[str]:
    """The `key=value` arguments of configuration `name` (`env` replaces its environment, for a smoke test)."""
    setting, method = CONFIGS[name]
    env_name, cost_on, actuator, eap = SETTINGS[setting]
    return run_keys(env or env_name, actuator, method, seeds, steps, f"ctrl_cost_on={cost_on}", eap=eap)


def run_keys(env: str, actuator: str, method: str, seeds: int, steps: int, *extra: str, eap: float = 0.4) -> list[str]:
    """One configuration's `key=value` list: `env` behind `actuator` at `eap`, the `extra` keys, `seeds` vmapped
    seeds of `steps` env steps (a checkpoint only at the end) and the keys of `method` (a name of METHODS)."""
    return [
        f"env={env}",
        f"actuator={actuator}",
        f"eap={eap}",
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
    keys = (
        "eval/episode_length",
        "slope_min",
        "slope_max",
        "redundant_fraction",
        "inner_redundant_fraction",
        "train/success_rate",
        "alpha",
        "entropy",
        "applied_entropy",
        "q_mean",
        "theta_grad_q_norm",
        "theta_grad_gap_norm",
        "theta_grad_cosine",
        "bin_entropy",
        "mutual_info_bound",
        "actuator_entropy",
        "actuator_atom_mass",
        "inv_nll_stored_e",
        "inv_nll_current_e",
        "inv_lag",
        "eval/episode_return_se",
    )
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
