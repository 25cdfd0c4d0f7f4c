"""`python -m benchmarks.time_to_return ...` (see benchmarks/time_to_return/__init__.py)."""

from benchmarks.time_to_return.cli import main

main()
