"""`python -m benchmarks.throughput ...` (see benchmarks/throughput/__init__.py)."""

from benchmarks.throughput.cli import main

main()
