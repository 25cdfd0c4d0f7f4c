"""Configuration: the typed, frozen `TrainConfig` and the one way to change it.

`TrainConfig.from_preset(name, **overrides)` and `config.replace(**changes)` take top-level keys, dotted section keys
(`**{"mnse.theta_lr": 1e-3}`) or sections as dicts; the command line (`config.cli.parse_args`) turns `key=value` text
into the same overrides. Modules: `checks` (the one-line `ConfigError` and the generic checks), `train_config`,
`validate`, `presets`, `files` (a run's `config.yaml`), `cli` (`key=value` and `--help`). Each algorithm's section
lives beside its agent (`mnse_jax/agents/<algo>/config.py`) and is registered in `mnse_jax.agents.registry`.
"""

from mnse_jax.agents.registry import SECTIONS, section_fields
from mnse_jax.config.checks import ConfigError
from mnse_jax.config.files import CONFIG_FILE, RESUMABLE, load_saved_config, save_config
from mnse_jax.config.presets import PRESETS
from mnse_jax.config.train_config import TOP_FIELDS, TrainConfig, apply_overrides, as_dict, build
from mnse_jax.config.validate import unused_section_error

__all__ = [
    "CONFIG_FILE",
    "PRESETS",
    "RESUMABLE",
    "SECTIONS",
    "TOP_FIELDS",
    "ConfigError",
    "TrainConfig",
    "apply_overrides",
    "as_dict",
    "build",
    "load_saved_config",
    "save_config",
    "section_fields",
    "unused_section_error",
]
