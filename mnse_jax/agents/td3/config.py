"""TD3's configuration section (`td3.*` keys)."""

from __future__ import annotations

from dataclasses import dataclass

from mnse_jax.config.checks import Section, field_help


@dataclass(frozen=True)
class TD3Config(Section):
    """TD3's noise and delay (algo=td3; docs/baselines.md)."""

    name = "td3"
    exploration_noise: float = field_help(0.1, "std of the Gaussian noise added to the actor's action")
    target_noise: float = field_help(0.2, "std of the target-policy smoothing noise")
    target_noise_clip: float = field_help(0.5, "the smoothing noise is clipped to [-clip, clip]")
    policy_delay: int = field_help(2, "critic updates per actor and target update")

    def validate(self) -> None:
        self._positive("exploration_noise", "target_noise", "target_noise_clip", zero_ok=True)
        self._positive("policy_delay")
