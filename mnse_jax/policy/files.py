"""`load_policy(RUN_DIR)`, and the policy's leaves of a run directory: read from a checkpoint by partial restore, or
written as the export (`policy.msgpack`).

Reading never writes to the run directory (no orbax `CheckpointManager`, which would clean up a running training's
temporary folders): the committed steps are listed from the folder names and each is opened read-only.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.config.files import IGNORED, config_from_yaml, flat_record, run_record
from mnse_jax.policy.network import (
    _EXTRA,
    EXPORT_FILE,
    Leaves,
    Policy,
    _agent,
    _name,
    build_policy,
    export_bytes,
    pick_run,
    policy_leaf_names,
    read_export,
)

CHECKPOINTS = "checkpoints"


def checkpoint_steps(run_dir: Path) -> list[int]:
    """Committed checkpoint steps of a run directory, ascending (temporary folders of a save in flight excluded)."""
    folder = run_dir / CHECKPOINTS
    if not folder.is_dir():
        return []
    return sorted(int(p.name) for p in folder.iterdir() if p.name.isdigit() and (p / "default").is_dir())


def _nested(names: list[str], value: Any) -> dict[str, Any]:
    """{"a/b/c": ...} names -> {"a": {"b": {"c": value}}}."""
    tree: dict[str, Any] = {}
    for name in names:
        *head, last = name.split("/")
        node = tree
        for part in head:
            node = node.setdefault(part, {})
        node[last] = value
    return tree


@contextlib.contextmanager
def _quiet_absl() -> Iterator[None]:
    """absl's (orbax's) warnings off for the block; errors still show."""
    absl = logging.getLogger("absl")
    level = absl.level
    absl.setLevel(logging.ERROR)
    try:
        yield
    finally:
        absl.setLevel(level)


def read_step(run_dir: Path, step: int, names: list[str]) -> Leaves:
    """The leaves `names` of checkpoint `step`, as numpy arrays (the rest of the checkpoint stays on disk).

    Raises ConfigError if the checkpoint reads but lacks a leaf (another version's run), OSError / ValueError (or
    orbax's errors) if it does not read.
    """
    # orbax wants an absolute path: orbax-checkpoint 0.12's metadata of a relative one has no item_metadata
    path = (run_dir / CHECKPOINTS / str(step) / "default").absolute()
    checkpointer = ocp.PyTreeCheckpointer()
    with _quiet_absl():  # "Metadata file does not exist": the step's metadata sits one folder up, unread here
        item = checkpointer.metadata(path).item_metadata
    if item is None:
        raise ValueError(f"checkpoint {step} has no array metadata")
    saved = {"/".join(k) for k in ocp.tree.to_flat_dict(item.tree)}
    missing = [n for n in names if n not in saved]
    if missing:
        raise ConfigError(
            f"checkpoint {step} in {run_dir / CHECKPOINTS} has no {missing[0]} (+{len(missing) - 1} more): a run of "
            "another version or configuration"
        )
    args = ocp.args.PyTreeRestore(
        item=_nested(names, 0),
        restore_args=_nested(names, ocp.RestoreArgs(restore_type=np.ndarray)),
        partial_restore=True,
    )
    with _quiet_absl():
        restored = checkpointer.restore(path, args=args)
    return {"/".join(k): np.asarray(v) for k, v in ocp.tree.to_flat_dict(restored).items()}


def _first_line(err: Exception) -> str:
    """The first line of an error's message (at most 200 characters), or its type's name."""
    return (str(err).strip().splitlines() or [type(err).__name__])[0][:200]


def restore_policy_leaves(run_dir: Path, names: list[str], *, step: int | None = None) -> Leaves | None:
    """The leaves of checkpoint `step`, or of the newest that reads (None if none does).

    A checkpoint that does not read is reported in one line on stderr and skipped (left where it is).
    """
    steps = checkpoint_steps(run_dir)
    if step is not None:
        if step not in steps:
            raise ConfigError(f"step={step} is not a checkpoint of {run_dir}; allowed: {steps}")
        try:
            return read_step(run_dir, step, names)
        except ConfigError:
            raise
        except Exception as err:  # a damaged checkpoint: orbax's errors range from JSON to tensorstore
            raise ConfigError(
                f"step={step}: checkpoint {step} in {run_dir / CHECKPOINTS} does not read "
                f"({_first_line(err)}); allowed: another step of {steps}"
            ) from err
    for s in reversed(steps):
        try:
            return read_step(run_dir, s, names)
        except ConfigError:
            raise
        except Exception as err:  # orbax raises anything from JSON to tensorstore errors for a damaged step
            print(
                f"warning: checkpoint {s} in {run_dir / CHECKPOINTS} does not read ({_first_line(err)}); trying an "
                "older one",
                file=sys.stderr,
            )
    return None


def state_leaves(state: Any, names: list[str]) -> Leaves:
    """The leaves `names` of a train state (run axis first), copied to the host."""
    flat = {_name(p): leaf for p, leaf in jax.tree_util.tree_flatten_with_path(state)[0]}
    return {n: np.asarray(jax.device_get(flat[n])) for n in names}


def write_export(run_dir: Path, trainer: Any, state: Any) -> Path:
    """Write `run_dir/policy.msgpack` from a train state of every run (atomically: a temporary file renamed)."""
    obs_size = int(state.obs_stats.mean.shape[-1])
    act_size = int(trainer.env.action_size)
    names, _ = policy_leaf_names(trainer.agent, obs_size)
    data = export_bytes(
        (run_dir / "config.yaml").read_text(), obs_size, act_size, state_leaves(state, [*names, *_EXTRA])
    )
    target = run_dir / EXPORT_FILE
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, target)
    return target


def sizes(config: TrainConfig) -> tuple[int, int]:
    """(obs_size, act_size) of the config's env (traced, not run)."""
    from mnse_jax.envs import make, spec
    from mnse_jax.training.base import env_kwargs

    return spec(make(config.env, **env_kwargs(config, 1)))


# --------------------------------------------------------------------------------------------- policy-file checks
FILE_HINT = f"allowed: a {EXPORT_FILE} as a run wrote it"


def read_policy_file(path: Path) -> tuple[TrainConfig, int, int, Leaves]:
    """(config, obs_size, act_size, leaves) of a policy file, each field checked: a crafted or cut file, a missing
    field, sizes that are not its env's or leaves that are not one per run are one-line ConfigErrors."""
    try:
        text, obs_size, act_size, runs = read_export(path)
    except KeyError as err:
        raise ConfigError(f"{path} lacks the field {err.args[0]!r}; {FILE_HINT}") from None
    except (ValueError, TypeError) as err:
        if isinstance(err, ConfigError):
            raise
        raise ConfigError(f"{path} has a field of the wrong type ({err}); {FILE_HINT}") from None
    bad = next((k for k, v in runs.items() if not isinstance(v, np.ndarray) or v.ndim == 0), None)
    if not isinstance(text, str) or bad is not None:
        field = "config (not text)" if not isinstance(text, str) else f"leaves/{bad} (not an array per run)"
        raise ConfigError(f"{path} has a field of the wrong type: {field}; {FILE_HINT}")
    config = config_from_yaml(text, f"{path}: policy config")
    env_sizes = sizes(config)
    if (obs_size, act_size) != env_sizes:
        raise ConfigError(
            f"{path} gives obs_size={obs_size}, act_size={act_size}, its config's env={config.env} has "
            f"{env_sizes[0]}, {env_sizes[1]}; {FILE_HINT}"
        )
    runs_of = {k: v.shape[0] for k, v in runs.items()}
    wrong = next((k for k, n in runs_of.items() if n != config.num_runs), None)
    mean = runs.get("obs_stats/mean")
    if wrong is not None or (mean is not None and mean.shape != (config.num_runs, obs_size)):
        what = f"{wrong} holds {runs_of[wrong]} run(s)" if wrong else f"obs_stats/mean has shape {mean.shape}"
        raise ConfigError(f"{path}: {what}, its config gives {config.num_runs} of obs_size {obs_size}; {FILE_HINT}")
    return config, obs_size, act_size, runs


def check_same_run(file_config: TrainConfig, config: TrainConfig, path: Path) -> None:
    """ConfigError (one line) unless the policy file at `path` is of the run `config` (the directory's) describes:
    the same values in every key but those a resume may change."""
    mine, theirs = flat_record(run_record(file_config)), flat_record(run_record(config))
    differ = [k for k in sorted(set(mine) | set(theirs)) if k not in IGNORED and mine.get(k) != theirs.get(k)]
    if differ:
        shown = ", ".join(f"{k} {mine.get(k)!r} in the file, {theirs.get(k)!r} in config.yaml" for k in differ[:3])
        raise ConfigError(
            f"{path} is not the policy of the run in {path.parent} ({shown}); allowed: that run's own {EXPORT_FILE} "
            "(a checkpoint that restores), or load the file by its own path"
        )


def load_policy(path: str | Path, *, seed: int | None = None, step: int | None = None) -> Policy:
    """The policy of a run directory's newest restorable checkpoint (or of its / a given `policy.msgpack`).

    `seed`: which run of a multi-seed directory (a value of `run_seed`; None: the first). `step`: a checkpoint step
    (None: the newest that restores). Raises ConfigError (one line) for bad input.
    """
    path = Path(path)
    if path.is_file():
        config, obs_size, act_size, runs = read_policy_file(path)
        return build_policy(config, obs_size, act_size, runs, pick_run(config, seed))
    if not path.is_dir():
        raise ConfigError(f"{str(path)!r} is not a run directory or a {EXPORT_FILE} file")
    from mnse_jax.config.files import load_saved_config

    try:
        config = load_saved_config(path)
    except (FileNotFoundError, ConfigError) as err:  # its messages name the directory as `resume=` does
        raise ConfigError(str(err).replace(f"resume={str(path)!r}", repr(str(path)))) from err
    run = pick_run(config, seed)
    obs_size, act_size = sizes(config)
    names, _ = policy_leaf_names(_agent(config, obs_size, act_size), obs_size)
    runs = restore_policy_leaves(path, [*names, *_EXTRA], step=step)
    if runs is None:
        if step is None and (path / EXPORT_FILE).is_file():
            file_config, obs_size, act_size, runs = read_policy_file(path / EXPORT_FILE)
            check_same_run(file_config, config, path / EXPORT_FILE)  # never another run's policy, silently
            return build_policy(config, obs_size, act_size, runs, run)
        raise ConfigError(f"{str(path)!r} has no checkpoint that restores (nor a {EXPORT_FILE})")
    return build_policy(config, obs_size, act_size, runs, run)
