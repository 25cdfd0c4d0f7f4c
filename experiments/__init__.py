"""The paper's experiments: training comparisons, sweeps, checks and their figures (see experiments/README.md)."""
