"""`key=value` command-line overrides, parsed and type-checked by OmegaConf against `TrainConfig`.

The preset is applied first, then the other keys in the order given. Every failure is a `ConfigError` with a
one-line message that names the bad key or value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import textwrap
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from mnse_jax.config import BACKENDS, PRESETS, ConfigError, TrainConfig

FIELDS = {f.name: f for f in dataclasses.fields(TrainConfig)}
CONFIG_FILE = "config.yaml"  # a run directory's saved configuration (written by `mnse_jax.training.loop`)
# What `run` takes on resume: keys that do not change what the run computes.
RESUMABLE = frozenset({"resume", "total_steps", "progress", "compile_cache", "parallel_compile"})


def _type_name(tp: Any) -> str:
    names = {
        "int": "integer",
        "float": "number",
        "bool": "true/false",
        "str": "string",
        "tuple[int, ...]": "list",
        "tuple[float, ...]": "list of numbers",
    }
    text = str(tp).replace("typing.", "")
    if text.endswith(" | None"):
        return names.get(text[: -len(" | None")], text) + " or null"
    return names.get(text, text)


def help_text() -> str:
    """Every key with its type, default and meaning."""
    lines = [
        "usage: python -m mnse_jax.train [key=value ...]",
        "",
        "Train SAC or MNSE on a Brax/MJX environment with a nonlinear actuator, e.g.",
        "  python -m mnse_jax.train env=ant eap=0.4 algo=mnse seeds=3",
        f"Presets ({', '.join(PRESETS)}) set several keys at once; keys given after them win.",
        "",
        "keys:",
    ]
    for f in dataclasses.fields(TrainConfig):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        shown = "null" if default is None else (list(default) if isinstance(default, tuple) else default)
        head = f"  {f.name}={shown}"
        choices = f": {', '.join(BACKENDS)}" if f.name == "backend" else ""
        wrapped = textwrap.wrap(f"{f.metadata['help']}{choices} [{_type_name(f.type)}]", 70)
        if len(head) >= 33:  # a long default gets its own line instead of running into the text
            lines.append(head)
            head = ""
        lines.append(f"{head:<34}{wrapped[0]}")
        lines.extend(f"{'':<34}{w}" for w in wrapped[1:])
    return "\n".join(lines)


def _split(arg: str) -> tuple[str, str]:
    key, sep, value = arg.partition("=")
    if not sep or not key:
        raise ConfigError(f"argument {arg!r} is not of the form key=value; see --help for the keys")
    key = key.lstrip("+")
    if key not in FIELDS:
        raise ConfigError(f"unknown key {key!r}; allowed keys: {', '.join(FIELDS)}")
    return key, _whole_number(value) if key == "total_steps" else value


def _whole_number(value: str) -> str:
    """`1e6` / `2.5e5` -> `1000000` / `250000` (how step counts are written); anything else unchanged."""
    try:
        number = float(value)
    except ValueError:
        return value
    return str(int(number)) if number.is_integer() else value


def saved_config(run_dir: str | Path) -> DictConfig:
    """A run directory's `config.yaml` over the TrainConfig schema, not yet validated (`OmegaConf.to_object` does)."""
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"resume={str(run_dir)!r} has no {CONFIG_FILE}; allowed: a run directory")
    return OmegaConf.merge(OmegaConf.structured(TrainConfig), OmegaConf.load(path))  # type: ignore[return-value]


def parse_args(argv: list[str]) -> TrainConfig:
    """Build a validated `TrainConfig` from `key=value` strings."""
    pairs = [_split(a) for a in argv]
    resume = next((v for k, v in reversed(pairs) if k == "resume"), None)
    cfg = OmegaConf.structured(TrainConfig)
    OmegaConf.set_readonly(cfg, False)
    if resume is not None:
        extra = [f"{k}={v}" for k, v in pairs if k not in RESUMABLE]
        if extra:
            raise ConfigError(
                f"resume continues the saved configuration; {' '.join(extra)} cannot change it "
                f"(allowed with resume: {', '.join(sorted(RESUMABLE))})"
            )
        # The saved configuration, with the resumable keys given: `resume=DIR` alone finishes the saved run.
        cfg = OmegaConf.merge(cfg, saved_config(resume))
    else:
        preset = next((v for k, v in reversed(pairs) if k == "preset"), FIELDS["preset"].default)
        if preset not in PRESETS:
            raise ConfigError(f"preset={preset!r} is not allowed; allowed: {', '.join(PRESETS)}")
        cfg = OmegaConf.merge(cfg, {**PRESETS[preset], "preset": preset})
    for key, value in pairs:
        try:
            cfg = OmegaConf.merge(cfg, OmegaConf.from_dotlist([f"{key}={value}"]))
        except OmegaConfBaseException as err:
            expected = _type_name(FIELDS[key].type)
            raise ConfigError(f"{key}={value!r} is not a valid {expected}") from err
    try:
        return OmegaConf.to_object(cfg)  # type: ignore[return-value]
    except ConfigError:
        raise
    except OmegaConfBaseException as err:
        cause = err.__cause__ if isinstance(err.__cause__, ConfigError) else None
        if cause is not None:
            raise cause from None
        raise ConfigError(str(err).splitlines()[0]) from err
