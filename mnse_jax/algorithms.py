"""The algorithm registry: one entry per algorithm, the only place that lists them.

An entry names its agent factory, the trainer that runs it, the configuration sections it reads, the agent-state
leaves a sweep may set per run, and its extra per-step diagnostics. Factories are `"module:function"` strings,
imported only when used, so one algorithm's dependencies never load for another (and `--help` loads no jax).
Adding an algorithm: its agent module (and losses), one `Algorithm` entry here, and its config section (a frozen
dataclass in `mnse_jax/sections.py`, added to `SECTIONS` and as a field of `TrainConfig`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal


@dataclass(frozen=True)
class Algorithm:
    """What the generic training code needs to know about one algorithm."""

    name: str
    trainer: Literal["off_policy", "on_policy"]
    """Which trainer runs it: replay and updates per vector step, or rollouts and epochs."""
    agent: str
    """`"module:function"` of the agent factory `(config, obs_size, act_size) -> Agent` (on-policy: its own)."""
    sections: tuple[str, ...] = ()
    """Configuration sections it reads (a key of any other section is an error with this algorithm)."""
    sweeps: Mapping[str, str] = field(default_factory=dict)
    """Dotted configuration key of a sweep's values -> the scalar leaf of the agent state each run sets.

    `{"noveld.coefs": "bonus_coef"}`: with `noveld.coefs=[a, b]`, run i's agent gets `bonus_coef = coefs[i // seeds]`
    (`TrainConfig.sweep`, `TrainConfig.run_sweep_values`); the key's field is a tuple of floats or None (no sweep).
    """
    step_metrics: str | None = None
    """`"module:function"` of `(extras, config, eap) -> metrics`: per-step diagnostics from the agent's action extras
    (`eap`: the run's EAP, `training.base.run_eap`)."""

    def load(self, attr: Literal["agent", "step_metrics"]) -> Callable[..., Any]:
        """The function that `attr` names, imported now."""
        module, _, function = getattr(self, attr).partition(":")
        return getattr(importlib.import_module(module), function)


ALGORITHMS: dict[str, Algorithm] = {
    a.name: a
    for a in (
        Algorithm("sac", "off_policy", "mnse_jax.agents.sac:make_sac", sections=("sac",)),
        Algorithm(
            "mnse",
            "off_policy",
            "mnse_jax.agents.mnse:make_mnse",
            sections=("sac", "mnse"),
            step_metrics="mnse_jax.agents.mnse:step_metrics",
        ),
        Algorithm("td3", "off_policy", "mnse_jax.agents.td3:make_td3", sections=("td3",)),
        Algorithm(
            "noveld",
            "off_policy",
            "mnse_jax.agents.noveld:make_noveld",
            sections=("sac", "noveld"),
            sweeps={"noveld.coefs": "bonus_coef"},
        ),
        Algorithm(
            "minred",
            "off_policy",
            "mnse_jax.agents.minred:make_minred",
            sections=("sac", "minred"),
            sweeps={"minred.coefs": "bonus_coef"},
        ),
        Algorithm("ppo", "on_policy", "mnse_jax.agents.ppo:make_ppo_agent", sections=("ppo",)),
    )
}
ALGO_NAMES: tuple[str, ...] = tuple(ALGORITHMS)


def get(name: str) -> Algorithm:
    """The registry entry of `name`; a one-line `ValueError` naming the allowed names otherwise."""
    if name not in ALGORITHMS:
        raise ValueError(f"algo={name!r} is not allowed; allowed: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]
