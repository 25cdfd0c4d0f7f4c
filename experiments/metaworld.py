"""SAC against MNSE on Meta-World behind the paper's table-2 actuators at EAP 0.4, K vmapped seeds per process.

    python -m experiments.metaworld --out results/metaworld --config pick-place_mnse
    python -m experiments.metaworld --list

Configurations `<env>_<method>`: pick-place (saturation at eap 0.4) or door-open (dead zone at eap 0.4), method
sac or mnse (the default theta estimator). Each call trains one configuration into `--out/<config>/` and merges its
summary into `--out/summary.json` (the same fields as experiments.mnse_saturation, with the final evaluation's
success rate per seed and the training success rate). Extra `key=value` arguments go to the TrainConfig.
"""

from __future__ import annotations

from pathlib import Path

from experiments.mnse_saturation import config_cli, run_keys

SETTINGS = {"pick-place": ("pick-place", "saturation"), "door-open": ("door-open", "deadzone")}
CONFIGS = {f"{s}_{m}": (s, m) for s in SETTINGS for m in ("sac", "mnse")}


def config_args(name: str, seeds: int, steps: int) -> list[str]:
    """The `key=value` arguments of configuration `name`."""
    setting, method = CONFIGS[name]
    env, actuator = SETTINGS[setting]
    return run_keys(env, actuator, method, seeds, steps)


def main() -> None:
    config_cli(__doc__, Path("results/metaworld"), CONFIGS, config_args)


if __name__ == "__main__":
    main()
