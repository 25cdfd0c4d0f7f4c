"""mnse_jax: Maximum Next-State Entropy and SAC as one compiled JAX program on Brax/MJX physics.

Public API: `TrainConfig`, `make_trainer`, `Trainer`, `TrainState`, `run`, `RunResult`, `make_env`, `load_policy` (a
trained policy without its training state: `policy = load_policy(RUN_DIR); action = policy(obs)`), and the modules
`action_map`, `inverse_dynamics`, `toy`, `envs`, `entropy`, `networks`, `stats`, `training`.

Packages: `config` (the typed configuration and the command line), `agents` (one folder per algorithm and the
registry), `core` (networks, buffer, gradient step), `envs` (environments and actuators), `training` (the pure
trainers and their compiled programs), `policy` (a trained policy, rollouts, video), `runner` (the host side of a run:
loop, run directory, checkpoints, metrics, signals), `host` (process settings made before the imports), `analysis`.
"""

from mnse_jax.runner.interrupt import install_for_commands

install_for_commands()  # python -m mnse_jax.train / play: a signal during the imports below is one line, not lost

from mnse_jax.host.cpu_threads import limit_cpu_pool  # noqa: E402
from mnse_jax.host.gl_backend import choose_gl_backend  # noqa: E402

choose_gl_backend()  # before anything imports mujoco, which reads MUJOCO_GL once: see mnse_jax/host/gl_backend.py
limit_cpu_pool()  # before JAX starts its CPU backend: see mnse_jax/host/cpu_threads.py (a LAPACK deadlock on the CPU)

from mnse_jax import envs, training  # noqa: E402
from mnse_jax.agents.mnse import action_map, inverse_dynamics  # noqa: E402
from mnse_jax.analysis import stats, toy  # noqa: E402
from mnse_jax.config import TrainConfig  # noqa: E402
from mnse_jax.core import entropy, networks  # noqa: E402
from mnse_jax.envs import make as make_env  # noqa: E402
from mnse_jax.policy import load_policy  # noqa: E402
from mnse_jax.runner.loop import RunResult, run  # noqa: E402
from mnse_jax.training import Trainer, TrainState, make_trainer  # noqa: E402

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
