"""Summaries of the streamed runs: T-threshold per run, median and range per configuration, and the figure."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any

import numpy as np


def read_stream(path: Path) -> list[dict[str, Any]]:
    """The events of one run (a last line cut off by a kill is skipped)."""
    if not path.exists():
        return []
    events = []
    for line in path.read_text().splitlines():
        with contextlib.suppress(json.JSONDecodeError):
            events.append(json.loads(line))
    return events


def _first(events: list[dict], name: str) -> dict | None:
    return next((e for e in events if e["event"] == name), None)


def summarize_run(events: list[dict], threshold: float) -> dict[str, Any]:
    """When the run first reached `threshold`, and with and without compilation; its return at the budget."""
    evals = [e for e in events if e["event"] == "eval"]
    compiled, first = _first(events, "compiled"), _first(events, "first_record")
    reach = next((e for e in evals if e["return"] >= threshold), None)
    compile_s = compiled["compile_s"] if compiled else None
    returns = [e["return"] for e in evals]
    return {
        "reached": reach is not None,
        "t_reach_s": reach["t"] if reach else None,
        "t_reach_excl_compile_s": reach["t"] - compile_s if reach and compile_s is not None else None,
        "train_s_at_reach": reach.get("train_s") if reach else None,
        "env_steps_at_reach": reach["env_steps"] if reach else None,
        "best_return": max(returns) if returns else None,
        "return_at_budget": evals[-1]["return"] if evals else None,  # the run stops at the first chunk past it
        "compile_s": compile_s,
        "cold_start_first_record_s": first["t"] if first else None,
        "cold_start_first_eval_s": evals[0]["t"] if evals else None,
        "finished": _first(events, "end") is not None,
        "evals": [[e["t"], e["env_steps"], e["return"]] for e in evals],
    }


def _stats(values: list[float | None]) -> dict[str, Any] | None:
    xs = [v for v in values if v is not None]
    if not xs:
        return None
    return {"median": float(np.median(xs)), "min": float(min(xs)), "max": float(max(xs)), "n": len(xs)}


def summarize_configs(runs: list[dict], order: list[str]) -> dict[str, Any]:
    """Per configuration: T (median and range over the runs that reached it), how many reached, the rest's best."""
    out: dict[str, Any] = {}
    for name in order:
        mine = [r for r in runs if r["config"] == name]
        if not mine:
            continue
        reached = sum(r["reached"] for r in mine)
        out[name] = {
            "runs": len(mine),
            "reached": reached,
            "t_reach_s": _stats([r["t_reach_s"] for r in mine]) if reached == len(mine) else "not reached",
            "t_reach_s_of_reached": _stats([r["t_reach_s"] for r in mine]),
            "t_reach_excl_compile_s": _stats([r["t_reach_excl_compile_s"] for r in mine]),
            "best_return": _stats([r["best_return"] for r in mine]),
            "return_at_budget": _stats([r["return_at_budget"] for r in mine]),
            "cold_start_first_record_s": _stats([r["cold_start_first_record_s"] for r in mine]),
            "cold_start_first_eval_s": _stats([r["cold_start_first_eval_s"] for r in mine]),
            "compile_s": _stats([r["compile_s"] for r in mine]),
        }
    return out


def plot(runs: list[dict], path: Path, threshold: float) -> Path | None:
    """Evaluation return against wall-clock seconds since process start, one colour per configuration."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, ax = plt.subplots(figsize=(8, 5))
    names = list(dict.fromkeys(r["config"] for r in runs))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, name in enumerate(names):
        for j, run in enumerate(r for r in runs if r["config"] == name):
            if run["evals"]:
                t, _, ret = np.asarray(run["evals"], dtype=float).T
                ax.plot(t, ret, color=colours[i % len(colours)], alpha=0.8, label=name if j == 0 else None)
    ax.axhline(threshold, color="grey", linestyle="--", linewidth=1)
    ax.set_xlabel("wall-clock seconds since process start")
    ax.set_ylabel("deterministic evaluation return")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
