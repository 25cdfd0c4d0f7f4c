"""`python -m benchmarks.throughput`: run the selected sections, print the table, write the JSON."""

from __future__ import annotations

import time
from typing import Any

import jax

from benchmarks.throughput.harness import Bench
from benchmarks.throughput.report import table
from benchmarks.throughput.sections import RUNNERS
from benchmarks.throughput.settings import JSON_NAME, parse, words
from mnse_jax.host.provenance import provenance


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the selected sections, print the table, return (and write) the results."""
    args = parse(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    command = None if argv is None else ["python", "-m", "benchmarks.throughput", *argv]
    meta = {"device_count": jax.device_count(), "args": {k: str(v) for k, v in vars(args).items()}}
    bench = Bench(args, args.out / JSON_NAME, {"provenance": provenance(command), "meta": meta, "sections": {}})
    bench.save()
    for section in words(args.sections):
        t = time.perf_counter()
        print(f"== {section} (at {bench.elapsed():.0f} s)", flush=True)
        RUNNERS[section](bench)
        meta.setdefault("section_s", {})[section] = time.perf_counter() - t
        print(f"== {section}: {time.perf_counter() - t:.1f} s", flush=True)
        bench.save()
    print(table(bench.results), flush=True)
    return bench.results
