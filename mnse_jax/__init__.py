"""mnse_jax: Maximum Next-State Entropy and SAC as one compiled JAX program on Brax/MJX physics.

Public API (imported lazily, so `python -m mnse_jax.train --help` does not load jax or brax):
`TrainConfig`, `make_trainer`, `Trainer`, `TrainState`, `run`, `RunResult`, `make_env`, `load_policy` (a trained
policy without its training state: `policy = load_policy(RUN_DIR); action = policy(obs)`), and the modules `action_map`,
`inverse_dynamics`, `toy`, `envs`, `entropy`, `networks`, `stats`, `training`.
"""

from __future__ import annotations

import importlib
from typing import Any

from mnse_jax.cpu_threads import limit_cpu_pool

__version__ = "0.1.0"

limit_cpu_pool()  # before JAX starts its CPU backend: see mnse_jax/cpu_threads.py (a LAPACK deadlock on the CPU)

_LAZY = {
    "TrainConfig": ("mnse_jax.config", "TrainConfig"),
    "make_trainer": ("mnse_jax.training", "make_trainer"),
    "Trainer": ("mnse_jax.training.base", "Trainer"),
    "TrainState": ("mnse_jax.training.off_policy", "TrainState"),
    "run": ("mnse_jax.training.loop", "run"),
    "RunResult": ("mnse_jax.training.loop", "RunResult"),
    "make_env": ("mnse_jax.envs", "make"),
    "load_policy": ("mnse_jax.policy_io", "load_policy"),
}
_MODULES = ("action_map", "inverse_dynamics", "toy", "envs", "entropy", "networks", "stats", "training")

__all__ = [*_LAZY, *_MODULES]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    if name in _MODULES:
        return importlib.import_module(f"mnse_jax.{name}")
    raise AttributeError(f"module 'mnse_jax' has no attribute {name!r}")
