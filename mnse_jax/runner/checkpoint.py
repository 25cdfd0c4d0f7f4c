"""Atomic, bitwise-exact checkpoints of the whole training-state pytree (orbax-checkpoint).

Layout: `<directory>/<step>/` per checkpoint. Orbax writes a step into `<step>.orbax-checkpoint-tmp/` and
renames it to `<step>/` only after every array, the step metadata and `commit_success.txt` are on disk; on
POSIX a rename is atomic, so a crash mid-save leaves only a `*.orbax-checkpoint-tmp` directory, which
`latest_step` ignores, a new `Checkpointer` deletes, and which never blocks re-saving that step.

Supported leaves: jax / numpy arrays of any dtype (incl. bfloat16, bool), raw uint32 keys from
`jax.random.PRNGKey` and typed keys from `jax.random.key` (orbax stores their key data and re-wraps them with
the saved impl), Python scalars. Containers: dicts, lists, tuples, None, `flax.struct` dataclasses, optax
states, brax `State`.

`restore_newest` resumes from the newest checkpoint that restores: a damaged one (a truncated array file or
metadata, a half-deleted folder) is reported in one line and moved to `<directory>.damaged/<step>` (or `<step>.1`,
... if that step was damaged before: `mnse_jax.runner.damaged`), kept for inspection, out of the way of later saves, and
the next older one is tried.

Restore checks the target against the checkpoint's own metadata and raises ValueError on any missing / extra
leaf or shape / dtype difference, because orbax would silently cast dtypes (e.g. a float32 checkpoint restored
into a bfloat16 template), which would break bitwise resumption without an error.

`save(..., wait=False)` returns once arrays are copied to host memory (so the caller may donate / delete the
device buffers) and writes in a background thread; the next `save`, `wait_until_finished` or `close` joins it.
"""

from __future__ import annotations

import logging
import operator
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp
from orbax.checkpoint import checkpoint_managers
from orbax.checkpoint.checkpoint_manager import DEFAULT_ITEM_NAME

from mnse_jax.core.jsonable import to_jsonable
from mnse_jax.runner.damaged import aside_path, describe

__all__ = ["CheckpointMismatch", "Checkpointer"]


class CheckpointMismatch(ValueError):
    """A readable checkpoint whose leaves differ from the target structure (another configuration's state)."""


def _leaf_signature(leaf: Any) -> tuple[tuple[int, ...], np.dtype] | None:
    """(shape, stored dtype) of an array-like leaf; typed PRNG keys are stored as their uint32 key data."""
    if not hasattr(leaf, "shape") or not hasattr(leaf, "dtype"):
        return None
    dtype = leaf.dtype
    if jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key):
        data = jax.eval_shape(jax.random.key_data, jax.ShapeDtypeStruct(leaf.shape, dtype))
        return tuple(data.shape), np.dtype(data.dtype)
    return tuple(leaf.shape), np.dtype(dtype)


def _abstract(tree: Any) -> Any:
    """Concrete jax arrays -> ShapeDtypeStruct (keeping their sharding); every other leaf unchanged."""

    def one(x: Any) -> Any:
        if isinstance(x, jax.Array):
            return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding)
        return x  # numpy leaves stay concrete so orbax restores them as numpy arrays

    return jax.tree.map(one, tree)


def _is_empty(x: Any) -> bool:
    return hasattr(x, "shape") and hasattr(x, "dtype") and 0 in tuple(x.shape)


def _drop_empty(tree: Any) -> Any:
    """Zero-size arrays (e.g. MJX's `act` for models without actuator state) -> None: orbax refuses them."""
    return jax.tree.map(lambda x: None if _is_empty(x) else x, tree)


def _refill_empty(template: Any, restored: Any) -> Any:
    """Put the zero-size leaves of `template` back where `_drop_empty` left None: where the template says, else on
    the default device."""
    device = jax.devices()[0]

    def one(t: Any, r: Any) -> Any:
        return jax.device_put(np.zeros(t.shape, t.dtype), getattr(t, "sharding", None) or device) if _is_empty(t) else r

    return jax.tree.map(one, template, restored)


class Checkpointer:
    """Keeps the `max_to_keep` newest checkpoints of one training-state pytree under `directory`."""

    def __init__(self, directory: str | Path, *, max_to_keep: int = 2) -> None:
        if not isinstance(max_to_keep, int) or isinstance(max_to_keep, bool) or max_to_keep < 1:
            raise ValueError(f"max_to_keep must be an int >= 1, got {max_to_keep!r}")
        self.directory = Path(directory).absolute()
        if self.directory.exists() and not self.directory.is_dir():
            raise ValueError(f"checkpoint directory {self.directory} exists and is not a directory")
        options = ocp.CheckpointManagerOptions(
            preservation_policy=checkpoint_managers.LatestN(max_to_keep),
            cleanup_tmp_directories=True,  # remove partial saves left by a crash
            enable_async_checkpointing=True,
            create=True,
        )
        # Registering the handler up front lets a fresh manager read item metadata before any save / restore.
        self.max_to_keep = max_to_keep
        self._options = options
        self._mgr = self._open()

    def _open(self) -> ocp.CheckpointManager:
        """A manager of `directory`; the handler registered up front lets it read item metadata before any save."""
        registry = ocp.handlers.DefaultCheckpointHandlerRegistry()
        handler = ocp.StandardCheckpointHandler()
        registry.add(DEFAULT_ITEM_NAME, ocp.args.StandardSave, handler)
        registry.add(DEFAULT_ITEM_NAME, ocp.args.StandardRestore, handler)
        return ocp.CheckpointManager(self.directory, options=self._options, handler_registry=registry)

    # ------------------------------------------------------------------------------------------- queries
    def all_steps(self) -> list[int]:
        """Committed steps, ascending (excludes a save still in flight)."""
        return sorted(s for s in self._mgr.all_steps() if (self.directory / str(s)).is_dir())

    def latest_step(self) -> int | None:
        """Newest committed step, or None if there is none."""
        steps = self.all_steps()
        return steps[-1] if steps else None

    def _resolve_step(self, step: int | None) -> int:
        """Validate `step` (None -> latest) against the committed steps."""
        self.wait_until_finished()
        steps = self.all_steps()
        if step is None:
            if not steps:
                raise ValueError(f"no checkpoint in {self.directory}; nothing to restore")
            return steps[-1]
        try:
            step = operator.index(step)
        except TypeError as e:
            raise ValueError(f"step must be an int or None, got {step!r}") from e
        if step not in steps:
            raise ValueError(f"step {step} not in {self.directory}; available steps: {steps}")
        return step

    # ------------------------------------------------------------------------------------------- save
    def save(self, step: int, state: Any, *, metadata: dict[str, Any] | None = None, wait: bool = True) -> None:
        """Write `state` as checkpoint `step` (must exceed every existing step) with optional `metadata`.

        metadata: small JSON-able dict (config, env_steps, wall time...); numpy / jax scalars are converted
        and NaN / inf become None as in `mnse_jax.runner.metrics.to_jsonable`. With `wait=False` the write finishes
        in the background (see module docstring).
        """
        try:
            step = operator.index(step)
        except TypeError as e:
            raise ValueError(f"step must be an int, got {step!r}") from e
        if step < 0:
            raise ValueError(f"step must be >= 0, got {step}")
        if metadata is not None and not isinstance(metadata, dict):
            raise ValueError(f"metadata must be a dict or None, got {type(metadata).__name__}")
        custom = to_jsonable(metadata or {})
        self.wait_until_finished()  # surfaces an error of a previous async save here, not silently
        latest = self.latest_step()
        if latest is not None and step <= latest:
            raise ValueError(f"step {step} must be greater than the latest saved step {latest}")
        self._mgr.save(step, args=ocp.args.StandardSave(_drop_empty(state)), custom_metadata=custom, force=True)
        if wait:
            self.wait_until_finished()

    def wait_until_finished(self) -> None:
        """Block until an in-flight asynchronous save is committed (re-raises its error, if any)."""
        self._mgr.wait_until_finished()

    # ------------------------------------------------------------------------------------------- restore
    def restore(self, step: int | None, abstract_state: Any) -> Any:
        """Checkpoint `step` (None: latest) restored into the structure of `abstract_state`.

        abstract_state: pytree of `jax.ShapeDtypeStruct` (e.g. `jax.eval_shape(init_fn, key)`) or a concrete
        template state; its structure, shapes and dtypes must match the checkpoint exactly (else ValueError).
        Returns jax arrays bitwise equal to the saved ones (Python scalar leaves come back as Python scalars).
        """
        step = self._resolve_step(step)
        target = _drop_empty(_abstract(abstract_state))
        self._check_compatible(step, target)
        # Leaves without a target sharding go where they were saved if that device exists, else to the default
        # device (e.g. a GPU checkpoint opened on a CPU-only machine).
        fallback = jax.sharding.SingleDeviceSharding(jax.devices()[0])
        restored = self._mgr.restore(step, args=ocp.args.StandardRestore(target, fallback_sharding=fallback))
        return _refill_empty(abstract_state, restored)

    def restore_newest(self, abstract_state: Any, *, report: Callable[[str], None] = print) -> tuple[int, Any]:
        """(step, state) of the newest checkpoint that restores into `abstract_state`, newest first.

        A checkpoint that fails to read is reported through `report` (one line) and moved aside. Raises
        CheckpointMismatch if a readable checkpoint does not fit `abstract_state` (another configuration: nothing is
        moved), ValueError if no checkpoint restores.
        """
        self.wait_until_finished()
        absl = logging.getLogger("absl")
        level = absl.level
        absl.setLevel(logging.ERROR)  # orbax's warnings about a damaged step: the one line below says it
        try:
            for step in reversed(self.all_steps()):
                try:
                    return step, self.restore(step, abstract_state)
                except CheckpointMismatch as err:
                    if self._readable(step):
                        raise
                    cause: Exception = err
                except Exception as err:
                    cause = err
                aside = aside_path(self.directory, step)
                aside.parent.mkdir(parents=True, exist_ok=True)
                (self.directory / str(step)).rename(aside)
                self._mgr.close()  # a fresh manager: a reloaded one misreads the older steps' item metadata
                self._mgr = self._open()
                why = describe(cause)
                report(f"warning: checkpoint {step} in {self.directory} does not restore ({why}); moved to {aside}")
        finally:
            absl.setLevel(level)
        raise ValueError(f"no checkpoint in {self.directory} restores")

    def _readable(self, step: int) -> bool:
        """Whether checkpoint `step`'s own array metadata reads as a complete tree (not a damaged _METADATA)."""
        try:
            return bool(ocp.tree.to_flat_dict(self._mgr.item_metadata(step).tree))
        except Exception:
            return False

    def _check_compatible(self, step: int, target: Any) -> None:
        """Raise ValueError listing leaves whose presence, shape or dtype differ from checkpoint `step`."""
        saved = ocp.tree.to_flat_dict(self._mgr.item_metadata(step).tree)
        wanted = ocp.tree.to_flat_dict(target)
        problems: list[str] = []
        for key in sorted(set(saved) | set(wanted)):
            name = "/".join(key)
            if key not in wanted:
                problems.append(f"{name}: in checkpoint but not in abstract_state")
                continue
            if key not in saved:
                problems.append(f"{name}: in abstract_state but not in checkpoint")
                continue
            w, s = _leaf_signature(wanted[key]), _leaf_signature(saved[key])
            if w is not None and s is not None and w != s:
                problems.append(f"{name}: checkpoint has shape {s[0]} {s[1]}, abstract_state {w[0]} {w[1]}")
        if problems:
            more = f" (+{len(problems) - 8} more)" if len(problems) > 8 else ""
            raise CheckpointMismatch(
                f"abstract_state does not match checkpoint {step} in {self.directory}: "
                + "; ".join(problems[:8])
                + more
            )

    def metadata(self, step: int | None = None) -> dict[str, Any]:
        """The `metadata` dict saved with checkpoint `step` (None: latest)."""
        step = self._resolve_step(step)
        return dict(self._mgr.metadata(step).custom_metadata or {})

    def newest_metadata(self) -> dict[str, Any]:
        """The `metadata` dict of the newest checkpoint whose metadata reads ({} if none does).

        A damaged checkpoint is skipped here; `restore_newest` reports it and moves it aside.
        """
        for step in reversed(self.all_steps()):
            try:
                return self.metadata(step)
            except Exception:  # orbax raises anything from JSON to tensorstore errors for a damaged step
                continue
        return {}

    # ------------------------------------------------------------------------------------------- lifecycle
    def close(self) -> None:
        """Finish any in-flight save and release orbax resources (idempotent)."""
        self._mgr.close()

    def __enter__(self) -> Checkpointer:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
