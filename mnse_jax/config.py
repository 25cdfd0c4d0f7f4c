"""Typed, frozen training configuration, its validation and the derived schedule (presets: `presets.py`).

The keys every algorithm shares are flat fields of `TrainConfig`; each algorithm's own settings live in its frozen
sections (`mnse_jax.sections`: `config.mnse.theta_lr`, `config.ppo.clip`), and the sections an algorithm reads are
`mnse_jax.algorithms.ALGORITHMS[algo].sections`. A section the algorithm does not read must keep its defaults.
Every field carries its help text in `metadata["help"]`, which is what `python -m mnse_jax.train --help` prints.
Fields left `None` are derived (see the properties); nothing is mutated after construction.

Overrides (`TrainConfig.from_preset(name, **overrides)`, `config.replace(**changes)`) take top-level keys, a
section as a dict (merged onto the current values: `mnse={"theta_lr": 1e-3}`) or as a dataclass (replaces the
section), or dotted keys (`**{"mnse.theta_lr": 1e-3}`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from mnse_jax import algorithms
from mnse_jax.algorithms import ALGO_NAMES as ALGOS
from mnse_jax.config_compat import RENAMED
from mnse_jax.presets import PRESETS, preset_algos, preset_values
from mnse_jax.sections import (
    SECTIONS,
    ConfigError,
    MinRedConfig,
    MNSEConfig,
    NovelDConfig,
    PPOConfig,
    SACConfig,
    Section,
    TD3Config,
    allowed,
    positive,
    section_fields,
    widths,
)

BACKENDS = ("mjx", "generalized", "positional", "spring")
ACTIVATIONS = ("relu", "tanh", "silu", "elu")

__all__ = ["SECTIONS", "ConfigError", "TrainConfig", "validate"]


def _f(default: Any, help: str) -> Any:
    return field(default=default, metadata={"help": help})


def _section(cls: type[Section]) -> Any:
    return field(default_factory=cls, metadata={"help": (cls.__doc__ or "").strip(), "section": True})


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on; `TrainConfig.from_preset(name, **overrides)` builds one."""

    # --- environment
    env: str = _f("pointmass", "environment: ant, halfcheetah, hopper, walker2d, humanoid, pointmass, onestep")
    actuator: str = _f("default", "actuator nonlinearity: default (paper table 2), none, saturation, deadzone")
    eap: float = _f(1.0, "effective action proportion of the actuator, in (0, 1]; 1 = no nonlinearity")
    backend: str = _f("mjx", "Brax physics backend for the MuJoCo environments")
    episode_length: int = _f(1000, "time limit in environment steps (a truncation, not a termination)")
    solver_iterations: int | None = _f(None, "MuJoCo solver iterations; null keeps Brax's per-env setting")
    ls_iterations: int | None = _f(None, "MuJoCo line-search iterations; null keeps Brax's per-env setting")
    # --- run
    algo: str = _f("sac", "algorithm: sac, mnse, td3, noveld, minred, ppo")
    preset: str = _f(
        "fast",
        "hyper-parameter preset applied before the other keys: fast, paper, smoke, td3_paper, ppo_paper, ppo_mjx",
    )
    seed: int = _f(0, "random seed of the first run; run i of `seeds` uses seed + i")
    seeds: int = _f(1, "independent seeds trained together in one program (vmapped)")
    num_envs: int = _f(128, "environments stepped in parallel per seed")
    total_steps: int = _f(1_000_000, "environment steps per seed (rounded up to whole logging chunks)")
    run_dir: str | None = _f(None, "output directory; null = runs/<env>-<algo>-eap<eap>-<time>")
    resume: str | None = _f(None, "run directory to continue from its latest checkpoint")
    log_every: int = _f(10_000, "environment steps per compiled chunk: metrics are written after each")
    eval_every: int = _f(50_000, "environment steps between deterministic evaluations (multiple of log_every)")
    eval_episodes: int = _f(16, "episodes per evaluation, run in parallel")
    checkpoint_every: int = _f(100_000, "environment steps between checkpoints (also at the end and on Ctrl-C)")
    progress: bool = _f(True, "show a progress bar with env steps/s and ETA")
    compile_cache: str | None = _f(
        "~/.cache/mnse_jax/xla",
        "persistent XLA compilation cache directory (a repeated configuration skips XLA compilation); null = off",
    )
    parallel_compile: bool | None = _f(
        None,
        "XLA-compile the run's four programs concurrently in threads before the run starts (ant on a 16-core GPU "
        "host: 73 s -> 37 s to compile); null = on unless the backend is CPU, where XLA already uses the cores",
    )
    # --- learning (shared by the algorithms)
    batch_size: int = _f(256, "minibatch size of every gradient update")
    buffer_size: int = _f(1_000_000, "replay capacity per seed (capped at total_steps)")
    learning_starts: int = _f(10_000, "environment steps of uniform random actions before updates begin")
    updates_per_step: float = _f(0.25, "gradient updates per environment step (x num_envs per vector step)")
    update_unroll: int = _f(1, "updates per iteration of the compiled update loop (lax.scan unroll; same results)")
    gamma: float = _f(0.99, "discount factor")
    tau: float = _f(0.005, "Polyak coefficient of the target critics")
    actor_lr: float = _f(3e-4, "actor learning rate (Adam)")
    critic_lr: float = _f(3e-4, "critic learning rate (Adam)")
    hidden: tuple[int, ...] = _f((256, 256), "hidden layer widths of actor and critics")
    activation: str = _f("relu", "hidden activation: relu, tanh, silu, elu")
    normalize_obs: bool = _f(True, "normalize observations with running mean and variance")
    reward_scale: float = _f(1.0, "multiplier on rewards in the critic target")
    # --- diagnostics
    nse_states: int = _f(8, "start states of the next-state entropy estimate (fixed for the whole run)")
    nse_samples: int = _f(256, "policy samples per start state for the kNN next-state entropy estimate")
    # --- per-algorithm sections (dotted keys; a section the algorithm does not read keeps its defaults)
    sac: SACConfig = _section(SACConfig)
    mnse: MNSEConfig = _section(MNSEConfig)
    td3: TD3Config = _section(TD3Config)
    noveld: NovelDConfig = _section(NovelDConfig)
    minred: MinRedConfig = _section(MinRedConfig)
    ppo: PPOConfig = _section(PPOConfig)

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def from_preset(cls, name: str = "fast", **overrides: Any) -> TrainConfig:
        """The preset's values (its sections the algorithm reads), then `overrides` on top (see the module doc)."""
        if name not in PRESETS:
            raise ConfigError(f"preset={name!r} is not allowed; allowed: {', '.join(PRESETS)}")
        algo = overrides.get("algo", PRESETS[name].get("algo", _TOP["algo"].default))
        values = apply_overrides({}, {**preset_values(name, algo), "preset": name})
        return build(apply_overrides(values, overrides))

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with `changes` (top-level keys, sections as dicts or dataclasses, dotted keys), validated."""
        return build(apply_overrides(as_dict(self), changes))

    # --- runs trained together
    @property
    def _sweep(self) -> tuple[str, tuple[float, ...]] | None:
        for key, leaf in algorithms.get(self.algo).sweeps.items():
            section, _, name = key.partition(".")
            values = getattr(getattr(self, section), name)
            if values is not None:
                return leaf, tuple(float(v) for v in values)
        return None

    @property
    def sweep_leaf(self) -> str | None:
        """The agent-state leaf that each run of a sweep sets (`Algorithm.sweeps`); None outside a sweep."""
        return self._sweep[0] if self._sweep else None

    @property
    def sweep_values(self) -> tuple[float, ...] | None:
        """The values of the algorithm's sweep that is set (e.g. `noveld.coefs`); None outside a sweep."""
        return self._sweep[1] if self._sweep else None

    @property
    def num_runs(self) -> int:
        """Runs vmapped in one program: `seeds`, times the number of sweep values."""
        return self.seeds * len(self.sweep_values or (None,))

    @property
    def run_seeds(self) -> tuple[int, ...]:
        """The seed of each run (value-major in a sweep: the seeds repeat per sweep value)."""
        return tuple(self.seed + i % self.seeds for i in range(self.num_runs))

    @property
    def run_sweep_values(self) -> tuple[float, ...] | None:
        """The sweep value of each run (value-major); None outside a sweep."""
        if self.sweep_values is None:
            return None
        return tuple(v for v in self.sweep_values for _ in range(self.seeds))

    # --- derived schedule (per seed)
    @property
    def on_policy(self) -> bool:
        return algorithms.get(self.algo).trainer == "on_policy"

    @property
    def updates_per_vector_step(self) -> int:
        return round(self.num_envs * self.updates_per_step)

    @property
    def steps_per_chunk(self) -> int:
        """Vector steps in one compiled training chunk (whole rollouts for an on-policy algorithm)."""
        if self.on_policy:
            rollout = self.ppo.unroll_length
            return rollout * max(1, math.ceil(self.log_every / (self.num_envs * rollout)))
        return max(1, math.ceil(self.log_every / self.num_envs))

    @property
    def prefill_steps(self) -> int:
        """Vector steps of random actions before learning starts (none on-policy)."""
        return 0 if self.on_policy else math.ceil(self.learning_starts / self.num_envs)

    @property
    def num_chunks(self) -> int:
        """Training chunks after the prefill (at least one)."""
        remaining = math.ceil(self.total_steps / self.num_envs) - self.prefill_steps
        return max(1, math.ceil(remaining / self.steps_per_chunk))

    @property
    def chunk_env_steps(self) -> int:
        return self.steps_per_chunk * self.num_envs

    def env_steps_after(self, chunks: int) -> int:
        """Environment steps per seed once the prefill and `chunks` training chunks have run."""
        return (self.prefill_steps + chunks * self.steps_per_chunk) * self.num_envs

    @property
    def total_env_steps(self) -> int:
        """Environment steps actually run per seed (total_steps rounded up to whole chunks)."""
        return self.env_steps_after(self.num_chunks)

    @property
    def chunks_per_eval(self) -> int:
        return max(1, round(self.eval_every / self.chunk_env_steps))

    @property
    def chunks_per_checkpoint(self) -> int:
        return max(1, round(self.checkpoint_every / self.chunk_env_steps))

    @property
    def buffer_capacity(self) -> int:
        return min(self.buffer_size, self.total_env_steps)


_TOP = {f.name: f for f in dataclasses.fields(TrainConfig) if f.name not in SECTIONS}
"""The top-level (flat) fields, by name."""


def as_dict(config: TrainConfig) -> dict[str, Any]:
    """Top-level values, and each section as a dict of its fields."""
    out = {name: getattr(config, name) for name in _TOP}
    for name in SECTIONS:
        section = getattr(config, name)
        out[name] = {f: getattr(section, f) for f in section_fields(name)}
    return out


def _unknown(key: str) -> ConfigError:
    if key in RENAMED:
        return ConfigError(f"{key} is now {RENAMED[key]}")
    return ConfigError(f"unknown key {key!r}; allowed: {', '.join(_TOP)}, or a section key ({', '.join(SECTIONS)})")


def _check_section_keys(section: str, names: Any) -> None:
    fields = section_fields(section)
    for name in names:
        if name not in fields:
            raise ConfigError(f"unknown key {section}.{name}; keys of {section}: {', '.join(fields)}")


def apply_overrides(values: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """`values` (as `as_dict` gives) with `overrides`: top-level keys, sections as dicts or dataclasses, dotted keys."""
    out = {k: dict(v) if k in SECTIONS else v for k, v in values.items()}
    for key, value in overrides.items():
        section, dot, name = key.partition(".")
        if dot and section in SECTIONS:
            _check_section_keys(section, [name])
            out.setdefault(section, {})[name] = value
        elif key in SECTIONS and isinstance(value, SECTIONS[key]):
            out[key] = {f: getattr(value, f) for f in section_fields(key)}
        elif key in SECTIONS and isinstance(value, dict):
            _check_section_keys(key, value)
            out[key] = {**out.get(key, {}), **value}
        elif key in SECTIONS:
            raise ConfigError(f"{key}={value!r} is invalid; allowed: a dict of {key} keys or a {SECTIONS[key].__name__}")
        elif key in _TOP:
            out[key] = value
        else:
            raise _unknown(key)
    return out


def build(values: dict[str, Any]) -> TrainConfig:
    """A validated TrainConfig from `as_dict`-shaped values (missing keys keep their defaults)."""
    sections = {k: SECTIONS[k](**v) for k, v in values.items() if k in SECTIONS}
    return TrainConfig(**{k: v for k, v in values.items() if k not in SECTIONS}, **sections)


def unused_section_error(key: str, algo: str) -> ConfigError:
    """The one-line error for a key of a section that `algo` does not read."""
    sections = algorithms.get(algo).sections
    return ConfigError(
        f"{key} is a {key.partition('.')[0]} setting; algo={algo} does not use it "
        f"(sections of {algo}: {', '.join(sections) or 'none'})"
    )


def validate(c: TrainConfig) -> None:
    """Raise ConfigError (one line) for the first value outside what is allowed."""
    from mnse_jax.envs import ACTUATORS, ENV_NAMES  # late import: envs imports brax

    allowed("env", c.env, ENV_NAMES)
    allowed("actuator", c.actuator, ("default", *ACTUATORS))
    allowed("algo", c.algo, ALGOS)
    allowed("backend", c.backend, BACKENDS)
    allowed("activation", c.activation, ACTIVATIONS)
    allowed("preset", c.preset, tuple(PRESETS))
    if not 0.0 < c.eap <= 1.0:
        raise ConfigError(f"eap={c.eap!r} is out of range; allowed: 0 < eap <= 1")
    for name in ("episode_length", "seeds", "num_envs", "total_steps", "log_every", "eval_every", "eval_episodes"):
        positive(name, getattr(c, name))
    for name in ("checkpoint_every", "batch_size", "buffer_size", "update_unroll"):
        positive(name, getattr(c, name))
    for name in ("learning_starts", "seed"):
        positive(name, getattr(c, name), zero_ok=True)
    if c.compile_cache is not None and not c.compile_cache.strip():
        raise ConfigError(f"compile_cache={c.compile_cache!r} is invalid; allowed: a directory path or null")
    for name in ("solver_iterations", "ls_iterations"):
        if getattr(c, name) is not None:
            positive(name, getattr(c, name))
    for name in ("actor_lr", "critic_lr", "updates_per_step", "reward_scale"):
        positive(name, getattr(c, name))
    if not 0.0 <= c.gamma <= 1.0:
        raise ConfigError(f"gamma={c.gamma!r} is out of range; allowed: 0 <= gamma <= 1")
    if not 0.0 < c.tau <= 1.0:
        raise ConfigError(f"tau={c.tau!r} is out of range; allowed: 0 < tau <= 1")
    widths("hidden", c.hidden)
    if c.nse_samples < 4:
        raise ConfigError(f"nse_samples={c.nse_samples!r} is out of range; allowed: >= 4 (kNN with k=3)")
    fits = preset_algos(c.preset)
    if c.algo not in fits:
        raise ConfigError(f"preset={c.preset!r} does not fit algo={c.algo!r}; allowed with it: {', '.join(fits)}")
    used = algorithms.get(c.algo).sections
    for name, cls in SECTIONS.items():
        section = getattr(c, name)
        if name in used:
            section.fit(c)
            continue
        default = cls()
        changed = next((f for f in section_fields(name) if getattr(section, f) != getattr(default, f)), None)
        if changed is not None:
            raise unused_section_error(f"{name}.{changed}", c.algo)
    if c.on_policy:
        return
    ups = c.num_envs * c.updates_per_step
    if abs(ups - round(ups)) > 1e-9 or round(ups) < 1:
        raise ConfigError(
            f"updates_per_step={c.updates_per_step!r} with num_envs={c.num_envs} gives {ups:g} updates per "
            "vector step; allowed: num_envs * updates_per_step a positive integer"
        )
    if c.learning_starts >= c.total_steps:
        raise ConfigError(
            f"learning_starts={c.learning_starts} leaves no training within total_steps={c.total_steps}; "
            "allowed: learning_starts < total_steps"
        )
