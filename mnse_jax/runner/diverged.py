"""The host half of the finite check: the flags that `mnse_jax.training.guard.finite_report` adds to a chunk's summary,
read out of the fetched metrics row.

`mark(record, runs)` pops the flags, writes the diverged quantities' names as `nonfinite` into the metrics row, writes
non-finite values as the strings "nan", "inf", "-inf" and a return or success rate of a chunk in which no episode
finished as null (with `train/episodes` 0), and returns the diverged seeds; `stop_if_diverged` turns them into one
`Diverged` error line.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from mnse_jax.runner.failures import Diverged
from mnse_jax.training.guard import EPISODES, FLAG, PER_EPISODE


def _text(value: float) -> float | str:
    return value if math.isfinite(value) else ("nan" if math.isnan(value) else ("inf" if value > 0 else "-inf"))


def mark(record: dict[str, Any], runs: int) -> dict[int, list[str]]:
    """Pop the flags from a host record (per-run floats / lists), mark its values; {run index: names} of diverged runs.

    Evaluation values (`eval/*`, computed outside the chunk) are checked here on the host.
    """
    per_run = lambda v: np.asarray(v, dtype=np.float64).reshape(runs)
    bad: dict[int, list[str]] = {}
    for key in [k for k in record if k.startswith(FLAG)]:
        for run in np.flatnonzero(per_run(record.pop(key)) > 0):
            bad.setdefault(int(run), []).append(key[len(FLAG) :])
    episodes = per_run(record[EPISODES]) if EPISODES in record else np.ones(runs)
    for key, value in record.items():
        if not isinstance(value, (float, list)) or np.size(value) != runs:  # host-wide values: time_s, ...
            continue
        values = per_run(value)
        if key.startswith("eval/"):
            for run in np.flatnonzero(~np.isfinite(values)):
                bad.setdefault(int(run), []).append(key)
        shown = [
            None if key in PER_EPISODE and n == 0 else _text(float(v)) for v, n in zip(values, episodes, strict=True)
        ]
        record[key] = shown[0] if runs == 1 else shown
    if bad:
        names = [bad.get(s, []) for s in range(runs)]
        record["nonfinite"] = names[0] if runs == 1 else names
    return dict(sorted(bad.items()))


def run_names(labels: dict[str, Any], runs: int) -> list[str]:
    """Each run's seed as the metrics rows' `run_seed` says, with its sweep value in a sweep ("5", "0 (eap 0.4)")."""
    per = {k: v if isinstance(v, list) else [v] * runs for k, v in labels.items()}
    seeds = per.get("run_seed", list(range(runs)))
    swept = [k for k, v in per.items() if k != "run_seed" and len(set(v)) > 1]
    extra = lambda i: ", ".join(f"{k.removeprefix('run_')} {per[k][i]:g}" for k in swept)
    return [f"{seeds[i]} ({extra(i)})" if swept else f"{seeds[i]}" for i in range(runs)]


def stop_if_diverged(
    bad: dict[int, list[str]],
    record: dict[str, Any],
    run_dir: Path,
    last_good: int | None,
    labels: dict[str, Any] | None = None,
) -> None:
    """Raise `Diverged` (one line: seed(s), quantity, env step, the last good checkpoint) if any run diverged.

    `bad` is keyed by run index; `labels` (`TrainConfig.run_labels`) turn the indices into the seeds (and sweep
    values) that the metrics rows show; without them the indices are shown.
    """
    if not bad:
        return
    first, names = next(iter(bad.items()))
    runs = max(bad) + 1 if labels is None else len(labels["run_seed"]) if isinstance(labels["run_seed"], list) else 1
    name = run_names(labels or {}, runs)
    seed = name[first]
    more = f" (+{len(names) - 1} more: see 'nonfinite' in metrics.jsonl)" if len(names) > 1 else ""
    seeds = f"seed {seed}" if len(bad) == 1 else f"seeds {', '.join(name[i] for i in bad)} (first: seed {seed})"
    kept = (
        f"the last good checkpoint is chunk {last_good} in {run_dir / 'checkpoints'} (resume={str(run_dir)!r} "
        "restarts there and, being deterministic, diverges again: change the configuration in a new run)"
        if last_good
        else "no checkpoint had been written yet"
    )
    raise Diverged(
        f"diverged: {seeds}: {names[0]} is not finite{more} in chunk {record['chunk']} (env step "
        f"{record['env_steps']}); training stopped for every seed without checkpointing that chunk; {kept}"
    )
