"""Typed, frozen training configuration, its validation and the derived schedule (presets: `presets.py`).

Every field carries its help text in `metadata["help"]`, which is what `python -m mnse_jax.train --help` prints.
Fields left `None` are derived (see the properties); nothing is mutated after construction.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from mnse_jax.algorithms import ALGO_NAMES as ALGOS
from mnse_jax.presets import PRESETS

BACKENDS = ("mjx", "generalized", "positional", "spring")
ACTIVATIONS = ("relu", "tanh", "silu", "elu")


class ConfigError(ValueError):
    """A configuration value outside what is allowed; the message is one line naming the value."""


def _f(default: Any, help: str, **kw: Any) -> Any:
    return field(default=default, metadata={"help": help, **kw})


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
    ctrl_cost_on: str = _f("y", "control cost charged on y (actuator output, the env's own) or u (policy action)")
    # --- run
    algo: str = _f("mnse", "algorithm: mnse (default), sac, td3, noveld, minred, ppo")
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
    # --- SAC
    batch_size: int = _f(256, "minibatch size of every gradient update")
    buffer_size: int = _f(1_000_000, "replay capacity per seed (capped at total_steps)")
    learning_starts: int = _f(10_000, "environment steps of uniform random actions before updates begin")
    updates_per_step: float = _f(0.25, "gradient updates per environment step (x num_envs per vector step)")
    update_unroll: int = _f(1, "updates per iteration of the compiled update loop (lax.scan unroll; same results)")
    gamma: float = _f(0.99, "discount factor")
    tau: float = _f(0.005, "Polyak coefficient of the target critics")
    actor_lr: float = _f(3e-4, "actor learning rate (Adam)")
    critic_lr: float = _f(3e-4, "critic learning rate (Adam)")
    alpha_lr: float = _f(3e-4, "temperature learning rate (Adam)")
    init_alpha: float = _f(1.0, "initial temperature")
    target_entropy: float | None = _f(None, "target entropy of the temperature loss; null = -|A|")
    hidden: tuple[int, ...] = _f((256, 256), "hidden layer widths of actor and critics")
    activation: str = _f("relu", "hidden activation: relu, tanh, silu, elu")
    normalize_obs: bool = _f(True, "normalize observations with running mean and variance")
    reward_scale: float = _f(1.0, "multiplier on rewards in the critic target")
    # --- MNSE (algo=mnse)
    mapping_bins: int = _f(20, "N: linear pieces of the action map f_theta per action dimension")
    inverse_bins: int = _f(20, "M: bins of the inverse-dynamics multinomial per action dimension")
    theta_lr: float = _f(3e-4, "learning rate of the action-map parameters theta (Adam)")
    inverse_lr: float = _f(3e-4, "learning rate of the inverse dynamics model (Adam)")
    inverse_hidden: tuple[int, ...] = _f((256, 256), "hidden layer widths of the inverse dynamics model")
    theta_estimator: str = _f(
        "model", "theta gradient: model (pathwise through a learned forward model), paper (Eq. 13) or score"
    )
    mnse_slope_floor: float = _f(0.1, "k_min of the action map's slopes (mean slope 1), in [0, 1); 0 = paper's map")
    theta_baseline: str = _f("none", "variance reduction of the theta gradient: none or mean (batch baseline)")
    gap_reward: bool = _f(False, "Eq. 9 reading: add alpha * log p_inv(e|s,s') to the reward")
    # --- TD3 / NovelD / MinRed (algo=td3, noveld, minred; docs/baselines.md)
    exploration_noise: float = _f(0.1, "TD3: std of the Gaussian noise added to the actor's action")
    target_noise: float = _f(0.2, "TD3: std of the target-policy smoothing noise")
    target_noise_clip: float = _f(0.5, "TD3: the smoothing noise is clipped to [-clip, clip]")
    policy_delay: int = _f(2, "TD3: critic updates per actor and target update")
    bonus_coef: float = _f(0.05, "NovelD/MinRed: intrinsic reward coefficient (paper's search: 5e-3 to 5e-1)")
    bonus_coefs: tuple[float, ...] | None = _f(
        None,
        "NovelD/MinRed sweep: one run per (coefficient, seed) pair, all vmapped in one program, coefficient-major "
        "(run i: bonus_coefs[i // seeds], seed + i % seeds); null = bonus_coef for every seed",
    )
    bonus_lr: float = _f(3e-4, "NovelD predictor / MinRed action model learning rate (Adam)")
    bonus_hidden: tuple[int, ...] = _f((256, 256), "hidden widths: NovelD networks, MinRed action model")
    novelty_alpha: float = _f(0.5, "NovelD: alpha of the bonus max(n(s') - alpha n(s), 0)")
    novelty_embed: int = _f(64, "NovelD: output width of the random target and the predictor")
    novelty_normalize: bool = _f(True, "NovelD: divide the bonus by a running mean of the novelty n(s')")
    minred_importance: bool = _f(False, "MinRed: weight the action model fit by pi/mu, clipped to [1e-4, 10]")
    # --- diagnostics
    nse_states: int = _f(8, "start states of the next-state entropy estimate (fixed for the whole run)")
    nse_samples: int = _f(256, "policy samples per start state for the kNN next-state entropy estimate")
    # --- PPO (algo=ppo; docs/ppo.md). PPO also uses gamma, hidden, activation, normalize_obs and reward_scale.
    ppo_unroll_length: int = _f(32, "PPO: rollout steps per environment between updates (SB3 n_steps)")
    ppo_minibatches: int = _f(8, "PPO: minibatches per epoch; num_envs * ppo_unroll_length must divide evenly")
    ppo_epochs: int = _f(4, "PPO: passes over each rollout (SB3 n_epochs)")
    ppo_lr: float = _f(3e-4, "PPO: learning rate of the policy and value networks (one Adam)")
    ppo_clip: float = _f(0.2, "PPO: clip range epsilon of the probability ratio")
    ppo_value_clip: float | None = _f(None, "PPO: clip of the value change per update (PPO2); null = unclipped")
    ppo_gae_lambda: float = _f(0.95, "PPO: lambda of the generalized advantage estimate")
    ppo_entropy_coef: float = _f(0.0, "PPO: coefficient of the entropy bonus")
    ppo_value_coef: float = _f(0.5, "PPO: coefficient of the value loss")
    ppo_max_grad_norm: float = _f(0.5, "PPO: global gradient-norm clip")
    ppo_log_std_init: float = _f(0.0, "PPO: initial log standard deviation of the Gaussian policy")
    ppo_normalize_reward: bool = _f(True, "PPO: divide rewards by the running std of the discounted return")
    ppo_normalize_advantage: bool = _f(True, "PPO: standardize advantages within each minibatch")

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def from_preset(cls, name: str = "fast", **overrides: Any) -> TrainConfig:
        """The preset's values, then `overrides` on top."""
        if name not in PRESETS:
            raise ConfigError(f"preset={name!r} is not allowed; allowed: {', '.join(PRESETS)}")
        return cls(**{**PRESETS[name], "preset": name, **overrides})

    def replace(self, **changes: Any) -> TrainConfig:
        return dataclasses.replace(self, **changes)

    # --- runs trained together
    @property
    def num_runs(self) -> int:
        """Runs vmapped in one program: `seeds`, times the number of `bonus_coefs` in a sweep."""
        return self.seeds * (len(self.bonus_coefs) if self.bonus_coefs else 1)

    @property
    def run_seeds(self) -> tuple[int, ...]:
        """The seed of each run (coefficient-major in a sweep: the seeds repeat per coefficient)."""
        return tuple(self.seed + i % self.seeds for i in range(self.num_runs))

    @property
    def run_bonus_coefs(self) -> tuple[float, ...] | None:
        """The bonus coefficient of each run of a sweep; None outside a sweep."""
        if not self.bonus_coefs:
            return None
        return tuple(float(c) for c in self.bonus_coefs for _ in range(self.seeds))

    # --- derived schedule (per seed)
    def target_entropy_for(self, act_size: int) -> float:
        return float(-act_size) if self.target_entropy is None else float(self.target_entropy)

    @property
    def updates_per_vector_step(self) -> int:
        return round(self.num_envs * self.updates_per_step)

    @property
    def steps_per_chunk(self) -> int:
        """Vector steps in one compiled training chunk (whole PPO rollouts for algo=ppo)."""
        if self.algo == "ppo":
            rollout = self.ppo_unroll_length
            return rollout * max(1, math.ceil(self.log_every / (self.num_envs * rollout)))
        return max(1, math.ceil(self.log_every / self.num_envs))

    @property
    def prefill_steps(self) -> int:
        """Vector steps of random actions before learning starts (none for on-policy PPO)."""
        if self.algo == "ppo":
            return 0
        return math.ceil(self.learning_starts / self.num_envs)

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


def _allowed(name: str, value: Any, options: tuple[str, ...]) -> None:
    if value not in options:
        raise ConfigError(f"{name}={value!r} is not allowed; allowed: {', '.join(options)}")


def _positive(name: str, value: float, *, zero_ok: bool = False) -> None:
    if value < 0 or (value == 0 and not zero_ok):
        bound = ">= 0" if zero_ok else "> 0"
        raise ConfigError(f"{name}={value!r} is out of range; allowed: {bound}")


def validate(c: TrainConfig) -> None:
    """Raise ConfigError (one line) for the first value outside what is allowed."""
    from mnse_jax.envs import ACTUATORS, ENV_NAMES  # late import: envs imports brax

    _allowed("env", c.env, ENV_NAMES)
    _allowed("actuator", c.actuator, ("default", *ACTUATORS))
    _allowed("algo", c.algo, ALGOS)
    _allowed("backend", c.backend, BACKENDS)
    _allowed("activation", c.activation, ACTIVATIONS)
    _allowed("theta_estimator", c.theta_estimator, ("model", "paper", "score"))
    _allowed("ctrl_cost_on", c.ctrl_cost_on, ("y", "u"))
    if not 0.0 <= c.mnse_slope_floor < 1.0:
        raise ConfigError(f"mnse_slope_floor={c.mnse_slope_floor!r} is out of range; allowed: 0 <= value < 1")
    _allowed("theta_baseline", c.theta_baseline, ("none", "mean"))
    if c.preset not in PRESETS:
        _allowed("preset", c.preset, tuple(PRESETS))
    if not 0.0 < c.eap <= 1.0:
        raise ConfigError(f"eap={c.eap!r} is out of range; allowed: 0 < eap <= 1")
    for name in (
        "episode_length",
        "seeds",
        "num_envs",
        "total_steps",
        "log_every",
        "eval_every",
        "eval_episodes",
        "checkpoint_every",
        "batch_size",
        "buffer_size",
        "update_unroll",
    ):
        _positive(name, getattr(c, name))
    for name in ("learning_starts", "seed"):
        _positive(name, getattr(c, name), zero_ok=True)
    if c.total_steps > 2**31 - 2**20:  # env_steps and updates are int32 counters of the compiled program
        raise ConfigError(f"total_steps={c.total_steps} is out of range; allowed: <= {2**31 - 2**20} per seed")
    if c.compile_cache is not None and not c.compile_cache.strip():
        raise ConfigError(f"compile_cache={c.compile_cache!r} is invalid; allowed: a directory path or null")
    for name in ("solver_iterations", "ls_iterations"):
        if getattr(c, name) is not None:
            _positive(name, getattr(c, name))
    for name in (
        "actor_lr",
        "critic_lr",
        "alpha_lr",
        "init_alpha",
        "updates_per_step",
        "reward_scale",
        "theta_lr",
        "inverse_lr",
    ):
        _positive(name, getattr(c, name))
    if not 0.0 <= c.gamma <= 1.0:
        raise ConfigError(f"gamma={c.gamma!r} is out of range; allowed: 0 <= gamma <= 1")
    if not 0.0 < c.tau <= 1.0:
        raise ConfigError(f"tau={c.tau!r} is out of range; allowed: 0 < tau <= 1")
    for name in ("hidden", "inverse_hidden", "bonus_hidden"):
        widths = getattr(c, name)
        if not widths or any(int(h) <= 0 for h in widths):
            raise ConfigError(f"{name}={list(widths)!r} is invalid; allowed: a non-empty list of positive widths")
    # --- TD3 / NovelD / MinRed
    for name in ("exploration_noise", "target_noise", "target_noise_clip", "bonus_coef", "novelty_alpha"):
        _positive(name, getattr(c, name), zero_ok=True)
    if c.bonus_coefs is not None:
        if c.algo not in ("noveld", "minred"):
            raise ConfigError(f"bonus_coefs is set with algo={c.algo!r}; allowed: only with noveld or minred")
        if not c.bonus_coefs or any(float(v) < 0 for v in c.bonus_coefs):
            raise ConfigError(
                f"bonus_coefs={list(c.bonus_coefs)!r} is invalid; allowed: a non-empty list of numbers >= 0"
            )
    for name in ("policy_delay", "novelty_embed", "bonus_lr"):
        _positive(name, getattr(c, name))
    if c.preset in ("paper", "td3_paper") and (c.preset == "td3_paper") != (c.algo == "td3"):
        raise ConfigError(
            f"preset={c.preset!r} does not fit algo={c.algo!r}; allowed: td3_paper only with td3, paper not with td3"
        )
    if c.nse_samples < 4:
        raise ConfigError(f"nse_samples={c.nse_samples!r} is out of range; allowed: >= 4 (kNN with k=3)")
    # --- PPO
    for name in ("ppo_unroll_length", "ppo_minibatches", "ppo_epochs", "ppo_lr", "ppo_clip", "ppo_max_grad_norm"):
        _positive(name, getattr(c, name))
    for name in ("ppo_entropy_coef", "ppo_value_coef"):
        _positive(name, getattr(c, name), zero_ok=True)
    if c.ppo_value_clip is not None:
        _positive("ppo_value_clip", c.ppo_value_clip)
    if not 0.0 <= c.ppo_gae_lambda <= 1.0:
        raise ConfigError(f"ppo_gae_lambda={c.ppo_gae_lambda!r} is out of range; allowed: 0 <= ppo_gae_lambda <= 1")
    if c.preset.startswith("ppo_") and c.algo != "ppo":
        raise ConfigError(f"preset={c.preset!r} does not fit algo={c.algo!r}; allowed: the ppo_* presets only with ppo")
    rollout = c.num_envs * c.ppo_unroll_length
    if c.algo == "ppo" and rollout % c.ppo_minibatches:
        raise ConfigError(
            f"ppo_minibatches={c.ppo_minibatches!r} does not divide num_envs * ppo_unroll_length = {rollout}; "
            "allowed: a divisor"
        )
    ups = c.num_envs * c.updates_per_step
    if c.algo != "ppo" and (abs(ups - round(ups)) > 1e-9 or round(ups) < 1):
        raise ConfigError(
            f"updates_per_step={c.updates_per_step!r} with num_envs={c.num_envs} gives {ups:g} updates per "
            "vector step; allowed: num_envs * updates_per_step a positive integer"
        )
    if c.algo != "ppo" and c.learning_starts >= c.total_steps:
        raise ConfigError(
            f"learning_starts={c.learning_starts} leaves no training within total_steps={c.total_steps}; "
            "allowed: learning_starts < total_steps"
        )
