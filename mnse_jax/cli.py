"""`key=value` command-line overrides, parsed and type-checked by OmegaConf against `TrainConfig`; run directories'
`config.yaml` (written in the nested form, read in the nested or the earlier flat form).

Top-level keys are flat (`env=ant`), a section's keys dotted (`mnse.theta_lr=1e-4`). The preset is applied first
(its sections that the algorithm reads), then the other keys in the order given. Every failure is a `ConfigError`
with a one-line message that names the bad key or value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import textwrap
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from mnse_jax import algorithms
from mnse_jax.config import _TOP as FIELDS
from mnse_jax.config import PRESETS, SECTIONS, ConfigError, TrainConfig, as_dict, unused_section_error
from mnse_jax.config_compat import RENAMED, is_old_form, translate
from mnse_jax.presets import preset_values
from mnse_jax.sections import section_fields
from mnse_jax.validation import BACKENDS

CONFIG_FILE = "config.yaml"  # a run directory's saved configuration (written by the host loop)
# What `run` takes on resume: the run's length and keys that do not change what the run computes (docs/failures.md).
RESUMABLE = frozenset(
    {"resume", "total_steps", "eval_every", "checkpoint_every", "progress", "compile_cache", "parallel_compile"}
    | {"devices", "distributed", "connect_timeout_s", "stall_timeout_s"}
)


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


def _choices(key: str) -> tuple[str, ...]:
    """The allowed values that ``--help`` appends to a key's text, read from the registries so that a new env or
    algorithm shows up there without editing the help."""
    if key == "env":
        from mnse_jax.envs.registry import ENV_NAMES  # late import: envs imports brax

        return ENV_NAMES
    return {"backend": BACKENDS, "algo": algorithms.ALGO_NAMES}.get(key, ())


def _field_lines(key: str, f: dataclasses.Field) -> list[str]:
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
    shown = "null" if default is None else (list(default) if isinstance(default, tuple) else default)
    head = f"  {key}={shown}"
    names = _choices(key)
    choices = f": {', '.join(names)}" if names else ""
    wrapped = textwrap.wrap(f"{f.metadata['help']}{choices} [{_type_name(f.type)}]", 70, break_on_hyphens=False)
    if len(head) >= 33:  # a long default gets its own line instead of running into the text
        return [head, *(f"{'':<34}{w}" for w in wrapped)]
    return [f"{head:<34}{wrapped[0]}", *(f"{'':<34}{w}" for w in wrapped[1:])]


def help_text() -> str:
    """Every key with its type, default and meaning: the top-level keys, then one block per section."""
    lines = [
        "usage: python -m mnse_jax.train [key=value ...]",
        "",
        "Train SAC, MNSE or a baseline on a Brax/MJX environment with a nonlinear actuator, e.g.",
        "  python -m mnse_jax.train env=ant eap=0.4 algo=mnse seeds=3 mnse.theta_lr=1e-4",
        f"Presets ({', '.join(PRESETS)}) set several keys at once; keys given after them win.",
        "",
        "keys:",
    ]
    for name, f in FIELDS.items():
        lines.extend(_field_lines(name, f))
    for name, cls in SECTIONS.items():
        users = [a.name for a in algorithms.ALGORITHMS.values() if name in a.sections]
        lines += ["", f"{name} section: {(cls.__doc__ or '').strip()} [read by: {', '.join(users)}]"]
        for fname, f in section_fields(name).items():
            lines.extend(_field_lines(f"{name}.{fname}", f))
    lines += ["", "A key of a section that the chosen algorithm does not read is an error."]
    return "\n".join(lines)


def _split(arg: str) -> tuple[str, str]:
    key, sep, value = arg.partition("=")
    if not sep or not key:
        raise ConfigError(f"argument {arg!r} is not of the form key=value; see --help for the keys")
    key = key.lstrip("+")
    section, dot, name = key.partition(".")
    if dot and section in SECTIONS:
        if name not in section_fields(section):
            raise ConfigError(f"unknown key {key}; keys of {section}: {', '.join(section_fields(section))}")
    elif key in RENAMED:
        raise ConfigError(f"{key} is now {RENAMED[key]}")
    elif key not in FIELDS:
        raise ConfigError(
            f"unknown key {key!r}; allowed keys: {', '.join(FIELDS)}, and dotted keys of the sections "
            f"{', '.join(SECTIONS)} (see --help)"
        )
    return key, _whole_number(value) if _kind(key) in ("int", "int | None") else value


def _kind(key: str) -> str:
    """The declared type of a top-level or dotted key, as written in its dataclass (e.g. `str | None`)."""
    section, dot, name = key.partition(".")
    return str((section_fields(section)[name] if dot else FIELDS[key]).type).replace("typing.", "")


def _assign(cfg: DictConfig, key: str, value: str) -> DictConfig:
    """`cfg` with `key=value` merged; a string-typed key gets the text as typed (YAML would read `off` / `yes` /
    `true` as a boolean and `1e3` as a number), except `null` for an optional one."""
    parsed = OmegaConf.from_dotlist([f"{key}={value}"])
    if _kind(key) in ("str", "str | None") and not isinstance(OmegaConf.select(parsed, key), str | None):
        OmegaConf.update(parsed, key, value, merge=False)
    return OmegaConf.merge(cfg, parsed)  # type: ignore[return-value]


def _whole_number(value: str) -> str:
    """`1e6` / `2.5e5` -> `1000000` / `250000` (how step counts are written), for every integer key; anything else
    (`1.5`, `nan`) unchanged, to be refused as not an integer."""
    try:
        number = float(value)
    except ValueError:
        return value
    return str(int(number)) if number.is_integer() else value


def _expected(key: str) -> str:
    return _type_name(_kind(key))


def _algo(name: str) -> algorithms.Algorithm:
    try:
        return algorithms.get(name)
    except ValueError as err:
        raise ConfigError(str(err)) from None


def saved_values(run_dir: str | Path) -> dict[str, Any]:
    """A run directory's `config.yaml` in the nested form (an earlier flat one translated), not yet validated."""
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"resume={str(run_dir)!r} has no {CONFIG_FILE}; allowed: a run directory")
    try:
        saved = OmegaConf.to_container(OmegaConf.load(path))
    except (yaml.YAMLError, UnicodeDecodeError, OSError, OmegaConfBaseException) as err:
        first = (str(err).strip().splitlines() or [type(err).__name__])[0][:160]
        raise ConfigError(
            f"resume={str(run_dir)!r}: its {CONFIG_FILE} does not read as YAML ({first}); allowed: the file as the "
            "run wrote it (the checkpoints are unchanged), or a new run_dir"
        ) from None
    if not isinstance(saved, dict):
        raise ConfigError(f"resume={str(run_dir)!r}: its {CONFIG_FILE} is not a mapping of keys to values")
    if is_old_form(saved):
        try:
            saved = translate(saved, lambda a: _algo(a).sections, FIELDS)
        except ConfigError as err:
            raise ConfigError(f"resume={str(run_dir)!r}: {err}") from None
    return saved


def _to_config(cfg: DictConfig) -> TrainConfig:
    try:
        return OmegaConf.to_object(cfg)  # type: ignore[return-value]
    except ConfigError:
        raise
    except OmegaConfBaseException as err:
        cause = err.__cause__ if isinstance(err.__cause__, ConfigError) else None
        if cause is not None:
            raise cause from None
        raise ConfigError(str(err).splitlines()[0]) from err


def _merge(cfg: DictConfig, values: Any, what: str) -> DictConfig:
    try:
        return OmegaConf.merge(cfg, values)  # type: ignore[return-value]
    except OmegaConfBaseException as err:
        raise ConfigError(f"{what}: {str(err).splitlines()[0]}") from err


def load_saved_config(run_dir: str | Path) -> TrainConfig:
    """The validated configuration of a run directory (its `config.yaml`, translated if in the earlier flat form)."""
    cfg = _merge(OmegaConf.structured(TrainConfig), saved_values(run_dir), f"resume={str(run_dir)!r}")
    try:
        return _to_config(cfg)
    except ConfigError as err:
        raise ConfigError(f"resume={str(run_dir)!r}: its {CONFIG_FILE} does not validate: {err}") from None


def save_config(config: TrainConfig, path: str | Path) -> None:
    """Write `config` as YAML: the top-level keys, then only the sections that its algorithm reads."""
    used = algorithms.get(config.algo).sections
    values = {k: v for k, v in as_dict(config).items() if k not in SECTIONS or k in used}
    OmegaConf.save(OmegaConf.create(values), Path(path))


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
        load_saved_config(resume)  # the saved configuration alone is valid (else a one-line refusal that says why)
        cfg = _merge(cfg, saved_values(resume), f"resume={resume!r}")
    else:
        preset = next((v for k, v in reversed(pairs) if k == "preset"), FIELDS["preset"].default)
        if preset not in PRESETS:
            raise ConfigError(f"preset={preset!r} is not allowed; allowed: {', '.join(PRESETS)}")
        algo = next((v for k, v in reversed(pairs) if k == "algo"), PRESETS[preset].get("algo", cfg.algo))
        used = _algo(algo).sections
        unused = next((k for k, _ in pairs if "." in k and k.partition(".")[0] not in used), None)
        if unused is not None:
            raise unused_section_error(unused, algo)
        cfg = _merge(cfg, {**preset_values(preset, algo), "preset": preset}, f"preset={preset}")
    for key, value in pairs:
        try:
            cfg = _assign(cfg, key, value)
        except OmegaConfBaseException as err:
            raise ConfigError(f"{key}={value!r} is not a valid {_expected(key)}") from err
    return _to_config(cfg)
