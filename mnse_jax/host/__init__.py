"""The host side of a run: atomic checkpoints, the metrics log (and TensorBoard), provenance records, signal handling,
ending the process from a helper thread, and the CPU thread pool setting."""
