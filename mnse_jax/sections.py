"""Per-algorithm configuration sections: frozen dataclasses, set with dotted keys (`mnse.theta_lr=1e-4`).

Each section validates its own fields on construction (`validate`); `fit` checks what depends on the top-level
keys. Which sections an algorithm reads is `mnse_jax.algorithms.ALGORITHMS[algo].sections`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

INT32_MAX = 2**31 - 1  # the compiled programs count and index in int32
FLOAT32_MAX = 3.4028234663852886e38  # the programs compute in float32: a larger number is inf there


class ConfigError(ValueError):
    """A configuration value outside what is allowed; the message is one line naming the value."""


def _f(default: Any, help: str) -> Any:
    return field(default=default, metadata={"help": help})


def allowed(name: str, value: Any, options: tuple[str, ...]) -> None:
    """ConfigError unless `value` is one of `options`."""
    if value not in options:
        raise ConfigError(f"{name}={value!r} is not allowed; allowed: {', '.join(options)}")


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


@dataclass(frozen=True)
class SACConfig(Section):
    """SAC's temperature (used by sac, mnse, noveld, minred)."""

    name = "sac"
    alpha_lr: float = _f(3e-4, "temperature learning rate (Adam)")
    init_alpha: float = _f(1.0, "initial temperature")
    target_entropy: float | None = _f(None, "target entropy of the temperature loss; null = -|A|")

    def validate(self) -> None:
        self._positive("alpha_lr", "init_alpha")

    def target_entropy_for(self, act_size: int) -> float:
        return float(-act_size) if self.target_entropy is None else float(self.target_entropy)


@dataclass(frozen=True)
class MNSEConfig(Section):
    """MNSE's action map and inverse dynamics model (algo=mnse; docs/mnse.md)."""

    name = "mnse"
    mapping_bins: int = _f(20, "N: linear pieces of the action map f_theta per action dimension")
    inverse_bins: int = _f(20, "M: bins of the inverse-dynamics multinomial per action dimension")
    theta_lr: float = _f(3e-4, "learning rate of the action-map parameters theta (Adam); 0 freezes the identity")
    inverse_lr: float = _f(3e-4, "learning rate of the inverse dynamics model (Adam)")
    inverse_hidden: tuple[int, ...] = _f((256, 256), "hidden layer widths of the inverse dynamics model")
    theta_estimator: str = _f(
        "model", "theta gradient: model (pathwise through a learned forward model), paper (Eq. 13) or score"
    )
    slope_floor: float = _f(0.1, "k_min of the action map's slopes (mean slope 1), in [0, 1); 0 = the paper's map")
    theta_baseline: str = _f("none", "variance reduction of the theta gradient: none or mean (batch baseline)")
    gap_reward: bool = _f(False, "Eq. 9 reading: add alpha * log p_inv(e|s,s') to the reward")
    objective: str = _f(
        "paper",
        "theta's objective: paper (the gap alone, Algorithm 1 line 9, on re-inverted e) or joint (Eq. 9: "
        "Q(s, f_theta(e)) + alpha * gap, on the stored inner action; needs theta_estimator=model)",
    )
    entropy: str = _f(
        "inner",
        "entropy bookkeeping of the SAC part: inner (Theorem 5.1: log pi_i(e|s), alpha's target on H(pi_i)) or "
        "applied (Eq. 8: log pi(a|s) = log pi_i(e|s) - log|df/de|, alpha's target on H(pi))",
    )

    def validate(self) -> None:
        allowed(self.key("theta_estimator"), self.theta_estimator, ("model", "paper", "score"))
        allowed(self.key("objective"), self.objective, ("paper", "joint"))
        allowed(self.key("entropy"), self.entropy, ("inner", "applied"))
        if self.objective == "joint" and self.theta_estimator != "model":
            raise ConfigError(
                f"{self.key('theta_estimator')}={self.theta_estimator!r} does not fit "
                f"{self.key('objective')}='joint'; allowed: model (the joint objective's gap is pathwise through "
                "the forward model)"
            )
        if not 0.0 <= self.slope_floor < 1.0:
            raise ConfigError(
                f"{self.key('slope_floor')}={self.slope_floor!r} is out of range; allowed: 0 <= value < 1"
            )
        allowed(self.key("theta_baseline"), self.theta_baseline, ("none", "mean"))
        self._positive("mapping_bins", "inverse_bins", "inverse_lr")
        self._positive("theta_lr", zero_ok=True)  # 0 freezes the map at the identity (a control)
        widths(self.key("inverse_hidden"), self.inverse_hidden)


@dataclass(frozen=True)
class TD3Config(Section):
    """TD3's noise and delay (algo=td3; docs/baselines.md)."""

    name = "td3"
    exploration_noise: float = _f(0.1, "std of the Gaussian noise added to the actor's action")
    target_noise: float = _f(0.2, "std of the target-policy smoothing noise")
    target_noise_clip: float = _f(0.5, "the smoothing noise is clipped to [-clip, clip]")
    policy_delay: int = _f(2, "critic updates per actor and target update")

    def validate(self) -> None:
        self._positive("exploration_noise", "target_noise", "target_noise_clip", zero_ok=True)
        self._positive("policy_delay")


_COEF_HELP = "intrinsic reward coefficient (paper's search: 5e-3 to 5e-1)"
_COEFS_HELP = (
    "sweep: one run per (coefficient, seed) pair, all vmapped in one program, coefficient-major "
    "(run i: coefs[i // seeds], seed + i % seeds); null = coef for every seed"
)


@dataclass(frozen=True)
class _Bonus(Section):
    """What NovelD and MinRed share: a bonus coefficient and its sweep (then each one's lr and hidden widths)."""

    coef: float = _f(0.05, _COEF_HELP)
    coefs: tuple[float, ...] | None = _f(None, _COEFS_HELP)

    def validate(self) -> None:
        self._positive("coef", zero_ok=True)
        self._positive("lr")
        widths(self.key("hidden"), self.hidden)  # type: ignore[attr-defined]  # declared by each subclass
        if self.coefs is not None and (not self.coefs or any(float(v) < 0 for v in self.coefs)):
            raise ConfigError(
                f"{self.key('coefs')}={list(self.coefs)!r} is invalid; allowed: a non-empty list of numbers >= 0"
            )


@dataclass(frozen=True)
class NovelDConfig(_Bonus):
    """NovelD on SAC (algo=noveld; docs/baselines.md)."""

    name = "noveld"
    lr: float = _f(3e-4, "learning rate of the predictor (Adam)")
    hidden: tuple[int, ...] = _f((256, 256), "hidden widths of the random target and the predictor")
    alpha: float = _f(0.5, "alpha of the bonus max(n(s') - alpha n(s), 0)")
    embed: int = _f(64, "output width of the random target and the predictor")
    normalize: bool = _f(True, "divide the bonus by a running mean of the novelty n(s')")

    def validate(self) -> None:
        super().validate()
        self._positive("alpha", zero_ok=True)
        self._positive("embed")


@dataclass(frozen=True)
class MinRedConfig(_Bonus):
    """MinRed on SAC (algo=minred; docs/baselines.md)."""

    name = "minred"
    lr: float = _f(3e-4, "learning rate of the action model (Adam)")
    hidden: tuple[int, ...] = _f((256, 256), "hidden widths of the action model")
    importance: bool = _f(False, "weight the action model fit by pi/mu, clipped to [1e-4, 10]")


@dataclass(frozen=True)
class PPOConfig(Section):
    """PPO (algo=ppo; docs/ppo.md). PPO also uses gamma, hidden, activation, normalize_obs and reward_scale."""

    name = "ppo"
    unroll_length: int = _f(32, "rollout steps per environment between updates (SB3 n_steps)")
    minibatches: int = _f(8, "minibatches per epoch; num_envs * ppo.unroll_length must divide evenly")
    epochs: int = _f(4, "passes over each rollout (SB3 n_epochs)")
    lr: float = _f(3e-4, "learning rate of the policy and value networks (one Adam)")
    clip: float = _f(0.2, "clip range epsilon of the probability ratio")
    value_clip: float | None = _f(None, "clip of the value change per update (PPO2); null = unclipped")
    gae_lambda: float = _f(0.95, "lambda of the generalized advantage estimate")
    entropy_coef: float = _f(0.0, "coefficient of the entropy bonus")
    value_coef: float = _f(0.5, "coefficient of the value loss")
    max_grad_norm: float = _f(0.5, "global gradient-norm clip")
    log_std_init: float = _f(0.0, "initial log standard deviation of the Gaussian policy")
    normalize_reward: bool = _f(True, "divide rewards by the running std of the discounted return")
    normalize_advantage: bool = _f(True, "standardize advantages within each minibatch")

    def validate(self) -> None:
        self._positive("unroll_length", "minibatches", "epochs", "lr", "clip", "max_grad_norm")
        self._positive("entropy_coef", "value_coef", zero_ok=True)
        if self.value_clip is not None:
            self._positive("value_clip")
        if not 0.0 <= self.gae_lambda <= 1.0:
            raise ConfigError(f"ppo.gae_lambda={self.gae_lambda!r} is out of range; allowed: 0 <= gae_lambda <= 1")

    def fit(self, config: Any) -> None:
        rollout = config.num_envs * self.unroll_length
        if rollout % self.minibatches:
            raise ConfigError(
                f"ppo.minibatches={self.minibatches!r} does not divide num_envs * ppo.unroll_length = {rollout}; "
                "allowed: a divisor"
            )


SECTIONS: dict[str, type[Section]] = {
    s.name: s for s in (SACConfig, MNSEConfig, TD3Config, NovelDConfig, MinRedConfig, PPOConfig)
}
"""Section key -> its dataclass (the order of `--help` and of config.yaml)."""


def section_fields(name: str) -> dict[str, dataclasses.Field]:
    """The fields of section `name`, by field name."""
    return {f.name: f for f in dataclasses.fields(SECTIONS[name])}  # type: ignore[arg-type]
