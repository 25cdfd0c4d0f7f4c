"""The runs of a program laid out over a one-dimensional device mesh (`devices`, docs/sharding.md).

The leading run axis of every state leaf (seeds, times the values of a sweep) is sharded over the mesh axis
`"runs"`. Each device runs the vmapped per-run functions of `programs.compile_trainer` on its own runs
(`jax.shard_map` of the vmapped function, jitted): the program of one device is the one-device program of that many
runs, so a sharded run computes bit for bit what its devices' groups of runs compute vmapped on one device, and no
run talks to another (no collective: `tests/test_sharding.py` checks). `init` is jitted with the sharded output
(`out_shardings`), so no device ever holds every run's replay buffer.

Padding: a run count that does not divide the device count is padded up to the next multiple with copies of the
last run (same key, same sweep value: the copies compute exactly what the last run does). Padding runs are dropped
from the metrics (rows hold the real runs only) and from `RunResult.state`; checkpoints hold the padded state as
laid out, and their metadata records the layout, so a resume must use the same layout (`check_resume`).

One device in one process (`devices=1`, or a machine with one device) is the unsharded program exactly:
`compile_trainer` and `commit` to device 0, nothing sharded.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.runner import distributed
from mnse_jax.training.base import Trainer
from mnse_jax.training.programs import Compiled, _init_runs, commit, committed_spec, compile_trainer, seed_keys

AXIS = "runs"
LAYOUT_FILE = "layout.json"  # a run directory's layout record (written by process 0)
_COMPARED = ("processes", "devices", "padded_runs")  # what a resume must repeat


def select_devices(config: TrainConfig) -> tuple[jax.Device, ...]:
    """The mesh's devices: the first `config.devices` local devices of every process (null: all), process-major."""
    local = len(jax.local_devices())
    wanted = local if config.devices is None else config.devices
    if wanted > local:
        raise ConfigError(
            f"devices={config.devices} is more than the {local} local {jax.default_backend()} device(s) of this "
            f"process; allowed: null (all) or 1..{local}"
        )
    chosen = []
    for process in range(jax.process_count()):
        mine = sorted((d for d in jax.devices() if d.process_index == process), key=lambda d: d.id)
        chosen.extend(mine[:wanted])
    return tuple(chosen)


@dataclass(frozen=True)
class Layout:
    """`runs` runs over `devices` (of `processes` processes), `padded_runs` of them with the padding."""

    devices: tuple[jax.Device, ...]
    runs: int
    processes: int = 1

    @classmethod
    def of(cls, config: TrainConfig) -> Layout:
        return cls(select_devices(config), config.num_runs, jax.process_count())

    @property
    def sharded(self) -> bool:
        return len(self.devices) > 1 or self.processes > 1

    @property
    def padded_runs(self) -> int:
        return math.ceil(self.runs / len(self.devices)) * len(self.devices)

    @property
    def mesh(self) -> Mesh:
        return Mesh(np.asarray(self.devices), (AXIS,))

    @property
    def sharding(self) -> NamedSharding:
        return NamedSharding(self.mesh, PartitionSpec(AXIS))

    def record(self) -> dict[str, Any]:
        """What `layout.json` and the checkpoint metadata hold."""
        return {
            "processes": self.processes,
            "devices": len(self.devices),
            "platform": self.devices[0].platform,
            "runs": self.runs,
            "padded_runs": self.padded_runs,
            "padding": self.padded_runs - self.runs,
            "runs_per_device": self.padded_runs // len(self.devices),
        }

    # --- programs and state
    def compile(self, trainer: Trainer) -> Compiled:
        """`compile_trainer`'s programs, jitted with the run axis sharded (unchanged for one device)."""
        if not self.sharded:
            return compile_trainer(trainer)
        init_runs, s = _init_runs(trainer), self.sharding
        replicated = NamedSharding(self.mesh, PartitionSpec())
        local = lambda fn: jax.shard_map(
            jax.vmap(fn), mesh=self.mesh, in_specs=s.spec, out_specs=s.spec, check_vma=False
        )
        return Compiled(
            init=jax.jit(lambda keys: self.pad(init_runs(keys)), in_shardings=replicated, out_shardings=s),
            prefill=jax.jit(local(trainer.prefill), donate_argnums=0),
            chunk=jax.jit(local(trainer.train_chunk), donate_argnums=0),
            evaluate=jax.jit(local(trainer.evaluate)),
        )

    def pad(self, tree: Any) -> Any:
        """Every leaf with its last run repeated up to `padded_runs` (the padding runs; unchanged without)."""
        extra = self.padded_runs - self.runs
        if not extra:
            return tree
        return jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], extra, axis=0)]), tree)

    def keys(self, config: TrainConfig) -> Any:
        """The runs' keys as `init` takes them (host values when sharded: every process passes the same)."""
        return np.asarray(seed_keys(config)) if self.sharded else seed_keys(config)

    def commit(self, tree: Any) -> Any:
        """`programs.commit` for one device; a sharded state already is where its programs want it."""
        return tree if self.sharded else commit(tree)

    def spec(self, tree: Any) -> Any:
        """Abstract values of a state laid out like the host loop's (for `compile_ahead` and restoring)."""
        if not self.sharded:
            return committed_spec(tree)
        return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=self.sharding), tree)

    def abstract_state(self, trainer: Trainer, config: TrainConfig) -> Any:
        """The state's abstract values to restore a checkpoint into."""
        abstract = jax.eval_shape(lambda keys: self.pad(jax.vmap(trainer.init)(keys)), seed_keys(config))
        return self.spec(abstract) if self.sharded else abstract

    def host_metrics(self, metrics: Any) -> Any:
        """The metrics of the real runs (padding dropped), readable on every process."""
        if not self.sharded:
            return metrics
        return jax.tree.map(lambda x: x[: self.runs], distributed.gather(metrics))

    def real_runs(self, state: Any) -> Any:
        """`state` without the padding runs (kept as laid out when another process holds some of them)."""
        if not self.sharded or self.padded_runs == self.runs or self.processes > 1:
            return state
        return jax.tree.map(lambda x: x[: self.runs], state)

    # --- records
    def write(self, run_dir: Path) -> None:
        """`layout.json` in the run directory (process 0 only)."""
        if distributed.is_primary():
            (run_dir / LAYOUT_FILE).write_text(json.dumps(self.record(), indent=1) + "\n")

    def check_resume(self, saved: dict[str, Any] | None, resume_dir: Path) -> None:
        """Refuse (one line) to restore a checkpoint saved under another layout; None: a checkpoint before layouts."""
        before = saved or {"processes": 1, "devices": 1, "padded_runs": self.runs}
        now = self.record()
        if all(before.get(k) == now[k] for k in _COMPARED):
            return
        if all(before.get(k) == now[k] for k in ("processes", "devices")):  # same devices: another run count
            raise ConfigError(
                f"resume={str(resume_dir)!r}: its checkpoints hold {before.get('runs', before['padded_runs'])} "
                f"run(s), config.yaml gives {now['runs']} (seeds, times the values of a sweep); allowed: the saved "
                "seeds (and sweep), or a new run_dir"
            )
        show = lambda r: f"{r['processes']} process(es) x {r['devices'] // r['processes']} device(s)"
        raise ConfigError(
            f"resume={str(resume_dir)!r} was laid out over {show(before)} ({before['padded_runs']} runs with "
            f"padding); this launch has {show(now)} ({now['padded_runs']}); allowed: resume with the same "
            f"processes and devices={before['devices'] // before['processes']}"
        )
