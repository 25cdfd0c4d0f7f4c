"""What a run tells the person who started it: a line per start-up phase, then one progress bar.

Start lines (stdout, only with `progress=true` on process 0): building the environments, compiling the run's
programs (with "loaded from the compile cache" for those JAX's persistent cache held), the initial state and the
random prefill, and what the bar counts (environment steps per run; `total_steps` rounded up to whole chunks is
said here once). Each phase line ends with its elapsed seconds.

The bar (tqdm, stderr) counts environment steps per run up to `TrainConfig.total_env_steps`. Its one speed is
environment steps per second per run over the training chunks alone; its ETA is the chunks still to run at their
mean measured time plus the evaluations still due at theirs, so compilation (done before the bar) and evaluation
pauses do not distort it. `train_ret` is the mean training episode return of the latest chunk, `eval_ret` that of
the latest evaluation ("-" until there is one).
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any, TextIO

import numpy as np

from mnse_jax.config import TrainConfig

_CACHE_HITS = [0]  # persistent-cache hits of this process, counted by the listener below
_LISTENING = [False]


def _count_cache_hits() -> None:
    """Count JAX's persistent compilation cache hits (once per process: listeners cannot be removed)."""
    if _LISTENING[0]:
        return
    import jax

    def listener(event: str, **_: Any) -> None:
        if event == "/jax/compilation_cache/cache_hits":
            _CACHE_HITS[0] += 1

    jax.monitoring.register_event_listener(listener)
    _LISTENING[0] = True


def clock(seconds: float) -> str:
    """`seconds` as m:ss, or h:mm:ss from an hour on."""
    seconds = max(0, round(seconds))
    hours, rest = divmod(seconds, 3600)
    return f"{hours}:{rest // 60:02d}:{rest % 60:02d}" if hours else f"{rest // 60}:{rest % 60:02d}"


def mean_return(record: dict[str, Any], key: str) -> str:
    """The mean over runs of metric `key` of a metrics row, one decimal, or "-" where it is missing or not finite."""
    if key not in record or record[key] is None:
        return "-"
    values = np.asarray([np.nan if v is None else v for v in np.ravel(np.asarray(record[key], dtype=object))], float)
    values = values[np.isfinite(values)]
    return f"{float(np.mean(values)):.1f}" if values.size else "-"


class Progress:
    """The start lines and the bar of one run; every method does nothing when `enabled` is false."""

    def __init__(
        self, config: TrainConfig, *, enabled: bool, out: TextIO | None = None, bar_out: TextIO | None = None
    ) -> None:
        self.config = config
        self.enabled = enabled
        self.out = out or sys.stdout  # the start lines
        self.bar_out = bar_out or sys.stderr  # the bar, as tqdm's default
        self._bar: Any = None
        self._chunk_s: list[float] = []
        self._eval_s: list[float] = []
        self._chunks_left = 0
        self._train_ret = self._eval_ret = "-"

    def say(self, line: str) -> None:
        """One line above the bar (or before it)."""
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.write(line, file=self.out)  # tqdm clears and redraws the bar around it
        else:
            print(line, file=self.out, flush=True)

    @contextlib.contextmanager
    def phase(self, what: str, tail: Callable[[], str] = str) -> Iterator[None]:
        """`what ...` now, `what ... 12.3 s` plus `tail()` when the block ends (the line stays open meanwhile)."""
        if not self.enabled:
            yield
            return
        print(f"{what} ...", end="", file=self.out, flush=True)
        start = time.perf_counter()
        try:
            yield
        except BaseException:
            print(file=self.out, flush=True)
            raise
        print(f" {time.perf_counter() - start:.1f} s{tail()}", file=self.out, flush=True)

    @contextlib.contextmanager
    def compiling(self, names: list[str]) -> Iterator[None]:
        """The compile phase of `names`, saying how many came from JAX's persistent compilation cache."""
        if self.enabled:
            _count_cache_hits()
        hits = _CACHE_HITS[0]

        def where() -> str:
            loaded = min(_CACHE_HITS[0] - hits, len(names))
            if not loaded:
                return ""
            return ", loaded from the compile cache" if loaded == len(names) else f", {loaded} from the compile cache"

        with self.phase(f"compiling {len(names)} programs ({', '.join(names)})", where):
            yield

    def schedule_line(self, start_chunk: int) -> str:
        """What the bar counts: env steps per run, the rounding of total_steps, the evaluation schedule."""
        c = self.config
        runs = f" per run ({c.num_runs} runs in parallel)" if c.num_runs > 1 else ""
        text = f"training: {c.total_env_steps} env steps{runs}"
        if c.total_env_steps != c.total_steps:
            text += (
                f" (total_steps={c.total_steps} rounded up to whole chunks: {c.env_steps_after(0)} random, then "
                f"{c.num_chunks} chunks of {c.chunk_env_steps})"
            )
        text += f"; an evaluation every {c.chunks_per_eval} chunks and at the end"
        if start_chunk:
            text += f"; resuming after chunk {start_chunk}"
        return text

    def start(self, start_chunk: int) -> None:
        """The schedule line, then the bar at the env steps already done."""
        if not self.enabled:
            return
        from tqdm.auto import tqdm

        self.say(self.schedule_line(start_chunk))
        self._chunks_left = self.config.num_chunks - start_chunk
        self._bar = tqdm(
            total=self.config.total_env_steps,
            initial=self.config.env_steps_after(start_chunk),
            dynamic_ncols=True,
            file=self.bar_out,
            bar_format="{percentage:3.0f}%|{bar}| {n}/{total} env steps [{elapsed}{postfix}]",
            postfix=self.status(),
        )

    def status(self) -> str:
        """The text after the bar: ETA, speed, the latest training and evaluation returns."""
        if self._chunk_s:
            chunk = float(np.mean(self._chunk_s))
            due = self.evals_due()
            eta = clock(self._chunks_left * chunk + due * (float(np.mean(self._eval_s)) if self._eval_s else 0.0))
            speed = f"{self.config.chunk_env_steps / chunk:.0f} steps/s"
        else:
            eta, speed = "?", "? steps/s"
        return f"eta {eta}, {speed}, train_ret {self._train_ret}, eval_ret {self._eval_ret}"

    def evals_due(self) -> int:
        """Evaluations still to come: every `chunks_per_eval` chunks and after the last."""
        c, left = self.config, self._chunks_left
        if left <= 0:
            return 0
        first, last = c.num_chunks - left + 1, c.num_chunks  # the next chunk's number and the last's (1-based)
        return sum(1 for k in range(first, last + 1) if k % c.chunks_per_eval == 0 or k == last)

    def chunk_done(self, record: dict[str, Any], chunk_s: float, eval_s: float | None) -> None:
        """Advance the bar by one chunk that took `chunk_s` seconds (and an evaluation of `eval_s`, if one ran)."""
        if self._bar is None:
            return
        self._chunk_s.append(chunk_s)
        if eval_s is not None:
            self._eval_s.append(eval_s)
            self._eval_ret = mean_return(record, "eval/episode_return")
        self._train_ret = mean_return(record, "train/episode_return")
        self._chunks_left -= 1
        self._bar.set_postfix_str(self.status(), refresh=False)
        self._bar.update(self.config.chunk_env_steps)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
