"""SAC's configuration section (`sac.*` keys), also read by MNSE, NovelD and MinRed."""

from __future__ import annotations

from dataclasses import dataclass

from mnse_jax.config.checks import Section, field_help


@dataclass(frozen=True)
class SACConfig(Section):
    """SAC's temperature (used by sac, mnse, noveld, minred)."""

    name = "sac"
    alpha_lr: float = field_help(3e-4, "temperature learning rate (Adam)")
    init_alpha: float = field_help(1.0, "initial temperature")
    target_entropy: float | None = field_help(None, "target entropy of the temperature loss; null = -|A|")

    def validate(self) -> None:
        self._positive("alpha_lr", "init_alpha")

    def target_entropy_for(self, act_size: int) -> float:
        return float(-act_size) if self.target_entropy is None else float(self.target_entropy)
