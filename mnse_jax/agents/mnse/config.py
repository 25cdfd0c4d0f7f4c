"""MNSE's configuration section (`mnse.*` keys): the action map and the inverse dynamics model."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mnse_jax.config.checks import ConfigError, Section, allowed, field_help, widths

THETA_ESTIMATORS = ("model", "paper", "score")  # model: pathwise through a learned g; paper, score: score functions
THETA_BASELINES = ("none", "mean")
OBJECTIVES = ("paper", "joint")
MODEL_DTYPES = ("float32", "bfloat16")

# Algorithm 1 as the paper writes it: theta on the gap alone (line 9), SAC's entropy on the inner policy (Theorem
# 5.1). A saved section without these keys ran with these values (the registry's `former_defaults`; docs/mnse.md).
ALGORITHM_1 = {"objective": "paper", "entropy": "inner"}
ALGORITHM_1_KEYS = tuple(f"mnse.{k}={v}" for k, v in ALGORITHM_1.items())  # as `key=value` overrides


@dataclass(frozen=True)
class MNSEConfig(Section):
    """MNSE's action map and inverse dynamics model (algo=mnse; docs/mnse.md)."""

    name = "mnse"
    mapping_bins: int = field_help(20, "N: linear pieces of the action map f_theta per action dimension")
    inverse_bins: int = field_help(20, "M: bins of the inverse-dynamics multinomial per action dimension")
    theta_lr: float = field_help(
        3e-4, "learning rate of the action-map parameters theta (Adam); 0 freezes the identity"
    )
    inverse_lr: float = field_help(3e-4, "learning rate of the inverse dynamics model (Adam)")
    inverse_hidden: tuple[int, ...] = field_help(
        (256, 256),
        "hidden layer widths of both models: the inverse dynamics model p_inv and the forward model g "
        "(theta_estimator=model)",
    )
    theta_estimator: str = field_help(
        "model", "theta gradient: model (pathwise through a learned forward model), paper (Eq. 13) or score"
    )
    slope_floor: float = field_help(
        0.1, "k_min of the action map's slopes (mean slope 1), in [0, 1); 0 = the paper's map"
    )
    theta_baseline: str = field_help("none", "variance reduction of the theta gradient: none or mean (batch baseline)")
    gap_reward: bool = field_help(False, "Eq. 9 reading: add alpha * log p_inv(e|s,s') to the reward")
    objective: str = field_help(
        "joint",
        "theta's objective: joint (Eq. 9: Q(s, f_theta(e)) + alpha * gap, on the stored inner action; needs "
        "theta_estimator=model) or paper (the gap alone, Algorithm 1 line 9, on re-inverted e)",
    )
    gap_weight: float = field_help(
        1.0,
        "w, the gap term's weight in theta's joint objective Q + w * alpha * gap: 1 = Eq. 9, 0 = theta on Q alone "
        "(the control that asks whether next-state entropy matters); objective=joint only",
    )
    inverse_target: str = field_help(
        "stored",
        "what p_inv is fit on: stored (the inner action e: the stored one with objective=joint, f^-1(a_t) with "
        "paper) or applied (the applied action's bins, which do not move with theta, converted to e's bins through "
        "the current map)",
    )
    entropy: str = field_help(
        "applied",
        "entropy bookkeeping of the SAC part: inner (Theorem 5.1: log pi_i(e|s), alpha's target on H(pi_i)) or "
        "applied (Eq. 8: log pi(a|s) = log pi_i(e|s) - log|df/de|, alpha's target on H(pi))",
    )

    model_every: int = field_help(
        1,
        "k: the two models (p_inv and g) take their gradient step on every k-th update only; theta and SAC step on "
        "every update with the models as last fitted, and the diagnostics (entropy measures, lag) are logged on the "
        "models' updates only. 1 = every update; k must divide the updates per vector step",
    )
    model_dtype: str = field_help(
        "float32",
        "compute dtype of both models' networks: float32 or bfloat16 (parameters stay float32; their outputs are "
        "cast to float32 before any softmax, loss or gradient)",
    )

    def validate(self) -> None:
        if self.model_every < 1:
            raise ConfigError(f"{self.key('model_every')}={self.model_every!r} is out of range; allowed: >= 1")
        allowed(self.key("model_dtype"), self.model_dtype, MODEL_DTYPES)
        allowed(self.key("theta_estimator"), self.theta_estimator, THETA_ESTIMATORS)
        allowed(self.key("objective"), self.objective, OBJECTIVES)
        allowed(self.key("entropy"), self.entropy, ("inner", "applied"))
        allowed(self.key("inverse_target"), self.inverse_target, ("stored", "applied"))
        if self.objective == "joint" and self.theta_estimator != "model":
            raise ConfigError(
                f"{self.key('theta_estimator')}={self.theta_estimator!r} does not fit "
                f"{self.key('objective')}='joint'; allowed: model (the joint objective's gap is "
                f"pathwise through the forward model), or {self.key('objective')}=paper for the other estimators"
            )
        if not 0.0 <= self.gap_weight <= 1e6:
            raise ConfigError(
                f"{self.key('gap_weight')}={self.gap_weight!r} is out of range; allowed: 0 <= value <= 1e6"
            )
        if self.gap_weight != 1.0 and self.objective != "joint":
            raise ConfigError(
                f"{self.key('gap_weight')}={self.gap_weight!r} does not fit {self.key('objective')}="
                f"{self.objective!r}; allowed: 1 (the paper objective is the gap alone), or "
                f"{self.key('objective')}=joint"
            )
        if not 0.0 <= self.slope_floor < 1.0:
            raise ConfigError(
                f"{self.key('slope_floor')}={self.slope_floor!r} is out of range; allowed: 0 <= value < 1"
            )
        allowed(self.key("theta_baseline"), self.theta_baseline, THETA_BASELINES)
        self._positive("mapping_bins", "inverse_bins", "inverse_lr")
        self._positive("theta_lr", zero_ok=True)  # 0 freezes the map at the identity (a control)
        widths(self.key("inverse_hidden"), self.inverse_hidden)

    def fit(self, config: Any) -> None:
        n = config.updates_per_vector_step
        if self.model_every == 1 or abs(config.num_envs * config.updates_per_step - n) > 1e-9:  # fractional: own error
            return
        if n % self.model_every:
            raise ConfigError(
                f"{self.key('model_every')}={self.model_every} does not divide the {n} updates per vector step "
                f"(num_envs={config.num_envs} x updates_per_step={config.updates_per_step:g}); allowed: a divisor "
                f"of {n}"
            )
