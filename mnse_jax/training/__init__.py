"""Training: the pure per-seed trainers, their compiled programs and the host loop.

Layers, each importing only those below it: `base` (the `Trainer` interface, the env loop's state and episode
bookkeeping, the chunk scan) and `evaluate`; the trainers `off_policy` (SAC, MNSE, TD3, NovelD, MinRed) and
`on_policy` (PPO), picked by `trainers.make_trainer`; `programs` (vmapped over runs, jitted, compiled ahead);
`loop` (the host loop `run`) with its helpers (run directory, lock, resume, stops, watchdog, sharding).
"""

from mnse_jax.training.base import Trainer
from mnse_jax.training.loop import RunResult, run
from mnse_jax.training.off_policy import TrainState
from mnse_jax.training.trainers import make_trainer

__all__ = ["RunResult", "TrainState", "Trainer", "make_trainer", "run"]
