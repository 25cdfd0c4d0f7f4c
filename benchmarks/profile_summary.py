"""Where a compiled program's time goes: one call under `jax.profiler.trace`, summarized per work unit.

`profiled(fn, carry, units)` runs `carry = fn(carry)` once more inside a trace, reads the trace back with
`jax.profiler.ProfileData` and returns, for every line of the device planes (on a GPU: the CUDA streams with their
kernels and copies, and XLA's derived "XLA Ops" / "XLA Modules" lines), the number of events and their busy time
per unit (e.g. per gradient update), with the costliest event names. On the CPU, where there is no device plane,
the XLA client threads of the host plane are summarized instead, so the CPU test exercises the same code.
"""

from __future__ import annotations

import glob
import tempfile
from collections import defaultdict
from collections.abc import Callable
from typing import Any

import jax


def _lines(path: str) -> dict[str, list[tuple[str, float]]]:
    """{"plane / line": [(event name, duration ns), ...]} of the device planes, else of XLA's host threads."""
    from jax.profiler import ProfileData

    data = ProfileData.from_file(path)

    def lines(plane_prefix: str, line_part: str = "") -> dict[str, list[tuple[str, float]]]:
        return {
            f"{plane.name} / {line.name}": [(e.name, float(e.duration_ns)) for e in line.events]
            for plane in data.planes
            if plane.name.startswith(plane_prefix)
            for line in plane.lines
            if line_part in line.name.lower()
        }

    return lines("/device:") or lines("/host:", "xla")


def summarize_lines(lines: dict[str, list[tuple[str, float]]], units: int, top: int = 25) -> dict[str, Any]:
    """Per line: events and busy ms per unit, and the `top` names by total time (count and ms per unit)."""
    out: dict[str, Any] = {}
    for name, events in lines.items():
        if not events:
            continue
        by_name: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0])
        for event, ns in events:
            by_name[event][0] += 1
            by_name[event][1] += ns
        ranked = sorted(by_name.items(), key=lambda kv: -kv[1][1])[:top]
        out[name] = {
            "events_per_unit": len(events) / units,
            "busy_ms_per_unit": sum(ns for _, ns in events) / 1e6 / units,
            "distinct_names": len(by_name),
            "top": [
                {"name": event[:160], "count_per_unit": c / units, "ms_per_unit": ns / 1e6 / units}
                for event, (c, ns) in ranked
            ],
        }
    return out


def profiled(fn: Callable[[Any], Any], carry: Any, units: int, top: int = 25) -> tuple[Any, dict[str, Any]]:
    """One traced, synchronized call `carry = fn(carry)`; (new carry, per-line summary per unit of `units`)."""
    if units < 1:
        raise ValueError(f"units={units} is invalid; allowed: a positive number of work units per call")
    with tempfile.TemporaryDirectory() as log_dir:
        with jax.profiler.trace(log_dir):
            carry = jax.block_until_ready(fn(carry))
        paths = glob.glob(f"{log_dir}/**/*.xplane.pb", recursive=True)
        if not paths:
            raise RuntimeError(f"jax.profiler.trace wrote no .xplane.pb under {log_dir}")
        lines = _lines(paths[0])
    return carry, {"units_per_call": units, "lines": summarize_lines(lines, units, top)}
