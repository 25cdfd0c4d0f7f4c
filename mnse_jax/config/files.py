"""A run directory's `config.yaml`: written by the host loop (`save_config`), read back on resume and by `play`.

The file holds the top-level keys and the sections that the run's algorithm reads. Reading it goes through the same
path as every other configuration: OmegaConf type-checks the YAML against `TrainConfig`'s declared types, and
`build` validates the values.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from mnse_jax.agents import registry as algorithms
from mnse_jax.agents.registry import SECTIONS, section_fields
from mnse_jax.config.checks import ConfigError
from mnse_jax.config.train_config import TOP_FIELDS, TrainConfig, as_dict, build
from mnse_jax.core.jsonable import to_jsonable

CONFIG_FILE = "config.yaml"  # a run directory's saved configuration (written by the host loop)
# What `run` takes on resume: the run's length and keys that do not change what the run computes (docs/failures.md).
RESUMABLE = frozenset(
    {"resume", "total_steps", "eval_every", "checkpoint_every", "progress", "compile_cache", "parallel_compile"}
    | {"devices", "distributed", "connect_timeout_s", "stall_timeout_s"}
)
IGNORED = RESUMABLE | {"run_dir"}  # run_dir: the directory may have moved; resume names where it is now
# Section -> {key: value} where a key's default changed, as the algorithms declare it (`Algorithm.former_defaults`):
# a saved section without the key ran with that value, so reading the file fills it in.
FORMER_DEFAULTS: dict[str, dict[str, Any]] = {
    name: dict(values) for a in algorithms.ALGORITHMS.values() for name, values in a.former_defaults.items()
}


def run_record(config: TrainConfig) -> dict[str, Any]:
    """The configuration as the checkpoints' metadata holds it: JSON values, the buffer as its capacity."""
    values = as_dict(config)
    values["buffer_size"] = config.buffer_capacity
    return to_jsonable({k: v for k, v in values.items() if k not in IGNORED})


def flat_record(values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested record as one level of dotted keys (`mnse.theta_lr`)."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, dict):
            out.update(flat_record(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def schema() -> DictConfig:
    """`TrainConfig`'s defaults as a writable, typed OmegaConf node (what parses YAML and `key=value` text)."""
    cfg = OmegaConf.structured(TrainConfig)
    OmegaConf.set_readonly(cfg, False)
    return cfg


def merge(cfg: DictConfig, values: Any, what: str) -> DictConfig:
    """`cfg` with `values` merged and type-checked; a one-line ConfigError prefixed with `what` otherwise."""
    try:
        return OmegaConf.merge(cfg, values)  # type: ignore[return-value]
    except OmegaConfBaseException as err:
        raise ConfigError(f"{what}: {str(err).splitlines()[0]}") from err


def python_value(field: dataclasses.Field, value: Any) -> Any:
    """An OmegaConf value as the field declares it: a list as a tuple (the dataclasses' sequences are tuples)."""
    if isinstance(value, list) and str(field.type).startswith("tuple"):
        return tuple(value)
    return value


def values_of(cfg: DictConfig) -> dict[str, Any]:
    """A typed node as `as_dict`-shaped plain values, ready for `build`."""
    raw = OmegaConf.to_container(cfg)
    assert isinstance(raw, dict)
    out: dict[str, Any] = {k: python_value(TOP_FIELDS[k], v) for k, v in raw.items() if k in TOP_FIELDS}
    for name in SECTIONS:
        fields = section_fields(name)
        out[name] = {k: python_value(fields[k], v) for k, v in raw[name].items()}
    return out


def read_mapping(source: Callable[[], str], what: str, allowed: str = "") -> dict[str, Any]:
    """The YAML text that `source()` gives as a plain mapping; a one-line ConfigError starting with `what` (and
    ending with `allowed`) when it cannot be read, does not parse, or is not a mapping."""
    try:
        saved = OmegaConf.to_container(OmegaConf.create(source()))
    except (yaml.YAMLError, UnicodeDecodeError, OSError, OmegaConfBaseException) as err:
        first = (str(err).strip().splitlines() or [type(err).__name__])[0][:160]
        raise ConfigError(f"{what} does not read as YAML ({first}){allowed}") from None
    if not isinstance(saved, dict):
        raise ConfigError(f"{what} is not a mapping of keys to values")
    return saved


def saved_values(run_dir: str | Path) -> dict[str, Any]:
    """A run directory's `config.yaml` as a mapping, not yet type-checked or validated."""
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"resume={str(run_dir)!r} has no {CONFIG_FILE}; allowed: a run directory")
    allowed = "; allowed: the file as the run wrote it (the checkpoints are unchanged), or a new run_dir"
    return read_mapping(path.read_text, f"resume={str(run_dir)!r}: its {CONFIG_FILE}", allowed)


def with_former_defaults(saved: dict[str, Any]) -> dict[str, Any]:
    """Saved values with FORMER_DEFAULTS filled in where a saved section lacks the key (the value the run used)."""
    return saved | {n: f | saved[n] for n, f in FORMER_DEFAULTS.items() if isinstance(saved.get(n), dict)}


def load_saved_config(run_dir: str | Path) -> TrainConfig:
    """The validated configuration of a run directory (its `config.yaml`); a section written before one of its keys
    existed gets that key's former default (FORMER_DEFAULTS)."""
    cfg = merge(schema(), with_former_defaults(saved_values(run_dir)), f"resume={str(run_dir)!r}")
    try:
        return build(values_of(cfg))
    except ConfigError as err:
        raise ConfigError(f"resume={str(run_dir)!r}: its {CONFIG_FILE} does not validate: {err}") from None


def config_from_yaml(text: str, what: str) -> TrainConfig:
    """A validated `TrainConfig` from YAML text as `save_config` writes it (`what` prefixes a type error); former
    defaults are filled in as on resume."""
    saved = read_mapping(lambda: text, f"{what}:")
    return build(values_of(merge(schema(), with_former_defaults(saved), what)))


def save_config(config: TrainConfig, path: str | Path) -> None:
    """Write `config` as YAML: the top-level keys, then only the sections that its algorithm reads."""
    used = algorithms.get(config.algo).sections
    values = {k: v for k, v in as_dict(config).items() if k not in SECTIONS or k in used}
    OmegaConf.save(OmegaConf.create(values), Path(path))
