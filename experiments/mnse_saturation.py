"""MNSE, SAC and their controls behind a nonlinear actuator: one configuration per process, K vmapped seeds.

    python -m experiments.mnse_saturation --out results/mnse_saturation --config ant_u_mnse
    python -m experiments.mnse_saturation --list
    python -m experiments.mnse_saturation --table ant_u --plan    # the runs of one table, their estimated times
    python -m experiments.mnse_saturation --table ant_u           # run them in turn, then the table with verdicts

Configurations `<setting>_<method>`: settings ant_y, ant_u, halfcheetah_y (saturation at eap 0.4, the control cost on
y or u) and hopper_dz (dead zone at eap 0.2, table 2); methods sac, sac_oracle (SAC through the fixed map onto the
actuator's effective range), mnse (the gap alone through the forward model), mnse_paper (Eq. 13), mnse_joint
(Eq. 9: theta on Q + alpha * gap, applied-action entropy), mnse_joint_inner (the same, inner-policy entropy), mnse_q
(the joint objective with gap weight 0: theta on Q alone) and mnse_frozen (theta held at the identity). Each call
trains one configuration into `--out/<config>/` (metrics.jsonl streams chunk by chunk, so a killed job keeps its
finished chunks) and merges its summary into `--out/summary.json`: final evaluation returns per seed with a 95 %
bootstrap interval, evaluation episode lengths, the redundant share of applied actions, the slope range of the map
(MNSE), alpha, the entropies, q_mean (training, last chunk) and the kNN next-state entropy. Extra `key=value`
arguments go to the TrainConfig (e.g. `total_steps=20000` for a smoke test).

`--table SETTING` is one command for a headline table: the configurations `SETTING_<method>` for the methods of
TABLE_METHODS (a method that METHODS lacks is skipped with a note), 16 seeds from 100, 1M steps, 128 evaluation
episodes every 50k steps unless told otherwise, each trained in turn into `--out/` unless its run folder is complete
(its last evaluation reached `--steps` with every seed), then `--out/SETTING_table.md` (and `.json`): each
method's endpoints and the verdicts of TABLE_COMPARISONS (`experiments.verdicts`). `--plan` prints the runs with
estimated CPU and GPU times and exits without training.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from experiments.compare_algos import header, train_and_summarize
from mnse_jax.agents.mnse.config import ALGORITHM_1_KEYS
from mnse_jax.runner.metrics import read_metrics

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
# Cheaper models, each against mnse_joint (docs/performance.md, "Cheaper models"): a default changes only on "level".
_JOINT = METHODS["mnse_joint"]
METHODS |= {
    "mnse_joint_every4": [*_JOINT, "mnse.model_every=4"],  # p_inv and g step on every 4th update
    "mnse_joint_bf16": [*_JOINT, "mnse.model_dtype=bfloat16"],  # both models compute in bfloat16
    "mnse_joint_small": [*_JOINT, "mnse.inverse_hidden=[128]"],  # one 128-unit layer per model
}
# setting -> (env, ctrl_cost_on, actuator, eap)
SETTINGS = {
    "ant_y": ("ant", "y", "saturation", 0.4),
    "ant_u": ("ant", "u", "saturation", 0.4),
    "halfcheetah_y": ("halfcheetah", "y", "saturation", 0.4),
    "hopper_dz": ("hopper", "y", "deadzone", 0.2),  # paper table 2's setting for hopper
}
CONFIGS = {f"{s}_{m}": (s, m) for s in SETTINGS for m in METHODS}

# A headline table: its methods (sac_noise: SAC with the oracle policy's torque noise) and planned comparisons A:B.
TABLE_METHODS = ("sac", "sac_oracle", "mnse", "mnse_joint", "mnse_q", "mnse_frozen", "sac_noise")
TABLE_COMPARISONS = (
    ("mnse_joint", "sac"),
    ("mnse_joint", "mnse_q"),  # does the gap term add to theta on Q alone?
    ("mnse_joint", "mnse_frozen"),
    ("mnse", "sac"),
    ("sac_oracle", "sac"),
    ("sac_noise", "sac"),
)
TABLE_SEEDS, TABLE_STEPS = 16, 1_000_000
TABLE_KEYS = ("seed=100", "eval_every=50000", "eval_episodes=128")
# The evaluation that the 200k mark triggers with eval_every=50000 and 128 envs (chunks of 10,112 env steps).
TABLE_AT_STEPS = 212_352
TABLE_REPS = 10_000  # bootstrap resamples of the verdicts
# Recorded wall seconds (seeds, env steps per seed) of ant runs, SAC-like and MNSE-like: one H200 alone
# (results/ant_u_h200_2026-12-24: SAC 298 s, joint MNSE 417 s) and 2 shared CPU cores (results/mnse_objective_cpu:
# SAC 30.4 min, the frozen-map MNSE 45.0 min; the joint MNSE took 86.3 min beside other jobs).
RECORDED_S = {
    "gpu": {"sac": (298.0, 16, 1_000_000), "mnse": (417.0, 16, 1_000_000)},
    "cpu": {"sac": (30.4 * 60, 2, 202_240), "mnse": (45.0 * 60, 2, 202_240)},
}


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


def main(argv: list[str] | None = None) -> None:
    parser = config_parser(__doc__, Path("results/mnse_saturation"), CONFIGS, env_option=True)
    parser.add_argument("--table", choices=sorted(SETTINGS), help="run one setting's table, then write it")
    parser.add_argument("--plan", action="store_true", help="with --table: print the runs and their times, exit")
    parser.add_argument("--at-steps", type=int, default=TABLE_AT_STEPS, help="with --table: the fixed-step endpoint")
    args = parser.parse_args(argv)
    for option, value in (("--seeds", args.seeds), ("--steps", args.steps)):
        if value is not None and value < 1:
            parser.error(f"{option} {value}: allowed: a positive integer")
    if args.table is not None and args.config is not None:
        parser.error(f"--table {args.table} and --config {args.config}: allowed: one of them")
    if args.table is None:
        if args.plan:
            parser.error("--plan needs --table SETTING")
        run_config_args(args, CONFIGS, config_args, env_option=True)
        return
    seeds, steps = args.seeds or TABLE_SEEDS, args.steps or TABLE_STEPS
    runs = table_runs(args.table, args.out, seeds, steps)
    if args.plan:
        print(plan(args.table, runs, args.out, seeds, steps), end="")
        return
    for method, name, status in runs:
        if status == "to run":
            keys = [*config_args(name, seeds, steps, args.env), *TABLE_KEYS, *args.overrides]
            train_config(name, keys, args.out)
        else:
            print(f"{method}: {status}", flush=True)
    try:
        write_table(args.table, args.out, args.at_steps)
    except ValueError as err:
        parser.error(str(err))


def run_complete(run_dir: Path, seeds: int, steps: int) -> bool:
    """Whether the run's last evaluation reached `steps` env steps with `seeds` seeds."""
    path = run_dir / "metrics.jsonl"
    if not path.is_file():
        return False
    evals = [r for r in read_metrics(path) if "eval/episode_return" in r]
    return bool(evals) and evals[-1]["env_steps"] >= steps and np.size(evals[-1]["eval/episode_return"]) == seeds


def table_runs(setting: str, out: Path, seeds: int, steps: int) -> list[tuple[str, str | None, str]]:
    """(method, configuration name or None, status) for each method of a table: "complete", "to run", or why it
    is skipped."""
    runs = []
    for method in TABLE_METHODS:
        if method not in METHODS:
            runs.append((method, None, f"skipped: METHODS has no {method!r}"))
            continue
        name = f"{setting}_{method}"
        runs.append((method, name, "complete" if run_complete(out / name, seeds, steps) else "to run"))
    return runs


def estimate_s(method: str, device: str, seeds: int, steps: int) -> float:
    """Seconds for one run, scaled linearly in seeds x steps from the recorded ant run of its kind (RECORDED_S)."""
    wall, rec_seeds, rec_steps = RECORDED_S[device]["sac" if method.startswith("sac") else "mnse"]
    return wall * (seeds * steps) / (rec_seeds * rec_steps)


def _duration(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


def plan(setting: str, runs: Sequence[tuple[str, str | None, str]], out: Path, seeds: int, steps: int) -> str:
    """The runs of a table, their status and estimated GPU and CPU times, and the totals still to run."""
    lines = [f"{setting}: {seeds} seeds x {steps} env steps per run, into {out}/", ""]
    lines.append(f"{'method':<12} {'run folder':<24} {'status':<10} {'GPU (one H200)':>15} {'CPU (2 cores)':>14}")
    total = {"gpu": 0.0, "cpu": 0.0}
    for method, name, status in runs:
        if name is None:
            lines.append(f"{method:<12} {'-':<24} {status}")
            continue
        gpu, cpu = (estimate_s(method, d, seeds, steps) for d in ("gpu", "cpu"))
        if status == "to run":
            total["gpu"] += gpu
            total["cpu"] += cpu
        lines.append(f"{method:<12} {name:<24} {status:<10} {_duration(gpu):>15} {_duration(cpu):>14}")
    lines += [
        "",
        f"still to run: GPU ~{_duration(total['gpu'])} (one H200, one run at a time), CPU ~{_duration(total['cpu'])}",
        "estimates: linear in seeds x steps from recorded ant runs: one H200 alone, 16 seeds x 1M steps, SAC 298 s,",
        "joint MNSE 417 s; 2 shared CPU cores, 2 seeds x 200k steps, SAC 30.4 min, MNSE 45 min (up to 87 min beside",
        "other jobs). Other environments and contended devices differ.",
    ]
    return "\n".join(lines) + "\n"


def write_table(
    setting: str, out: Path, at_steps: int, comparisons: Sequence[tuple[str, str]] = TABLE_COMPARISONS
) -> Path:
    """`out/<setting>_table.md` (and .json): the diagnostics at `at_steps`, each method's endpoints and the verdicts
    of the planned `comparisons` whose two runs are there (the others are listed as skipped)."""
    from experiments import objective_table, verdicts

    runs = {m: out / f"{setting}_{m}" for m in TABLE_METHODS if (out / f"{setting}_{m}" / "metrics.jsonl").is_file()}
    if not runs:
        raise ValueError(f"no run of table {setting!r} under {out}")
    planned = [f"{a}:{b}" for a, b in comparisons if a in runs and b in runs]
    skipped = [f"{a}:{b}" for a, b in comparisons if a not in runs or b not in runs]
    if not planned:
        raise ValueError(f"table {setting!r}: no planned comparison has both runs under {out}")
    result, table = verdicts.compute(runs, planned, at_steps, reps=TABLE_REPS)
    rows = {m: objective_table.row_at(path, at_steps) for m, path in runs.items()}
    result["diagnostics"] = rows
    result["skipped_comparisons"] = skipped
    parts = [f"# {setting}: {', '.join(runs)}", "", f"Diagnostics at the last evaluation at or before {at_steps}:", ""]
    parts += [objective_table.markdown(rows), table]
    if skipped:
        parts.append(f"Not compared (a run is missing): {', '.join(skipped)}.\n")
    path = out / f"{setting}_table.md"
    verdicts.write(result, "\n".join(parts), path)
    return path


def config_parser(
    doc: str | None, default_out: Path, configs: Mapping[str, object], env_option: bool = False
) -> argparse.ArgumentParser:
    """The shared options of a one-configuration-per-process experiment (see `config_cli`)."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=default_out)
    parser.add_argument("--config", choices=sorted(configs))
    parser.add_argument("--list", action="store_true", help="print the configuration names and exit")
    parser.add_argument("--seeds", type=int, default=None, help="vmapped seeds (default 5; a table: 16)")
    parser.add_argument("--steps", type=int, default=None, help="env steps per seed (default 1000000)")
    if env_option:
        parser.add_argument("--env", default=None, help="replace the configuration's env (pointmass: a smoke test)")
    parser.add_argument("overrides", nargs="*", help="extra key=value TrainConfig overrides")
    return parser


def config_cli(
    doc: str | None,
    default_out: Path,
    configs: Mapping[str, object],
    make_args: Callable[..., list[str]],
    env_option: bool = False,
    argv: list[str] | None = None,
) -> None:
    """The command line of a one-configuration-per-process experiment: ``--config NAME`` trains ``make_args(name,
    seeds, steps[, env])`` plus the extra ``key=value`` overrides into ``--out/NAME``; ``--list`` (or no
    ``--config``) prints the names. ``env_option`` adds ``--env`` (replace the configuration's env)."""
    args = config_parser(doc, default_out, configs, env_option).parse_args(argv)
    run_config_args(args, configs, make_args, env_option)


def run_config_args(
    args: argparse.Namespace, configs: Mapping[str, object], make_args: Callable[..., list[str]], env_option: bool
) -> None:
    """Train `args.config` (or print the names) from parsed `config_parser` arguments."""
    if args.list or args.config is None:
        print("\n".join(sorted(configs)))
        return
    seeds, steps = args.seeds or 5, args.steps or TABLE_STEPS
    env = (args.env,) if env_option else ()
    train_config(args.config, [*make_args(args.config, seeds, steps, *env), *args.overrides], args.out)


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
