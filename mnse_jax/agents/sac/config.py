"""SAC's configuration section (`sac.*` keys), also read by MNSE, NovelD and MinRed."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mnse_jax.config.checks import ConfigError, Section, allowed, field_help, nonlinear_actuators

TARGET_ENTROPY_SHIFTS = ("none", "actuator")


@dataclass(frozen=True)
class SACConfig(Section):
    """SAC's temperature (used by sac, mnse, noveld, minred)."""

    name = "sac"
    alpha_lr: float = field_help(3e-4, "temperature learning rate (Adam)")
    init_alpha: float = field_help(1.0, "initial temperature")
    target_entropy: float | None = field_help(None, "target entropy of the temperature loss; null = -|A|")
    target_entropy_shift: str = field_help(
        "none",
        "added to the target entropy: none, or actuator (|A| ln of the oracle map's slope onto the actuator's "
        "effective range, |A| ln eap for saturation and dead zone: the noise-matched SAC control)",
    )

    def validate(self) -> None:
        self._positive("alpha_lr", "init_alpha")
        allowed(self.key("target_entropy_shift"), self.target_entropy_shift, TARGET_ENTROPY_SHIFTS)

    def fit(self, config: Any) -> None:
        if self.target_entropy_shift == "none":
            return
        from mnse_jax.envs import resolve_actuator  # late: envs.actuators imports jax (the sections need none)

        key = f"{self.key('target_entropy_shift')}={self.target_entropy_shift!r}"
        if resolve_actuator(config.env, config.actuator) == "none":
            raise ConfigError(f"{key} needs an actuator nonlinearity; allowed: actuator={nonlinear_actuators()}")
        if config.eaps is not None:
            raise ConfigError(f"{key} does not fit an eaps sweep (the shift depends on eap); allowed: eaps=null")

    def target_entropy_for(self, act_size: int, log_slope: float = 0.0) -> float:
        """The temperature's target: `target_entropy` (null: -|A|), plus |A| * log_slope with shift=actuator."""
        base = float(-act_size) if self.target_entropy is None else float(self.target_entropy)
        return base + (act_size * float(log_slope) if self.target_entropy_shift == "actuator" else 0.0)


def actuator_log_slope(config: Any) -> float:
    """ln of the oracle map's slope for `config`'s actuator and eap (0 without a nonlinearity or in a sweep)."""
    from mnse_jax.envs import resolve_actuator  # late: envs.actuators imports jax (the sections need none)
    from mnse_jax.envs.actuators import oracle_log_slope

    if config.eaps is not None:
        return 0.0
    return oracle_log_slope(config.eap, resolve_actuator(config.env, config.actuator))
