"""How close our Meta-World envs are to Meta-World 3.1.1: reset, per-step logic, physics replay, scripted experts.

    python -m experiments.metaworld_parity --out results/metaworld_parity [--steps 500]

Reads the committed fixtures (tests/data/metaworld, recorded by tools/metaworld_fixtures.py with Meta-World's own
MuJoCo 3.3.0) and measures, per task, the gaps that tests/test_metaworld.py bounds: the reset observation, the
per-step observation/reward/info from Meta-World's recorded states, the drift of the hand and object under
Meta-World's random action sequences after 1, 10 and 60 steps, and the scripted expert's success rate and first
success step over Meta-World's 40 expert resets (`--steps` per episode). Prints a table; writes
`--out/parity.json` with provenance. A CPU is enough (its time: docs/performance.md).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mnse_jax.envs.metaworld import TASKS, make_sawyer, parity
from mnse_jax.runner.provenance import provenance

FIXTURES = Path(__file__).resolve().parents[1] / "tests" / "data" / "metaworld"


def measure(name: str, steps: int) -> dict:
    """Every gap of task ``name``."""
    with np.load(FIXTURES / f"{name}-v3.npz") as f:
        fx = dict(f)
    run = make_sawyer(name, max_worlds=64)
    drift = parity.replay_drift(run, fx)
    expert = parity.expert_rollout(run, fx, steps)
    ours, theirs = parity.success_rates(fx, expert["first_success_step"], steps)
    theirs_first = fx["expert_first_success_step"]
    both = (expert["first_success_step"] >= 0) & (theirs_first >= 0) & (theirs_first < steps)
    return {
        "reset_gap": parity.reset_gap(run, fx),
        "logic_gap": parity.logic_gap(run, fx),
        "expert_logic_gap": parity.expert_logic_gap(run, fx),
        "replay_drift_after_1_10_60": [float(drift[0]), float(drift[9]), float(drift[-1])],
        "expert_steps": steps,
        "expert_success_ours": ours,
        "expert_success_metaworld": theirs,
        "expert_first_success_ours": expert["first_success_step"].tolist(),
        "expert_first_success_metaworld": theirs_first.tolist(),
        "expert_first_success_gap_max": int(np.abs(expert["first_success_step"] - theirs_first)[both].max(initial=0)),
        "metaworld_version": str(fx["meta_metaworld_version"]),
        "metaworld_mujoco_version": str(fx["meta_mujoco_version"]),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--steps", type=int, default=500, help="expert episode length (Meta-World's: 500)")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    command = None if argv is None else ["python", "-m", "experiments.metaworld_parity", *argv]
    result = {"provenance": provenance(command), "tasks": {}}
    print(f"{'task':<11} {'reset obs':>9} {'logic obs':>9} {'reward':>8} {'drift 1/10/60':>24} {'expert ours/MW':>15}")
    for name in args.tasks:
        r = measure(name, args.steps)
        result["tasks"][name] = r
        (args.out / "parity.json").write_text(json.dumps(result, indent=2))
        drift = "/".join(f"{x:.1e}" for x in r["replay_drift_after_1_10_60"])
        print(
            f"{name:<11} {r['reset_gap']['obs']:>9.1e} {r['logic_gap']['obs']:>9.1e} {r['logic_gap']['reward']:>8.1e} "
            f"{drift:>24} {r['expert_success_ours']:>7.3f}/{r['expert_success_metaworld']:.3f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
