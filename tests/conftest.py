"""Test-wide settings: a persistent XLA compilation cache, GPU-only tests skipped on CPU machines, and `long` tests
skipped unless MNSE_LONG_TESTS=1."""

from __future__ import annotations

import os
import tempfile

import jax
import pytest

# No MUJOCO_GL here: `import mnse_jax` chooses MuJoCo's OpenGL backend itself (mnse_jax/host/gl_backend.py), and the
# rendering tests check that choice as a user gets it.

_CACHE = os.environ.get("MNSE_TEST_XLA_CACHE") or os.path.join(tempfile.gettempdir(), "mnse_jax_xla_cache")
jax.config.update("jax_compilation_cache_dir", _CACHE)
# CLI runs in subprocesses inherit the environment: keep them on the test cache, not the user's ~/.cache.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if os.environ.get("MNSE_LONG_TESTS") != "1":  # the suite's budget: ~25 minutes on 2 cores
        long = pytest.mark.skip(reason="over ~5 minutes on a 2-core CPU; MNSE_LONG_TESTS=1 runs it")
        for item in items:
            if "long" in item.keywords:
                item.add_marker(long)
    if jax.default_backend() != "cpu":
        return
    skip = pytest.mark.skip(reason="needs an accelerator (jax.default_backend() is cpu)")
    for item in items:
        if "gpu" in item.keywords:
            item.add_marker(skip)
