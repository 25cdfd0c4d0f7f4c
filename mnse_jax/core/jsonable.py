"""Strict JSON from a nested record of Python, numpy and jax values (metrics rows, checkpoint metadata, configs).

jax / numpy scalars become Python `bool` / `int` / `float`, arrays become nested lists, tuples become lists, mapping
keys must be strings. Non-finite floats (NaN, +inf, -inf) become `None`. PRNG key arrays and other objects are
rejected with ValueError.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["to_jsonable"]


def _float_or_none(v: float) -> float | None:
    """A finite float, or None for NaN / inf (not representable in strict JSON)."""
    return v if math.isfinite(v) else None


def to_jsonable(obj: Any) -> Any:
    """Convert a (nested) record of Python / numpy / jax values into strict-JSON-serialisable values."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return _float_or_none(float(obj))
    if isinstance(obj, Mapping):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise ValueError(f"metric keys must be str, got {k!r} of type {type(k).__name__}")
            out[k] = to_jsonable(v)
        return out
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, jax.Array):
        if jax.dtypes.issubdtype(obj.dtype, jax.dtypes.prng_key):
            raise ValueError(f"cannot log a PRNG key array (dtype {obj.dtype}); log jax.random.key_data(key)")
        obj = np.asarray(obj)
    if isinstance(obj, (np.ndarray, np.generic)):
        arr = np.asarray(obj)
        if arr.dtype.kind in "biuUS":  # tolist() yields Python bool / int / str
            return arr.tolist()
        if jnp.issubdtype(arr.dtype, jnp.floating):  # includes bfloat16 / float8 (ml_dtypes)
            return to_jsonable(arr.astype(np.float64).tolist())
        raise ValueError(f"cannot convert array of dtype {arr.dtype} to JSON; allowed: bool, int, float, str")
    raise ValueError(f"cannot convert {type(obj).__name__} to JSON; allowed: scalars, arrays, lists, dicts, str")
