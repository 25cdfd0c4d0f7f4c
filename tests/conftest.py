"""Test-wide settings: a persistent XLA compilation cache so identical programs compile once per session."""

from __future__ import annotations

import os
import tempfile

import jax

_CACHE = os.environ.get("MNSE_TEST_XLA_CACHE") or os.path.join(tempfile.gettempdir(), "mnse_jax_xla_cache")
jax.config.update("jax_compilation_cache_dir", _CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
