"""Live curves: `logger=tensorboard` writes every scalar of every metrics.jsonl row into TensorBoard event files too,
one folder per run (`RUN_DIR/tensorboard/seed0`, ...), at the row's `env_steps`.

    python -m mnse_jax.train env=ant logger=tensorboard run_dir=runs/ant
    tensorboard --logdir runs/ant/tensorboard

The event files are written with tensorboardX (installed with Brax). metrics.jsonl stays the record a run resumes
from; after a resume, the steps between the checkpoint and the interruption appear twice in TensorBoard.
"""

from __future__ import annotations

import numbers
from pathlib import Path
from types import TracebackType
from typing import Any

from mnse_jax.config import TrainConfig
from mnse_jax.runner.metrics import MetricsWriter

FOLDER = "tensorboard"
SKIPPED = ("chunk", "env_steps", "nonfinite")  # the step itself, and what is not a scalar series


def run_names(config: TrainConfig) -> list[str]:
    """One folder name per run: `seed<K>`, with the sweep value where seeds repeat (`seed0-eap0.4`)."""
    names = [f"seed{s}" for s in config.run_seeds]
    values = config.run_sweep_values
    if values is not None:
        leaf = config.sweep_leaf
        names = [f"{n}-{leaf}{v:g}" for n, v in zip(names, values, strict=True)]
    return names


class TensorBoardWriter:
    """`write(row)`: every numeric value of a metrics row as a scalar of its run's event file, at `env_steps`."""

    def __init__(self, run_dir: Path, config: TrainConfig) -> None:
        from tensorboardX import SummaryWriter

        self.names = run_names(config)
        self.writers = [SummaryWriter(logdir=str(run_dir / FOLDER / n)) for n in self.names]

    def write(self, record: dict[str, Any]) -> None:
        step = int(record["env_steps"])
        runs = len(self.writers)
        for key, value in record.items():
            if key in SKIPPED or key.startswith("run_"):
                continue
            values = value if isinstance(value, list) else [value] * runs
            if len(values) != runs:
                continue
            for writer, v in zip(self.writers, values, strict=True):
                if isinstance(v, numbers.Real) and not isinstance(v, bool):
                    writer.add_scalar(key, float(v), step)
        for writer in self.writers:
            writer.flush()

    def close(self) -> None:
        for writer in self.writers:
            writer.close()


class MetricsAndTensorBoard(MetricsWriter):
    """A `MetricsWriter` that also writes every row to TensorBoard."""

    def __init__(self, path: str | Path, config: TrainConfig) -> None:
        super().__init__(path)
        self.tensorboard = TensorBoardWriter(Path(path).parent, config)

    def write(self, record: dict[str, Any]) -> None:
        super().write(record)
        self.tensorboard.write(dict(record))

    def close(self) -> None:
        super().close()
        self.tensorboard.close()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def metrics_writer(path: Path, config: TrainConfig) -> MetricsWriter:
    """The run's metrics writer: metrics.jsonl, and TensorBoard with `logger=tensorboard`."""
    return MetricsAndTensorBoard(path, config) if config.logger == "tensorboard" else MetricsWriter(path)
