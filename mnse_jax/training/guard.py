"""The finite check: which quantities of a chunk are NaN or infinite, computed inside the compiled chunk program.

In the program, `finite_report(summary, state)` adds one boolean flag `nonfinite/<name>` per checked quantity to a
chunk's summary (the chunk's `summarize_chunk` calls it): every floating metric of the chunk (losses, alpha,
entropy, ...), the return and success rate over the episodes that finished in it (not flagged when no episode
finished), the return of each environment's running episode, and every floating leaf of the agent's state
(parameters, target networks, optimizer states), grouped by the agent state's top-level field as `params/<field>`.
The flags travel with the metrics the host already fetches, so the check costs no extra transfer and no host
round trip per update.

On the host, `mark(record, runs)` pops the flags, writes the diverged quantities' names as `nonfinite` into the
metrics row, writes non-finite values as the strings "nan", "inf", "-inf" and a return or success rate of a chunk
in which no episode finished as null (with `train/episodes` 0), and returns the diverged seeds; `stop_if_diverged`
turns them into one `Diverged` error line.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mnse_jax.core.types import Metrics
from mnse_jax.training.failures import Diverged

FLAG = "nonfinite/"
RETURN, EPISODES = "train/episode_return", "train/episodes"
PER_EPISODE = (RETURN, "train/success_rate")
"""Means over the episodes that finished in a chunk: NaN (shown as null) when none finished, not a divergence."""


def _all_finite(leaves: list[jax.Array]) -> jax.Array:
    floats = [x for x in leaves if jnp.issubdtype(x.dtype, jnp.inexact)]
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in floats])) if floats else jnp.array(True)


def finite_report(summary: Metrics, state: Any) -> Metrics:
    """`{"nonfinite/<name>": () bool}` for the chunk's metrics, returns and agent-state fields (True: diverged).

    `state` needs `agent` (a pytree) and `episode_return` (num_envs,), as every trainer's state has.
    """
    flags: Metrics = {}
    for name, value in summary.items():
        if name not in PER_EPISODE and jnp.issubdtype(value.dtype, jnp.inexact):
            flags[FLAG + name] = ~_all_finite([value])
    for name in PER_EPISODE:  # NaN without a finished episode is "no episode", not divergence
        if name in summary:
            flags[FLAG + name] = (summary[EPISODES] > 0) & ~jnp.isfinite(summary[name])
    flags[FLAG + "train/running_return"] = ~_all_finite([state.episode_return])
    agent = state.agent
    if dataclasses.is_dataclass(agent):
        fields = {f.name: getattr(agent, f.name) for f in dataclasses.fields(agent)}
    else:
        fields = dict(agent) if isinstance(agent, Mapping) else {"agent": agent}
    for field, subtree in fields.items():
        leaves = jax.tree.leaves(subtree)
        if leaves:
            flags[FLAG + "params/" + field] = ~_all_finite(leaves)
    return flags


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
