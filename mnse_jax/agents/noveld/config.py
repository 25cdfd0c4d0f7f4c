"""NovelD's configuration section (`noveld.*` keys)."""

from __future__ import annotations

from dataclasses import dataclass

from mnse_jax.agents.bonus import BonusConfig
from mnse_jax.config.checks import field_help


@dataclass(frozen=True)
class NovelDConfig(BonusConfig):
    """NovelD on SAC (algo=noveld; docs/baselines.md)."""

    name = "noveld"
    lr: float = field_help(3e-4, "learning rate of the predictor (Adam)")
    hidden: tuple[int, ...] = field_help((256, 256), "hidden widths of the random target and the predictor")
    alpha: float = field_help(0.5, "alpha of the bonus max(n(s') - alpha n(s), 0)")
    embed: int = field_help(64, "output width of the random target and the predictor")
    normalize: bool = field_help(True, "divide the bonus by a running mean of the novelty n(s')")

    def validate(self) -> None:
        super().validate()
        self._positive("alpha", zero_ok=True)
        self._positive("embed")
