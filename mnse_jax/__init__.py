"""mnse_jax: Maximum Next-State Entropy and SAC as one compiled JAX program on Brax/MJX physics.

Public API: `TrainConfig`, `make_trainer`, `Trainer`, `TrainState`, `run`, `RunResult`, `make_env`, `load_policy` (a
trained policy without its training state: `policy = load_policy(RUN_DIR); action = policy(obs)`), and the modules
`action_map`, `inverse_dynamics`, `toy`, `envs`, `entropy`, `networks`, `stats`, `training`.

Packages: `config` (the typed configuration and the command line), `agents` (one folder per algorithm and the
registry), `core` (networks, buffer, gradient step), `envs` (environments and actuators), `training` (the pure
trainers and their compiled programs), `policy` (a trained policy, rollouts, video), `runner` (the host side of a run:
loop, run directory, checkpoints, metrics, signals), `host` (process settings made before the imports), `analysis`.
"""

import importlib
from typing import Any

from mnse_jax.runner.interrupt import install_for_commands

install_for_commands()  # python -m mnse_jax.train / play: a signal during the imports that follow is one line

from mnse_jax.host.cpu_threads import limit_cpu_pool  # noqa: E402
from mnse_jax.host.gl_backend import choose_gl_backend  # noqa: E402

choose_gl_backend()  # before anything imports mujoco, which reads MUJOCO_GL once: see mnse_jax/host/gl_backend.py
limit_cpu_pool()  # before JAX starts its CPU backend: see mnse_jax/host/cpu_threads.py (a LAPACK deadlock on the CPU)

from mnse_jax.config import TrainConfig  # noqa: E402 (first: agents' sections and config import each other)

_WHERE = {
    "envs": ("mnse_jax.envs", None),
    "training": ("mnse_jax.training", None),
    "action_map": ("mnse_jax.agents.mnse.action_map", None),
    "inverse_dynamics": ("mnse_jax.agents.mnse.inverse_dynamics", None),
    "stats": ("mnse_jax.analysis.stats", None),
    "toy": ("mnse_jax.analysis.toy", None),
    "entropy": ("mnse_jax.core.entropy", None),
    "networks": ("mnse_jax.core.networks", None),
    "make_env": ("mnse_jax.envs.build", "make"),
    "load_policy": ("mnse_jax.policy", "load_policy"),
    "RunResult": ("mnse_jax.runner.loop", "RunResult"),
    "run": ("mnse_jax.runner.loop", "run"),
    "Trainer": ("mnse_jax.training", "Trainer"),
    "TrainState": ("mnse_jax.training", "TrainState"),
    "make_trainer": ("mnse_jax.training", "make_trainer"),
}
"""The public names, imported on first use (PEP 562): `from mnse_jax.config import TrainConfig` loads no physics."""


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'mnse_jax' has no attribute {name!r}")
    module, attr = _WHERE[name]
    value = importlib.import_module(module)
    value = value if attr is None else getattr(value, attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_WHERE})


__version__ = "0.1.0"

__all__ = [
    "RunResult",
    "TrainConfig",
    "TrainState",
    "Trainer",
    "action_map",
    "entropy",
    "envs",
    "inverse_dynamics",
    "load_policy",
    "make_env",
    "make_trainer",
    "networks",
    "run",
    "stats",
    "toy",
    "training",
]
