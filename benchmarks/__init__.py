"""Speed measurements of mnse_jax: throughput, compilation, start-up, update cost (see benchmarks/README.md)."""
