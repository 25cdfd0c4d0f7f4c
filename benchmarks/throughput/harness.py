"""The benchmark's clock and record: timing, compilation, memory counters, the budget, and the JSON rewritten after
every case (so a time-out keeps what finished)."""

from __future__ import annotations

import argparse
import json
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import numpy as np

from benchmarks.profile_summary import profiled
from benchmarks.throughput.report import summarize


@dataclass
class Bench:
    """The run's arguments, results (the JSON) and clock."""

    args: argparse.Namespace
    path: Path
    results: dict[str, Any]
    start: float = field(default_factory=time.perf_counter)

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def fits(self, estimate_s: float) -> bool:
        """Whether a case expected to take `estimate_s` still fits in --budget-s."""
        return self.elapsed() + estimate_s <= self.args.budget_s

    def save(self) -> None:
        self.results["meta"]["elapsed_s"] = self.elapsed()
        self.results["summary"] = summarize(self.results["sections"])
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.results, indent=2, default=float))
        tmp.replace(self.path)

    def cases(self, section: str) -> dict[str, Any]:
        return self.results["sections"].setdefault(section, {})


def median(times: list[float]) -> float:
    return float(np.median(times))


def timed(fn: Callable[[Any], Any], carry: Any, repeats: int, warmup: int = 1) -> tuple[Any, list[float]]:
    """Call `carry = fn(carry)` `warmup` times, then `repeats` times, each synchronized; the timed seconds."""
    for _ in range(warmup):
        carry = jax.block_until_ready(fn(carry))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        carry = jax.block_until_ready(fn(carry))
        times.append(time.perf_counter() - t)
    return carry, times


def compile_timed(jitted: Any, *args: Any, options: dict[str, Any] | None = None) -> tuple[Any, float]:
    """lower + compile of a jitted function for `args` with XLA compiler `options`; (executable, seconds)."""
    t = time.perf_counter()
    compiled = jitted.lower(*args).compile(compiler_options=options or None)
    return compiled, time.perf_counter() - t


def maybe_profile(a: argparse.Namespace, fn: Callable[[Any], Any], carry: Any, updates: int) -> dict[str, Any]:
    """With `--profile`: {"profile": one more call traced, per update (profile_summary.py)}; else {}."""
    if not a.profile:
        return {}
    return {"profile": profiled(fn, carry, updates)[1]}


def program_memory(compiled: Any) -> dict[str, int] | None:
    """XLA's memory analysis of one executable (argument/output/temp bytes), None where unavailable."""
    try:
        stats = compiled.memory_analysis()
    except Exception:  # not implemented on every backend
        return None
    names = ("argument", "output", "alias", "temp", "generated_code")
    out = {n: int(getattr(stats, f"{n}_size_in_bytes")) for n in names if hasattr(stats, f"{n}_size_in_bytes")}
    return out or None


def device_memory() -> dict[str, int] | None:
    """Process-wide device memory counters (peak is cumulative since start); None on CPU."""
    stats = jax.devices()[0].memory_stats()
    if not stats:
        return None
    return {k: int(stats[k]) for k in ("peak_bytes_in_use", "bytes_in_use", "bytes_limit") if k in stats}


def run_cases(bench: Bench, section: str, cases: list[tuple[str, Callable[[], dict[str, Any]]]]) -> None:
    """Run each (name, fn) unless the budget is spent; a case's estimate is the slowest case so far."""
    results, slowest = bench.cases(section), 0.0
    for name, fn in cases:
        if name in results:  # already measured in this run (e.g. 1 seed in the train section)
            continue
        if not bench.fits(slowest):
            when = f"at {bench.elapsed():.0f} s, a ~{slowest:.0f} s case ends past {bench.args.budget_s:g} s"
            results[name] = {"skipped": f"budget: {when}"}
            print(f"  {section}/{name}: skipped (budget)", flush=True)
            bench.save()
            continue
        t = time.perf_counter()
        try:
            results[name] = {**fn(), "case_wall_s": time.perf_counter() - t, "device_memory": device_memory()}
        except Exception as err:  # keep the other cases; record what failed
            traceback.print_exc()
            results[name] = {"error": f"{type(err).__name__}: {err}"[:2000]}
        slowest = max(slowest, time.perf_counter() - t)
        print(f"  {section}/{name}: {brief(results[name])}  [{bench.elapsed():.0f} s]", flush=True)
        bench.save()


def brief(record: dict[str, Any]) -> str:
    keys = ("env_steps_per_s", "ms_per_update", "to_first_eval_s", "compile_s", "skipped", "error")
    return "  ".join(
        f"{k}={record[k]:.4g}" if isinstance(record[k], float) else f"{k}={record[k]}" for k in keys if k in record
    )
