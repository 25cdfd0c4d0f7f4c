"""Throughput benchmark: MJX physics limit, training env steps/s of Brax SAC, our SAC and our MNSE, vmapped seeds,
compile time and memory, and the latency of one fused gradient update. One process, one device.

    python -m benchmarks.throughput --out results/bench_throughput                  # GPU
    python -m benchmarks.throughput --quick --skip-brax --out /tmp/bench            # CPU smoke, pointmass

Everything is timed after a warm-up call, synchronized with `block_until_ready`, as the median of repeats. The
JSON (`--out DIR/bench_throughput.json`) is rewritten after every case, so a time-out keeps what finished;
`--budget-s` skips the cases that would not fit. Sections (`--sections`, run in the order given):
compile, update, train, seeds, physics. `--set KEY=VALUE` overrides our programs' TrainConfig. The fixed sizes
(ant, batch 256, 256x256, buffer 1e6; pointmass and tiny with `--quick`) are `settings.FULL` and `settings.QUICK`.
docs/performance.md describes the method and the targets.

Modules: `settings` (defaults, command line, configs, speed variants), `cases` (the measured programs and their
clock), `cli` (sections, budget, JSON, summary, table; `main`).
"""
