"""Training: the pure per-seed trainers and their compiled programs (nothing here touches files or the host).

Layers, each importing only those below it: `base` (the `Trainer` interface, the env loop's state and episode
bookkeeping, the chunk scan), `guard` (the finite check inside a chunk) and `evaluate`; the trainers `off_policy`
(SAC, MNSE, TD3, NovelD, MinRed) and `on_policy` (PPO: any algorithm whose agent is an `OnPolicyAgent`), picked by
`trainers.make_trainer`; `programs` (vmapped over runs, jitted, compiled ahead).
The host loop that runs them is `mnse_jax.runner`.
"""

from mnse_jax.training.base import Trainer
from mnse_jax.training.off_policy import TrainState
from mnse_jax.training.trainers import make_trainer

__all__ = ["TrainState", "Trainer", "make_trainer"]
