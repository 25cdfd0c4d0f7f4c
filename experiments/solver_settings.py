"""Effect of MuJoCo's solver settings on returns and speed: Brax's per-env default vs a cheaper setting.

    python -m experiments.solver_settings --out results/solver_settings --envs halfcheetah,hopper,walker2d \
        --settings default,1x4 --seeds 2 --steps 300000

Brax leaves halfcheetah/hopper/walker2d on MuJoCo's default solver (4 iterations, 50 line-search iterations)
while ant and humanoid use 1 and 4. Each (env, setting) pair trains SAC with `seeds` vmapped seeds; the summary
records final eval returns and training env steps/s, so the default documented in docs/environments.md can be
chosen on evidence. A setting is `default` or `<iterations>x<ls_iterations>`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from experiments.compare_algos import header, record, run_arguments, train_and_summarize


def solver_overrides(setting: str) -> list[str]:
    if setting == "default":
        return []
    iterations, _, ls = setting.partition("x")
    return [f"solver_iterations={int(iterations)}", f"ls_iterations={int(ls)}"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--envs", default="halfcheetah,hopper,walker2d")
    parser.add_argument("--settings", default="default,1x4")
    args = run_arguments(parser, seeds=2, steps=300_000)
    summary = header()
    for env in args.envs.split(","):
        for setting in args.settings.split(","):
            keys = [
                f"env={env}",
                "actuator=none",
                f"seeds={args.seeds}",
                f"total_steps={args.steps}",
                f"checkpoint_every={10 * args.steps}",
                *solver_overrides(setting),
            ]
            result = train_and_summarize([*keys, *args.overrides], args.out / f"{env}_{setting}")
            record(summary, f"{env}_{setting}", {"env": env, "setting": setting, **result}, args.out)


if __name__ == "__main__":
    main()
