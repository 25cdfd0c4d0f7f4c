"""MinRed's configuration section (`minred.*` keys)."""

from __future__ import annotations

from dataclasses import dataclass

from mnse_jax.agents.bonus import BonusConfig
from mnse_jax.config.checks import field_help


@dataclass(frozen=True)
class MinRedConfig(BonusConfig):
    """MinRed on SAC (algo=minred; docs/baselines.md)."""

    name = "minred"
    lr: float = field_help(3e-4, "learning rate of the action model (Adam)")
    hidden: tuple[int, ...] = field_help((256, 256), "hidden widths of the action model")
    importance: bool = field_help(False, "weight the action model fit by pi/mu, clipped to [1e-4, 10]")
