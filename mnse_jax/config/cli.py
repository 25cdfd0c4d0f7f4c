"""The command line's configuration: `key=value` arguments turned into the overrides that `TrainConfig.from_preset`
(or, on resume, the saved configuration's `replace`) takes, and `--help`.

Top-level keys are flat (`env=ant`), a section's keys dotted (`mnse.theta_lr=1e-4`). OmegaConf only parses each
value's text as the key's declared type; the preset is applied first (its sections that the algorithm reads), then the
other keys in the order given, by the same `apply_overrides` that code uses. Every failure is a `ConfigError` with a
one-line message that names the bad key or value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import textwrap
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from mnse_jax.agents import registry as algorithms
from mnse_jax.agents.registry import SECTIONS, section_fields
from mnse_jax.config.checks import ConfigError
from mnse_jax.config.files import RESUMABLE, load_saved_config, python_value, schema
from mnse_jax.config.presets import PRESETS
from mnse_jax.config.train_config import TOP_FIELDS, TrainConfig, field_of
from mnse_jax.config.validate import choices, unused_section_error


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


def _field_lines(key: str, f: dataclasses.Field, allowed: dict[str, tuple[str, ...]]) -> list[str]:
    """A key's `--help` entry: its default, its text, the values `allowed` lists for it (`validate.choices`), its
    type."""
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
    shown = "null" if default is None else (list(default) if isinstance(default, tuple) else default)
    head = f"  {key}={shown}"
    names = allowed.get(key, ())
    choices = f": {', '.join(names)}" if names else ""
    wrapped = textwrap.wrap(f"{f.metadata['help']}{choices} [{_type_name(f.type)}]", 70, break_on_hyphens=False)
    if len(head) >= 33:  # a long default gets its own line instead of running into the text
        return [head, *(f"{'':<34}{w}" for w in wrapped)]
    return [f"{head:<34}{wrapped[0]}", *(f"{'':<34}{w}" for w in wrapped[1:])]


def _shown(value: Any) -> str:
    """A preset's value as it would be typed on the command line."""
    if isinstance(value, tuple | list):
        return "[" + ",".join(_shown(v) for v in value) + "]"
    if value is None or isinstance(value, bool):
        return {None: "null", True: "true", False: "false"}[value]
    return str(value)


def preset_lines(width: int = 104) -> list[str]:
    """One wrapped entry per preset: the `key=value`s it sets (a section's keys dotted); `fast` sets none."""
    lines = []
    for name, values in PRESETS.items():
        pairs = []
        for key, value in values.items():
            if isinstance(value, dict):
                pairs += [f"{key}.{k}={_shown(v)}" for k, v in value.items()]
            else:
                pairs.append(f"{key}={_shown(value)}")
        text = " ".join(pairs) or "nothing: every key at its default"
        lines += textwrap.wrap(text, width, initial_indent=f"  {name + ':':<12}", subsequent_indent=" " * 14)
    return lines


def help_text() -> str:
    """Every key with its type, default and meaning: the top-level keys, then one block per section."""
    lines = [
        "usage: python -m mnse_jax.train [key=value ...]",
        "",
        "Train SAC, MNSE or a baseline on a Brax/MJX environment with a nonlinear actuator, e.g.",
        "  python -m mnse_jax.train env=ant eap=0.4 algo=mnse seeds=3 mnse.theta_lr=1e-4",
        f"Presets ({', '.join(PRESETS)}) set several keys at once; keys given after them win.",
        "",
        "presets (preset=NAME sets, before the other keys):",
        *preset_lines(),
        "",
        "keys:",
    ]
    allowed = choices()
    for name, f in TOP_FIELDS.items():
        lines.extend(_field_lines(name, f, allowed))
    for name, cls in SECTIONS.items():
        users = [a.name for a in algorithms.ALGORITHMS.values() if name in a.sections]
        lines += ["", f"{name} section: {(cls.__doc__ or '').strip()} [read by: {', '.join(users)}]"]
        for fname, f in section_fields(name).items():
            lines.extend(_field_lines(f"{name}.{fname}", f, allowed))
    lines += ["", "A key of a section that the chosen algorithm does not read is an error."]
    return "\n".join(lines)


def _split(arg: str) -> tuple[str, str]:
    key, sep, value = arg.partition("=")
    if not sep or not key:
        raise ConfigError(f"argument {arg!r} is not of the form key=value; see --help for the keys")
    key = key.lstrip("+")
    field_of(key)  # one line for an unknown key
    return key, _whole_number(value) if _kind(key) in ("int", "int | None") else value


def _kind(key: str) -> str:
    """The declared type of a top-level or dotted key, as written in its dataclass (e.g. `str | None`)."""
    return str(field_of(key).type).replace("typing.", "")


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


def _typed(cfg: DictConfig, key: str, value: str) -> Any:
    """The text `value` of `key` as the key's declared type (a one-line ConfigError if it is not one)."""
    kind = _kind(key)
    if kind in ("str", "str | None"):  # the text as typed: no YAML folding of a newline, no ${...} interpolation
        return None if value == "null" and kind == "str | None" else value
    try:
        parsed = OmegaConf.select(_assign(cfg, key, value), key)
    except OmegaConfBaseException as err:
        raise ConfigError(f"{key}={value!r} is not a valid {_expected(key)}") from err
    if OmegaConf.is_config(parsed):  # a list (or tuple) node
        parsed = OmegaConf.to_container(parsed)
    return python_value(field_of(key), parsed)


def parse_args(argv: list[str]) -> TrainConfig:
    """Build a validated `TrainConfig` from `key=value` strings."""
    pairs = [_split(a) for a in argv]
    cfg = schema()
    overrides = {key: _typed(cfg, key, value) for key, value in pairs}  # a repeated key: the last one wins
    resume = overrides.get("resume")
    if resume is not None:
        extra = [f"{k}={v}" for k, v in pairs if k not in RESUMABLE]
        if extra:
            raise ConfigError(
                f"resume continues the saved configuration; {' '.join(extra)} cannot change it "
                f"(allowed with resume: {', '.join(sorted(RESUMABLE))})"
            )
        return load_saved_config(resume).replace(**overrides)  # `resume=DIR` alone finishes the saved run
    preset = overrides.pop("preset", TOP_FIELDS["preset"].default)
    if preset not in PRESETS:
        raise ConfigError(f"preset={preset!r} is not allowed; allowed: {', '.join(PRESETS)}")
    algo = overrides.get("algo", PRESETS[preset].get("algo", TOP_FIELDS["algo"].default))
    used = _algo(algo).sections
    unused = next((k for k, _ in pairs if "." in k and k.partition(".")[0] not in used), None)
    if unused is not None:
        raise unused_section_error(unused, algo)
    return TrainConfig.from_preset(preset, **overrides)
