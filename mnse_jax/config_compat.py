"""The flat configuration of earlier versions (one key per setting) and its translation into sections.

A run directory written before the sections existed has a flat `config.yaml` (`theta_lr: 0.001`,
`ppo_clip: 0.2`, ...). `translate` turns it into the nested form: each old key goes to its section
(`RENAMED`), and keys of sections the run's algorithm does not read are dropped (they had no effect on it).
The NovelD/MinRed keys (`bonus_*`) go to the section of the run's algorithm. Settings added since keep the value
that reproduces the old run (`mnse.slope_floor: 0`: the map had no floor then).
"""

from __future__ import annotations

from typing import Any

from mnse_jax.sections import ConfigError

_SECTION_KEYS = {
    "sac": ("alpha_lr", "init_alpha", "target_entropy"),
    "mnse": (
        "mapping_bins",
        "inverse_bins",
        "theta_lr",
        "inverse_lr",
        "inverse_hidden",
        "theta_estimator",
        "theta_baseline",
        "gap_reward",
    ),
    "td3": ("exploration_noise", "target_noise", "target_noise_clip", "policy_delay"),
}
_BONUS = {"bonus_coef": "coef", "bonus_coefs": "coefs", "bonus_lr": "lr", "bonus_hidden": "hidden"}
_NOVELD = {"novelty_alpha": "alpha", "novelty_embed": "embed", "novelty_normalize": "normalize"}
_PPO = (
    "unroll_length",
    "minibatches",
    "epochs",
    "lr",
    "clip",
    "value_clip",
    "gae_lambda",
    "entropy_coef",
    "value_coef",
    "max_grad_norm",
    "log_std_init",
    "normalize_reward",
    "normalize_advantage",
)

OLD_KEYS: dict[str, tuple[str, ...]] = {
    **{old: (f"{section}.{old}",) for section, keys in _SECTION_KEYS.items() for old in keys},
    **{old: (f"noveld.{new}", f"minred.{new}") for old, new in _BONUS.items()},
    **{old: (f"noveld.{new}",) for old, new in _NOVELD.items()},
    "minred_importance": ("minred.importance",),
    **{f"ppo_{key}": (f"ppo.{key}",) for key in _PPO},
}
"""Flat key of earlier versions -> its dotted key(s) now (the bonus keys: one per algorithm that reads them)."""

RENAMED: dict[str, str] = {old: " or ".join(new) for old, new in OLD_KEYS.items()}
"""Flat key of earlier versions -> what to type now, for error messages."""


def is_old_form(saved: dict[str, Any]) -> bool:
    """True if `saved` (a config.yaml's mapping) has flat keys of earlier versions."""
    return any(key in OLD_KEYS for key in saved)


def translate(saved: dict[str, Any], sections_of: Any, top_keys: Any) -> dict[str, Any]:
    """The nested form of a flat `saved` configuration.

    `sections_of(algo)` gives the sections the algorithm reads; `top_keys` are today's flat keys. A key that is
    neither today's nor a former one is refused (a one-line ConfigError saying why).
    """
    algo = saved.get("algo", "sac")
    used = sections_of(algo)
    out: dict[str, Any] = {}
    for key, value in saved.items():
        if key in top_keys:
            out[key] = value
            continue
        if key not in OLD_KEYS:
            raise ConfigError(
                f"config.yaml key {key!r} is neither a setting of this version nor a former one; "
                "cannot translate it (remove it or start a new run)"
            )
        for new in OLD_KEYS[key]:
            section, _, name = new.partition(".")
            if section in used:
                out.setdefault(section, {})[name] = value
    if "mnse" in used:  # earlier versions had no slope floor: the same theta must give the same map
        out.setdefault("mnse", {}).setdefault("slope_floor", 0.0)
    return out
