"""What a resume may change: the saved configuration against the one given, before anything is written.

Every checkpoint's metadata holds the whole configuration the run was trained with (`run_record`). A resume reads
`config.yaml` (which a user may have edited) with the command line's keys, and `check_same_run` compares that with
the newest checkpoint's record: a difference in any key outside `cli.RESUMABLE` (the run's length and purely
operational keys: `total_steps`, `eval_every`, `checkpoint_every`, `progress`, `compile_cache`,
`parallel_compile`, `devices`, `distributed`) is refused in one line naming the keys. Those keys change on the
command line: `resume=DIR total_steps=N`. Checkpoints written before the record existed are not compared (the
layout check still refuses a different number of runs).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.config.files import IGNORED, RESUMABLE, flat_record, run_record


def resumed_config(saved: TrainConfig, given: TrainConfig, resume_dir: Path) -> TrainConfig:
    """The saved configuration, with the given values of the resumable keys (`cli.RESUMABLE`).

    The replay capacity is part of the saved state, so it is kept: a run extended on resume keeps the buffer it
    was started with (capacity = min(buffer_size, total steps) of the original run).
    """
    keep = {key: getattr(given, key) for key in RESUMABLE if key != "resume"}
    config = saved.replace(**keep, resume=str(resume_dir), buffer_size=saved.buffer_capacity)
    if config.buffer_capacity != saved.buffer_capacity:
        raise ConfigError(
            f"total_steps={given.total_steps} would shrink the saved run's replay buffer; allowed: total_steps >= "
            f"{saved.buffer_capacity} with resume={str(resume_dir)!r}"
        )
    return config


def saved_record(checkpoints: Path) -> dict[str, Any] | None:
    """The configuration record of the newest checkpoint whose metadata reads; None if none has one.

    Read from orbax's step metadata file as JSON, so that nothing (no checkpoint manager) touches the directory
    before the checks pass.
    """
    steps = sorted((int(p.name) for p in checkpoints.glob("*") if p.name.isdigit()), reverse=True)
    for step in steps:
        try:
            meta = json.loads((checkpoints / str(step) / "_CHECKPOINT_METADATA").read_text())
            return meta["custom_metadata"].get("config")
        except (OSError, ValueError, KeyError, TypeError, AttributeError):  # a damaged one: the next older
            continue
    return None


def check_same_run(config: TrainConfig, resume_dir: Path) -> None:
    """ConfigError (one line) naming every key in which `config` differs from what the checkpoints were trained
    with (see the module doc)."""
    saved = saved_record(resume_dir / "checkpoints")
    if saved is None:
        return
    before, now = flat_record(saved), flat_record(run_record(config))
    # A key only one side has was added or removed since the checkpoint was written: it is not a change of this run.
    changed = [k for k in sorted(set(before) & set(now)) if k not in IGNORED and before[k] != now[k]]
    if not changed:
        return
    shown = ", ".join(f"{k} {before[k]!r} -> {now[k]!r}" for k in changed[:6])
    more = f" (+{len(changed) - 6} more)" if len(changed) > 6 else ""
    raise ConfigError(
        f"resume={str(resume_dir)!r}: config.yaml differs from the configuration its checkpoints were trained with "
        f"in {shown}{more}; allowed: the saved values (or a new run_dir); on resume only "
        f"{', '.join(sorted(RESUMABLE - {'resume'}))} may change, on the command line"
    )
