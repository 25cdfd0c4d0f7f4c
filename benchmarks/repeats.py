"""Which matrix products one program computes more than once: the dot products of a function's jaxpr, by network.

`dot_products(fn, *args)` traces `fn` (without compiling), inlines every nested jaxpr (jit, custom_jvp / custom_vjp
calls) and numbers each value by what computes it (primitive, parameters, the numbers of its inputs), so two
equations with the same number compute the same array from the same inputs: an exact repeat, which sharing would
remove without changing any output. Each `dot_general` is labelled with the network layer whose kernel it
multiplies (`kernel_names`), or "other". Returns per label the products, their FLOPs, and the FLOPs of exact repeats.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from typing import Any

import jax
import numpy as np
from jax.extend import core as jcore

_INLINE = ("jaxpr", "call_jaxpr", "fun_jaxpr")  # parameter names of nested jaxprs that are inlined


def kernel_names(params: dict[str, Any]) -> dict[tuple[int, ...], str]:
    """{kernel shape: "net/layer"} of every `kernel` leaf in {net name: flax params}; a shared shape lists both."""
    names: dict[tuple[int, ...], str] = {}
    for net, tree in params.items():
        for path, leaf in jax.tree_util.tree_leaves_with_path(tree):
            keys = [str(getattr(k, "key", k)) for k in path]
            if keys and keys[-1] == "kernel":
                shape = tuple(int(d) for d in np.shape(leaf))
                label = f"{net}/{keys[-2]}"
                names[shape] = label if shape not in names else f"{names[shape]}|{label}"
    return names


def _nested(eqn: Any) -> Any | None:
    for name in _INLINE:
        inner = eqn.params.get(name)
        if inner is not None:
            return inner.jaxpr if hasattr(inner, "jaxpr") else inner
    return None


def _param_key(p: Any) -> Any:
    """A cheap hashable stand-in for an equation parameter: nested jaxprs and functions by identity."""
    if isinstance(p, (jcore.Jaxpr, jcore.ClosedJaxpr)) or callable(p):
        return ("id", id(p))
    if isinstance(p, (tuple, list)):
        return tuple(_param_key(x) for x in p)
    text = repr(p)
    return text if len(text) < 400 else ("id", id(p))


def _dot_flops(eqn: Any) -> float:
    (lhs_contract, _), _ = eqn.params["dimension_numbers"]
    lhs = eqn.invars[0].aval.shape
    return 2.0 * float(np.prod(eqn.outvars[0].aval.shape)) * float(np.prod([lhs[d] for d in lhs_contract]))


def dot_products(fn: Callable[..., Any], *args: Any, names: dict[tuple[int, ...], str] | None = None) -> dict:
    """Per network layer (by kernel shape, else "other"): dot products, FLOPs, exact repeats and their FLOPs."""
    names = names or {}
    closed = jax.make_jaxpr(fn)(*args)
    table: dict[str, dict[str, float]] = defaultdict(
        lambda: dict.fromkeys(("dots", "flops", "repeats", "repeat_flops"), 0)
    )
    ids: dict[Any, int] = {}
    numbers: dict[Any, Any] = {}
    counter = iter(range(1 << 62))

    def number(v: Any) -> Any:
        if isinstance(v, jcore.Literal):
            return ("lit", repr(v.val), str(v.aval))
        if v not in numbers:
            numbers[v] = ("in", next(counter))
        return numbers[v]

    def walk(jaxpr: Any, invals: list[Any]) -> list[Any]:
        for var, val in zip(jaxpr.invars, invals, strict=True):
            numbers[var] = val
        for var in jaxpr.constvars:
            number(var)
        for eqn in jaxpr.eqns:
            ins = [number(v) for v in eqn.invars]
            inner = _nested(eqn)
            if inner is not None and len(inner.invars) == len(ins) and len(inner.outvars) == len(eqn.outvars):
                for out, val in zip(eqn.outvars, walk(inner, ins), strict=True):
                    numbers[out] = val
                continue
            params = tuple(sorted((k, _param_key(p)) for k, p in eqn.params.items()))
            key = (eqn.primitive.name, params, tuple(ins))
            if eqn.primitive.name == "dot_general":
                lhs, rhs = eqn.invars  # the kernel is x @ W's rhs; a weight gradient's output has its shape
                shapes = [tuple(v.aval.shape) for v in (rhs, *eqn.outvars, lhs)]
                shapes += [s[::-1] for s in shapes]  # a weight gradient may come out transposed
                label = next((names[s] for s in shapes if s in names), "other")
                row, flops = table[label], _dot_flops(eqn)
                row["dots"] += 1
                row["flops"] += flops
                if key in ids:
                    row["repeats"] += 1
                    row["repeat_flops"] += flops
            value = ids.setdefault(key, len(ids))  # hash-consing: a value's number is one int, however deep
            for i, out in enumerate(eqn.outvars):
                numbers[out] = ("v", value, i)
        return [number(v) for v in jaxpr.outvars]

    walk(closed.jaxpr, [number(v) for v in closed.jaxpr.invars])
    return {label: dict(row) for label, row in sorted(table.items())}
