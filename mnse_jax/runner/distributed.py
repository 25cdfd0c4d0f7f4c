"""Several processes (hosts) training one program: `jax.distributed` set up from the environment, process 0 writes.

`distributed=auto` calls `jax.distributed.initialize` when the environment describes a cluster: the coordinator
from `JAX_COORDINATOR_ADDRESS` with `JAX_NUM_PROCESSES` and `JAX_PROCESS_ID`, or what JAX detects itself (SLURM
with more than one task, Open MPI's `mpirun`, Kubernetes jobs, Cloud TPU); without one the run stays a single
process. `distributed=off` (the default) never initializes. It must happen before anything runs on a device, so
`runner.loop.run` calls `initialize` first thing.

Every process runs the same host loop on the same (gathered) metrics, so every process takes the same decisions;
only process 0 writes the run directory's files (config, metrics, layout, figure, lock), and orbax writes the
checkpoints of all processes together (each its own shards). See docs/sharding.md.
"""

from __future__ import annotations

import math
import os
from typing import Any

import jax
import numpy as np

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.runner import watchdog
from mnse_jax.runner.failures import EXIT_BAD_INPUT

MODES = ("auto", "off")
# Environment variables that say "this process is one of several" (besides JAX_COORDINATOR_ADDRESS).
_TASKS = (("SLURM_JOB_ID", "SLURM_NTASKS"), ("OMPI_COMM_WORLD_SIZE", "OMPI_COMM_WORLD_SIZE"))


def cluster_in_environment(environ: dict[str, str] | None = None) -> bool:
    """Whether the environment describes several processes: a JAX coordinator, SLURM or Open MPI with > 1 task."""
    env = os.environ if environ is None else environ
    if env.get("JAX_COORDINATOR_ADDRESS"):
        return True
    return any(marker in env and env.get(count, "1").isdigit() and int(env[count]) > 1 for marker, count in _TASKS)


def _int_env(name: str) -> int | None:
    value = os.environ.get(name)
    if value is None:
        return None
    if not value.strip().isdigit():
        raise ConfigError(f"distributed=auto: {name}={value!r} is invalid; allowed: a non-negative integer")
    return int(value)


def initialize(config: TrainConfig) -> bool:
    """Join the cluster the environment describes (`distributed=auto`); True if this is a multi-process run.

    Raises ConfigError (one line) if JAX cannot initialize (missing values, devices already in use, ...). If the
    cluster does not form within `config.connect_timeout_s` (a coordinator that does not answer, a process that never
    starts), the process ends with one line and exit status 2 (from the watchdog thread: JAX's wait cannot be
    interrupted).
    """
    if config.distributed == "off":
        return jax.process_count() > 1 if jax.distributed.is_initialized() else False
    if jax.distributed.is_initialized():  # e.g. a second run in one process, or the caller did it
        return jax.process_count() > 1
    if not cluster_in_environment():
        return False
    address, processes, process = (
        os.environ.get("JAX_COORDINATOR_ADDRESS"),
        _int_env("JAX_NUM_PROCESSES"),
        _int_env("JAX_PROCESS_ID"),
    )
    seconds = config.connect_timeout_s
    try:
        # JAX's own timeout ends the process with a fatal-error stack dump: the watchdog's one line comes first.
        with watchdog.shared().deadline(
            seconds, lambda: _no_cluster_line(address, processes, process, seconds), EXIT_BAD_INPUT
        ):
            jax.distributed.initialize(
                coordinator_address=address,
                num_processes=processes,
                process_id=process,
                initialization_timeout=math.ceil(seconds) + 60,
            )
    except (RuntimeError, ValueError, TypeError, IndexError, KeyError, OSError) as err:  # IndexError: 'nohost'
        first = (str(err).strip().splitlines() or [type(err).__name__])[0][:300] or type(err).__name__
        raise ConfigError(
            f"distributed=auto: jax.distributed.initialize failed ({first}); allowed: set JAX_COORDINATOR_ADDRESS "
            "(host:port of process 0), JAX_NUM_PROCESSES and JAX_PROCESS_ID, or launch under SLURM (srun)"
        ) from err
    return jax.process_count() > 1


def _no_cluster_line(address: str | None, processes: int | None, process: int | None, seconds: float) -> str:
    where = f"coordinator {address or '(detected by JAX)'}, process {process if process is not None else '?'}"
    where += f" of {processes if processes is not None else '?'}"
    return (
        f"error: distributed=auto: the cluster did not form within connect_timeout_s={seconds:g} ({where}); "
        "allowed: start every process with the same JAX_COORDINATOR_ADDRESS (host:port that process 0 can bind and "
        "the others reach), or a larger connect_timeout_s"
    )


def is_primary() -> bool:
    """Whether this process writes the run directory's files (process 0; always in a single-process run)."""
    return jax.process_index() == 0


def gather(tree: Any) -> Any:
    """Every leaf of a run-sharded pytree as one numpy array of all runs, on every process."""
    if jax.process_count() == 1:
        return jax.tree.map(np.asarray, tree)
    from jax.experimental import multihost_utils

    return multihost_utils.process_allgather(tree, tiled=True)


def any_process(flag: bool) -> bool:
    """True on every process if `flag` is true on any (e.g. a Ctrl-C that reached one host only)."""
    if jax.process_count() == 1:
        return flag
    from jax.experimental import multihost_utils

    return bool(np.any(multihost_utils.process_allgather(np.asarray([flag]))))


def barrier(name: str) -> None:
    """Wait until every process gets here (no-op in a single-process run)."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)
