"""The algorithm registry: one line per algorithm, the only place that lists them.

An algorithm is one folder `mnse_jax/agents/<name>/`: `agent.py` with `make_agent(config, obs_size, act_size)`
returning an `Agent` (an `OnPolicyAgent` for the on-policy trainer; `core.types`) and, optionally,
`step_metrics(extras, config, eap)`; `losses.py` where it has losses of its own; `config.py` with its configuration
section (a frozen `Section`, set with dotted keys `<name>.key=value`). Its registry line names the trainer that runs
it, the sections it reads, the agent-state leaves a sweep may set and, on-policy, its rollout length. `TrainConfig`
gets one field per section listed here, so adding an algorithm is its folder plus one line below.

The registry imports only the sections (no jax): the configuration reads it, and the agent module is imported when
a trainer builds the agent (`Algorithm.make_agent`).
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Iterator, KeysView, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import MappingProxyType, ModuleType
from typing import TYPE_CHECKING, Any, Literal

from mnse_jax.agents.minred.config import MinRedConfig
from mnse_jax.agents.mnse.config import ALGORITHM_1, MNSEConfig
from mnse_jax.agents.noveld.config import NovelDConfig
from mnse_jax.agents.ppo.config import PPOConfig, unroll_length
from mnse_jax.agents.sac.config import SACConfig
from mnse_jax.agents.td3.config import TD3Config
from mnse_jax.config.checks import Section

if TYPE_CHECKING:
    from mnse_jax.core.types import Agent


@dataclass(frozen=True)
class Algorithm:
    """What the generic training code needs to know about one algorithm."""

    name: str
    """The `algo=` value and the folder `mnse_jax/agents/<name>/`."""
    trainer: Literal["off_policy", "on_policy"]
    """Which trainer runs it: replay and updates per vector step, or rollouts and epochs."""
    configs: tuple[type[Section], ...] = ()
    """Configuration sections it reads (a key of any other section is an error with this algorithm)."""
    sweeps: Mapping[str, str] = field(default_factory=dict)
    """Dotted configuration key of a sweep's values -> the scalar leaf of the agent state each run sets.

    `{"noveld.coefs": "bonus_coef"}`: with `noveld.coefs=[a, b]`, run i's agent gets `bonus_coef = coefs[i // seeds]`
    (`TrainConfig.sweep_values`, `TrainConfig.run_sweep_values`); the key's field is a tuple of floats or None.
    """
    unroll: Callable[[Any], int] | None = None
    """On-policy (required there): `config -> vector steps per rollout`, e.g. PPO's `ppo.unroll_length`; the
    schedule (`TrainConfig.steps_per_chunk`) and the memory estimate read it without building the agent."""
    package: str | None = None
    """The package holding its `agent.py`; None: `mnse_jax.agents.<name>` (another one only for a test's toy)."""
    former_defaults: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Section key -> {field: the value a run saved without that field used}: a section key whose default changed.

    A saved `config.yaml` whose section lacks the key ran with that value, so reading it fills the value in
    (`config.files.FORMER_DEFAULTS`): the new default would silently change what a resumed run computes.
    """

    def __post_init__(self) -> None:
        if (self.trainer == "on_policy") != (self.unroll is not None):
            raise ValueError(f"algorithm {self.name!r}: an on_policy trainer needs unroll=, an off_policy one none")

    def unroll_length(self, config: Any) -> int:
        """Vector steps per rollout of `config`; a ValueError for an off-policy algorithm (it has no rollouts)."""
        if self.unroll is None:
            raise ValueError(f"algo={self.name!r} is off-policy: it has no rollout length")
        return self.unroll(config)

    @property
    def sections(self) -> tuple[str, ...]:
        """The keys of the sections it reads (`("sac", "mnse")`)."""
        return tuple(c.name for c in self.configs)

    @property
    def module(self) -> ModuleType:
        """Its `agents/<name>/agent.py`, imported now."""
        return importlib.import_module(f"{self.package or f'mnse_jax.agents.{self.name}'}.agent")

    @property
    def make_agent(self) -> Callable[[Any, int, int], Agent]:
        """Its agent factory `(config, obs_size, act_size) -> Agent` (an `OnPolicyAgent` for `on_policy`)."""
        return self.module.make_agent

    @property
    def step_metrics(self) -> Callable[..., Any] | None:
        """Its per-step diagnostics `(extras, config, eap) -> metrics` from the action extras, or None."""
        return getattr(self.module, "step_metrics", None)


_REGISTERED: dict[str, Algorithm] = {
    a.name: a
    for a in (
        Algorithm("sac", "off_policy", (SACConfig,)),
        Algorithm("mnse", "off_policy", (SACConfig, MNSEConfig), former_defaults={"mnse": ALGORITHM_1}),
        Algorithm("td3", "off_policy", (TD3Config,)),
        Algorithm("noveld", "off_policy", (SACConfig, NovelDConfig), sweeps={"noveld.coefs": "bonus_coef"}),
        Algorithm("minred", "off_policy", (SACConfig, MinRedConfig), sweeps={"minred.coefs": "bonus_coef"}),
        Algorithm("ppo", "on_policy", (PPOConfig,), unroll=unroll_length),
    )
}
ALGORITHMS: Mapping[str, Algorithm] = MappingProxyType(_REGISTERED)
ALGO_NAMES: KeysView[str] = ALGORITHMS.keys()
"""The `algo=` values, in registry order (a live view: `registered` adds to it)."""

SECTIONS: Mapping[str, type[Section]] = MappingProxyType({c.name: c for a in ALGORITHMS.values() for c in a.configs})
"""Section key -> its dataclass, in registry order (the order of `--help`, of `TrainConfig`'s fields and of
config.yaml)."""


def get(name: str) -> Algorithm:
    """The registry entry of `name`; a one-line `ValueError` naming the allowed names otherwise."""
    if name not in ALGORITHMS:
        raise ValueError(f"algo={name!r} is not allowed; allowed: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


def section_fields(name: str) -> dict[str, Any]:
    """The dataclass fields of section `name`, by field name."""
    return {f.name: f for f in dataclasses.fields(SECTIONS[name])}  # type: ignore[arg-type]


@contextmanager
def registered(algorithm: Algorithm) -> Iterator[Algorithm]:
    """`algorithm` in the registry for the duration of the block: a test's algorithm that lives outside the package.

    Its sections must be registered already (`TrainConfig`'s section fields are fixed when it is defined).
    """
    if algorithm.name in _REGISTERED:
        raise ValueError(f"algo={algorithm.name!r} is registered already; allowed: a new name")
    unknown = [c.name for c in algorithm.configs if SECTIONS.get(c.name) is not c]
    if unknown:
        raise ValueError(f"section {unknown[0]!r} is not a registered section; allowed: {', '.join(SECTIONS)}")
    _REGISTERED[algorithm.name] = algorithm
    try:
        yield algorithm
    finally:
        del _REGISTERED[algorithm.name]
