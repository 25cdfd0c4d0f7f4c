"""Pytree comparisons shared by the tests (importable as `trees`: pytest puts tests/ on the path)."""

from __future__ import annotations

import jax
import numpy as np


def tree_equal(a, b) -> bool:
    """Whether two pytrees of the same structure hold bitwise-equal leaves."""
    return all(
        np.array_equal(np.asarray(x), np.asarray(y))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )
