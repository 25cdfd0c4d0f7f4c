"""Typed, frozen training configuration, the derived schedule and the one way to override it (`apply_overrides`).

Shared keys are flat fields of `TrainConfig`; each algorithm's settings are a frozen section beside its agent
(`agents/<algo>/config.py`: `config.mnse.theta_lr`), read only by the algorithms whose registry line lists it. Fields
left `None` are derived (the properties); `metadata["help"]` is what `--help` prints. Overrides (`from_preset(name,
**overrides)`, `config.replace(**changes)`) take top-level keys, dotted keys (`**{"mnse.theta_lr": 1e-3}`), or a
section as a dict (merged onto the current values) or as a dataclass (replaces it); other sections keep defaults.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from mnse_jax.agents import registry as algorithms
from mnse_jax.agents.registry import SECTIONS, section_fields
from mnse_jax.config.bounds import UPPER_BOUNDS
from mnse_jax.config.checks import ConfigError, did_you_mean, field_help
from mnse_jax.config.presets import PRESETS, preset_values
from mnse_jax.config.validate import follow_env, validate

__all__ = ["UPPER_BOUNDS", "TrainConfig", "apply_overrides", "as_dict", "build", "field_of"]

_f = field_help  # short, for the long field list below


def _with_sections(cls: type) -> type:
    """Add one field per registered section (`config.mnse`, `config.ppo`, ...) after the top-level fields, so that an
    algorithm's section needs no edit here (`mnse_jax.agents.registry`)."""
    for name, section in SECTIONS.items():
        cls.__annotations__[name] = section
        about = {"help": (section.__doc__ or "").strip(), "section": True}
        setattr(cls, name, field(default_factory=section, metadata=about))
    return cls


@dataclass(frozen=True)
@_with_sections
class TrainConfig:
    """Everything a training run depends on; `TrainConfig.from_preset(name, **overrides)` builds one."""

    # --- environment
    env: str = _f("pointmass", "environment (the Meta-World tasks need the metaworld extra)")
    actuator: str = _f("default", "actuator nonlinearity (default: the env's, paper table 2)")
    eap: float = _f(1.0, "effective action proportion of the actuator, in (0, 1]; 1 = no nonlinearity")
    eaps: tuple[float, ...] | None = _f(
        None,
        "sweep: one run per (EAP, seed) pair in one program, EAP-major (run i: eaps[i // seeds], seed + i % seeds), "
        "the EAP a traced value of the env state; null = eap for every seed. Not with noveld.coefs / minred.coefs",
    )
    backend: str = _f("mjx", "Brax physics backend for the MuJoCo environments")
    episode_length: int | None = _f(None, "time limit in env steps (a truncation); null = the env's (1000 or 500)")
    solver_iterations: int | None = _f(None, "MuJoCo solver iterations; null keeps Brax's per-env setting")
    ls_iterations: int | None = _f(None, "MuJoCo line-search iterations; null keeps Brax's per-env setting")
    ctrl_cost_on: str = _f("y", "where the control cost is charged (y: the actuator output, u: the action before it)")
    oracle_map: bool = _f(False, "a fixed map of the action range onto the actuator's effective one (a ceiling)")
    # --- run
    algo: str = _f("mnse", "algorithm")
    preset: str = _f("fast", "hyper-parameter preset applied before the other keys")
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
    logger: str = _f("jsonl", "metrics output (jsonl: metrics.jsonl; tensorboard: also events in RUN_DIR/tensorboard)")
    compile_cache: str | None = _f(
        "~/.cache/mnse_jax/xla",
        "persistent XLA compilation cache directory (a repeated configuration skips XLA compilation); null = off",
    )
    parallel_compile: bool | None = _f(
        None,
        "XLA-compile the run's four programs concurrently in threads before the run starts (compile times: "
        "docs/performance.md); null = on unless the backend is CPU, where XLA already uses the cores",
    )
    devices: int | None = _f(
        None, "devices the runs are sharded over: the first N local ones per process; null = all (docs/sharding.md)"
    )
    distributed: str = _f("off", "off (one process) or auto (join the cluster the environment describes)")
    connect_timeout_s: float = _f(300.0, "seconds distributed=auto waits for every process to join (then exit 2)")
    stall_timeout_s: float | None = _f(1800.0, "seconds a chunk or evaluation may take (watchdog, exit 5); null = off")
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
    activation: str = _f("relu", "hidden activation")
    critic_layer_norm: bool = _f(False, "LayerNorm before each hidden activation of the critics (SAC family, TD3)")
    normalize_obs: bool = _f(True, "normalize observations with running mean and variance")
    reward_scale: float = _f(1.0, "multiplier on rewards in the critic target")
    # --- diagnostics
    nse_states: int = _f(8, "start states of the next-state entropy estimate (fixed for the whole run)")
    nse_samples: int = _f(256, "policy samples per start state for the kNN next-state entropy estimate")

    def __post_init__(self) -> None:
        validate(self, UPPER_BOUNDS)  # mnse_jax/config/validate.py

    @classmethod
    def from_preset(cls, name: str = "fast", **overrides: Any) -> TrainConfig:
        """The preset's values (its sections the algorithm reads), then `overrides` on top (see the module doc)."""
        if name not in PRESETS:
            raise ConfigError(f"preset={name!r} is not allowed; allowed: {', '.join(PRESETS)}")
        algo = overrides.get("algo", PRESETS[name].get("algo", TOP_FIELDS["algo"].default))
        values = apply_overrides({}, {**preset_values(name, algo), "preset": name})
        return build(apply_overrides(values, overrides))

    def replace(self, **changes: Any) -> TrainConfig:
        """A validated copy with `changes` (as `from_preset` takes them); a new `env` brings its time limit."""
        return build(apply_overrides(follow_env(as_dict(self), changes), changes))

    @property
    def _sweep(self) -> tuple[str, tuple[float, ...]] | None:
        if self.eaps is not None:  # the trainer's own sweep: leaf "eap" is the env states' EAP
            return "eap", tuple(float(v) for v in self.eaps)
        for key, leaf in algorithms.get(self.algo).sweeps.items():
            section, _, name = key.partition(".")
            values = getattr(getattr(self, section), name)
            if values is not None:
                return leaf, tuple(float(v) for v in values)
        return None

    @property
    def sweep_leaf(self) -> str | None:
        """The leaf that each run of a sweep sets: "eap" (`eaps`), or an agent-state leaf (`Algorithm.sweeps`)."""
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
        values = self.sweep_values
        return None if values is None else tuple(v for v in values for _ in range(self.seeds))

    @property
    def run_eaps(self) -> tuple[float, ...]:
        """The EAP of each run (value-major in an `eaps` sweep, `eap` for every run otherwise)."""
        return (self.eap,) * self.num_runs if self.eaps is None else tuple(self.run_sweep_values or ())

    @property
    def run_labels(self) -> dict[str, Any]:
        """What tells the runs apart, for every metrics row: `run_seed`, `run_eap` and, in a sweep of an agent leaf,
        `run_<leaf>` (e.g. `run_bonus_coef`); a number for one run, a list (one entry per run) for several."""
        values = self.run_sweep_values
        labels: dict[str, Any] = {"run_seed": list(self.run_seeds), "run_eap": list(self.run_eaps)}
        if values is not None and self.sweep_leaf != "eap":
            labels[f"run_{self.sweep_leaf}"] = list(values)
        return {k: v[0] if self.num_runs == 1 else v for k, v in labels.items()}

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
            rollout = algorithms.get(self.algo).unroll_length(self)  # the registry line's rollout length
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

    @property
    def total_updates(self) -> int:
        """Gradient updates per seed over the whole run (off-policy; none on-policy: its epochs are per rollout)."""
        if self.on_policy:
            return 0
        return self.updates_per_vector_step * self.num_chunks * self.steps_per_chunk

    @property
    def nse_pairs(self) -> int:
        """Entries of the entropy estimate's distance matrices: nse_samples^2 per start state."""
        return self.nse_states * self.nse_samples**2


TOP_FIELDS: dict[str, dataclasses.Field] = {
    f.name: f for f in dataclasses.fields(TrainConfig) if f.name not in SECTIONS
}


def as_dict(config: TrainConfig) -> dict[str, Any]:
    """Top-level values, and each section as a dict of its fields."""
    out = {name: getattr(config, name) for name in TOP_FIELDS}
    for name in SECTIONS:
        section = getattr(config, name)
        out[name] = {f: getattr(section, f) for f in section_fields(name)}
    return out


def field_of(key: str) -> dataclasses.Field:
    """The field of a top-level or dotted key (`mnse.theta_lr`); a one-line ConfigError for any other key."""
    section, dot, name = key.partition(".")
    if dot and section in SECTIONS:
        fields = section_fields(section)
        if name not in fields:
            raise ConfigError(f"unknown key {key}; keys of {section}: {', '.join(fields)}")
        return fields[name]
    if key in TOP_FIELDS:
        return TOP_FIELDS[key]
    first, dotted = list(TOP_FIELDS)[:6], [f"{s}.{f}" for s in SECTIONS for f in section_fields(s)]
    raise ConfigError(
        f"unknown key {key!r}{did_you_mean(key, list(TOP_FIELDS), dotted)}; allowed: {', '.join(first)} and "
        f"{len(TOP_FIELDS) - len(first)} more, or a section's dotted key (mnse.theta_lr): python -m mnse_jax.train "
        "--help lists them"
    )


def apply_overrides(values: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """`values` (as `as_dict` gives) with `overrides`: top-level keys, sections as dicts or dataclasses, dotted keys."""
    out = {k: dict(v) if k in SECTIONS else v for k, v in values.items()}
    for key, value in overrides.items():
        section, dot, name = key.partition(".")
        if key in SECTIONS and isinstance(value, SECTIONS[key]):
            out[key] = {f: getattr(value, f) for f in section_fields(key)}
        elif key in SECTIONS and isinstance(value, dict):
            for name in value:
                field_of(f"{key}.{name}")
            out[key] = {**out.get(key, {}), **value}
        elif key in SECTIONS:
            kind = SECTIONS[key].__name__
            raise ConfigError(f"{key}={value!r} is invalid; allowed: a dict of {key} keys or a {kind}")
        elif dot:
            field_of(key)  # one line for an unknown key
            out.setdefault(section, {})[name] = value
        else:
            field_of(key)
            out[key] = value
    return out


def build(values: dict[str, Any]) -> TrainConfig:
    """A validated TrainConfig from `as_dict`-shaped values (missing keys keep their defaults)."""
    sections = {k: SECTIONS[k](**v) for k, v in values.items() if k in SECTIONS}
    return TrainConfig(**{k: v for k, v in values.items() if k not in SECTIONS}, **sections)
