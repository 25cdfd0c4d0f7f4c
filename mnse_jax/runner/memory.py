"""A rough memory estimate of a run, checked before anything compiles (`check_fits`).

The bulk of a run's memory is its replay buffers (one per run: `buffer_capacity` packed float32 rows of an
observation, the next observation, the action, the extras, reward and discount), or an on-policy algorithm's rollouts
(`num_envs` times the rollout length of its registry line), plus the environment states. The estimate is a lower
bound (no networks, optimizer states, XLA temporaries), so it refuses only a run that cannot fit: one that needs more
than the machine's memory (the devices' memory on a GPU / TPU, the host's RAM on the CPU), instead of being killed by
the system after minutes of start-up without a word.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import jax

from mnse_jax.agents import registry as algorithms
from mnse_jax.config import ConfigError, TrainConfig

if TYPE_CHECKING:
    from mnse_jax.training.base import Trainer

FLOAT = 4  # bytes of a float32
ENV_STATE_FLOATS = 16  # per observation entry: a crude allowance for an environment's physics state


def estimate_bytes(config: TrainConfig, obs: int, act: int) -> int:
    """Bytes of the runs' buffers (or rollouts) and environment states, `obs` / `act` the env's sizes."""
    if config.on_policy:
        per_run = config.num_envs * algorithms.get(config.algo).unroll_length(config) * (obs + act + 6)
    else:
        per_run = config.buffer_capacity * (2 * obs + 2 * act + 2)  # the extras: about one action (MNSE's e)
    per_run += config.num_envs * obs * ENV_STATE_FLOATS
    return config.num_runs * per_run * FLOAT


def machine_bytes() -> tuple[int, str] | None:
    """(bytes, what) of the memory the run's arrays live in; None where it is unknown."""
    if jax.default_backend() == "cpu":
        try:
            return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"), "RAM"
        except (ValueError, OSError):
            return None
    try:
        limits = [(d.memory_stats() or {}).get("bytes_limit") for d in jax.local_devices()]
    except Exception:  # a backend without memory statistics
        return None
    if not limits or None in limits:
        return None
    return sum(limits) * jax.process_count(), f"{jax.default_backend().upper()} memory"


def check_fits(config: TrainConfig, trainer: Trainer) -> None:
    """ConfigError (one line, exit 2) if the estimate exceeds the machine's memory."""
    try:
        obs, act = int(trainer.env.observation_size), int(trainer.env.action_size)
    except (AttributeError, TypeError):  # an env without the sizes (a test double): nothing to estimate
        return
    have = machine_bytes()
    need = estimate_bytes(config, obs, act)
    if have is None or need <= have[0]:
        return
    gib = 2**30
    what = "rollouts" if config.on_policy else f"replay buffers of {config.buffer_capacity} steps"
    raise ConfigError(
        f"the run needs at least {need / gib:.1f} GiB ({config.num_runs} run(s) x {what} and {config.num_envs} "
        f"envs), more than this machine's {have[0] / gib:.1f} GiB of {have[1]}; allowed: fewer seeds, a smaller "
        "buffer_size or num_envs, or more devices"
    )
