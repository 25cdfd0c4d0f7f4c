"""The command line with one step that never returns, for tests/test_stops.py: `python tests/data/blocked_run.py
WHERE AFTER key=value ...` runs `mnse_jax.train.main` with the `AFTER`+1-th call of WHERE (prefill, chunk, evaluate:
a compiled call whose host callback waits forever, as a deadlocked XLA kernel does; save: a checkpoint save that
waits forever) blocked. Before blocking it prints `blocked WHERE` on stdout, so a test knows when to signal."""

from __future__ import annotations

import dataclasses
import sys
import threading
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from mnse_jax.runner import loop
from mnse_jax.runner.checkpoint import Checkpointer
from mnse_jax.train import main

WHERE, AFTER = sys.argv[1], int(sys.argv[2])
_calls = [0]


def _announce() -> None:
    print(f"blocked {WHERE}", flush=True)


def _forever(x: np.ndarray) -> np.ndarray:
    _announce()
    threading.Event().wait()
    return x


@jax.jit
def _stuck(x: jax.Array) -> jax.Array:
    return jax.pure_callback(_forever, jax.ShapeDtypeStruct(x.shape, x.dtype), x)


def _due() -> bool:
    _calls[0] += 1
    return _calls[0] > AFTER


def _blocking(fn: Callable[..., Any]) -> Callable[..., Any]:
    def call(*args: Any) -> Any:
        out = fn(*args)
        if _due():
            jax.block_until_ready(_stuck(jax.numpy.zeros(())))
        return out

    return call


if WHERE == "save":
    real_save = Checkpointer.save

    def save(self: Checkpointer, *args: Any, **kwargs: Any) -> None:
        if _due():
            _announce()
            threading.Event().wait()
        return real_save(self, *args, **kwargs)

    Checkpointer.save = save
else:  # the host loop compiles every program ahead (`compile_ahead`), then calls the executables: wrap those
    real_ahead = loop.compile_ahead

    def compile_blocked(fns: Any, *args: Any, **kwargs: Any) -> Any:
        compiled = real_ahead(fns, *args, **kwargs)
        return dataclasses.replace(compiled, **{WHERE: _blocking(getattr(compiled, WHERE))})

    loop.compile_ahead = compile_blocked

sys.exit(main(sys.argv[3:]))
