"""What every configuration value is checked with: the one-line `ConfigError`, generic number and range checks, and
the `Section` base class of the per-algorithm sections (each lives beside its agent: `agents/<algo>/config.py`).
"""

import dataclasses
import difflib
import math
from dataclasses import field
from typing import Any

INT32_MAX = 2**31 - 1  # the compiled programs count and index in int32
FLOAT32_MAX = 3.4028234663852886e38  # the programs compute in float32: a larger number is inf there


class ConfigError(ValueError):
    """A configuration value outside what is allowed; the message is one line naming the value."""


def field_help(default: Any, help: str) -> Any:
    """A dataclass field with its `--help` text."""
    return field(default=default, metadata={"help": help})


def allowed(name: str, value: Any, options: tuple[str, ...]) -> None:
    """ConfigError unless `value` is one of `options` (naming the option that differs only in case, if one does)."""
    if value not in options:
        same = [o for o in options if isinstance(value, str) and o.lower() == value.lower()]
        hint = f" (did you mean {name}={same[0]}?)" if same else ""
        raise ConfigError(f"{name}={value!r} is not allowed{hint}; allowed: {', '.join(options)}")


def nonlinear_actuators() -> str:
    """The actuator kinds with a nonlinearity, as an error's `allowed:` names them (joined by "or")."""
    from mnse_jax.envs.actuators import ACTUATORS  # late import: jax (the sections that import this module need none)

    return " or ".join(kind for kind in ACTUATORS if kind != "none")


def positive(name: str, value: float, *, zero_ok: bool = False) -> None:
    """ConfigError unless `value` > 0 (>= 0 with `zero_ok`)."""
    if value < 0 or (value == 0 and not zero_ok):
        bound = ">= 0" if zero_ok else "> 0"
        raise ConfigError(f"{name}={value!r} is out of range; allowed: {bound}")


def _float32(v: float) -> bool:
    try:
        return math.isfinite(v) and abs(float(v)) <= FLOAT32_MAX
    except OverflowError:  # an integer beyond float64's range
        return False


def check_numbers(obj: Any, prefix: str = "", bounds: dict[str, int] | None = None) -> None:
    """ConfigError for the first number field of the dataclass `obj` that is not finite or is out of range.

    Generic over the declared types (every float, int and list-of-numbers field, present or added later): a float
    must be finite and within float32's range, an integer within int32's (`bounds` gives other limits by name).
    Run before any other check, so that no later check or computation meets a NaN or an overflowing integer.
    """
    for f in dataclasses.fields(obj):
        value, kind = getattr(obj, f.name), str(f.type)
        values = value if isinstance(value, tuple | list) else (value,)
        numbers = [v for v in values if isinstance(v, int | float) and not isinstance(v, bool)]
        key, shown = f"{prefix}{f.name}", list(value) if isinstance(value, tuple) else value
        if "float" in kind and not all(_float32(v) for v in numbers):
            raise ConfigError(f"{key}={shown!r} is not a finite float32 number; allowed: finite, |x| <= 3.4e38")
        limit = (bounds or {}).get(f.name, INT32_MAX)
        if "int" in kind and "float" not in kind and any(not -limit - 1 <= v <= limit for v in numbers):
            raise ConfigError(f"{key}={shown!r} is out of range; allowed: an integer <= {limit}")


def _value(obj: Any, key: str) -> Any:
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def check_bounds(config: Any, bounds: dict[str, tuple[Any, str]], keys: tuple[str, ...] | None = None) -> None:
    """ConfigError (one line) for the first key of `bounds` (all, or `keys`) whose value exceeds its upper bound.

    A bound is a number or the name of another attribute of `config` (`buffer_capacity`); a list's largest entry
    is compared; a key the configuration lacks, or a null value, is skipped.
    """
    for key, (limit, why) in bounds.items():
        if keys is not None and key not in keys:
            continue
        try:
            value = _value(config, key)
        except AttributeError:
            continue
        values = [v for v in (value if isinstance(value, tuple | list) else (value,)) if v is not None]
        bound = _value(config, limit) if isinstance(limit, str) else limit
        if values and max(values) > bound:
            shown = list(value) if isinstance(value, tuple) else value
            named = f"{bound:g}" if isinstance(bound, float) else bound
            raise ConfigError(f"{key}={shown!r} is out of range; allowed: <= {named} ({why})")


def widths(name: str, value: tuple[int, ...]) -> None:
    """ConfigError unless `value` is a non-empty list of positive layer widths."""
    if not value or any(int(h) <= 0 for h in value):
        raise ConfigError(f"{name}={list(value)!r} is invalid; allowed: a non-empty list of positive widths")


class Section:
    """Base of the sections: `name` is the section's key in `TrainConfig` and in dotted keys."""

    name = ""

    def __post_init__(self) -> None:
        check_numbers(self, f"{self.name}.")  # every number field, before the section's own checks
        self.validate()

    def validate(self) -> None:
        """Raise ConfigError (one line) for the first field outside what is allowed."""

    def fit(self, config: Any) -> None:
        """Raise ConfigError where this section does not fit the top-level keys of `config` (a TrainConfig)."""

    def key(self, field_name: str) -> str:
        return f"{self.name}.{field_name}"

    def _positive(self, *names: str, zero_ok: bool = False) -> None:
        for n in names:
            positive(self.key(n), getattr(self, n), zero_ok=zero_ok)


def did_you_mean(key: str, top: list[str], dotted: list[str]) -> str:
    """` (did you mean mnse.theta_lr?)` for a key that is a section's field or close to a key; else ``."""
    same_leaf = [k for k in dotted if k.partition(".")[2] == key]
    close = same_leaf or difflib.get_close_matches(key, [*top, *dotted], n=2, cutoff=0.75)
    return f" (did you mean {' or '.join(close)}?)" if close else ""
