"""One run of one configuration, in its own process: evaluations streamed as JSON lines while it trains.

Every line has `event` and `t` (seconds since the parent started this process, `--t0`). Events: `config`,
`compiled` (ours: per-program lower/compile timings of `compile_ahead`), `first_record` (the first chunk's metrics
are on the host: cold start), `eval` (`env_steps`, `return`, `train_s`: training seconds so far, evaluations
excluded), `end`.
"""

from __future__ import annotations

import contextlib
import json
import time
from pathlib import Path
from typing import Any

from benchmarks.time_to_return.configs import Spec


class _Budget(Exception):
    """Raised in Brax's progress callback once the wall-clock budget is spent: ends its `train`."""


class Stream:
    def __init__(self, path: Path, t0: float) -> None:
        self.file, self.t0 = path.open("a"), t0

    def clock(self) -> float:
        return time.time() - self.t0

    def emit(self, event: str, **values: Any) -> None:
        self.file.write(json.dumps({"event": event, "t": self.clock(), **values}) + "\n")
        self.file.flush()


def run_ours(spec: Spec, args: Any, out: Stream) -> None:
    import jax

    from mnse_jax.config.cli import parse_args
    from mnse_jax.training import make_trainer
    from mnse_jax.training.programs import commit, compile_ahead, compile_trainer, seed_keys

    config = parse_args(spec.ours_args(args.env, tuple(args.set), args.seed, args.chunk_steps))
    out.emit("config", env_steps_per_chunk=config.chunk_env_steps, eval_episodes=config.eval_episodes)
    keys, timings = seed_keys(config), {}
    start = out.clock()
    fns = compile_ahead(compile_trainer(make_trainer(config)), keys, timings=timings)
    out.emit("compiled", compile_s=out.clock() - start, programs=timings)
    state = jax.block_until_ready(fns.prefill(commit(fns.init(keys))))
    out.emit("prefilled", env_steps=config.env_steps_after(0))
    steps, train_s, since_steps, since_s, first = config.env_steps_after(0), 0.0, 0, 0.0, True
    for _ in range(config.num_chunks):
        begin = time.perf_counter()
        state, metrics = fns.chunk(state)
        jax.block_until_ready(metrics)
        dt = time.perf_counter() - begin
        steps, train_s = steps + config.chunk_env_steps, train_s + dt
        since_steps, since_s = since_steps + config.chunk_env_steps, since_s + dt
        if first:
            out.emit("first_record", env_steps=steps)
            first = False
        over = out.clock() >= args.budget_s
        # evaluate now if the next chunk would take the gap past either cadence (so neither is ever exceeded)
        if over or since_steps + config.chunk_env_steps > args.eval_steps or since_s + dt > args.eval_seconds:
            ret = float(jax.device_get(fns.evaluate(state)["eval/episode_return"])[0])
            out.emit("eval", env_steps=steps, train_s=train_s, **{"return": ret})
            since_steps, since_s = 0, 0.0
        if over:
            break


def run_brax(spec: Spec, args: Any, out: Stream) -> None:
    import numpy as np

    from benchmarks import brax_shim

    shim = brax_shim.install()
    from brax import envs

    agent, kwargs = spec.brax_kwargs(args.seed, args.eval_steps, args.eval_seconds)
    if agent == "ppo":
        from brax.training.agents.ppo import train as trainer
    else:
        from brax.training.agents.sac import train as trainer
    out.emit("config", agent=agent, kwargs=kwargs, shim_used=shim)
    first = True

    def progress(num_steps: int, metrics: dict) -> None:
        nonlocal first
        scalars = {k: float(v) for k, v in metrics.items() if np.ndim(v) == 0}
        if first:
            out.emit("first_record", env_steps=int(num_steps))
            first = False
        if "eval/episode_reward" in scalars:
            train = scalars.get("training/walltime")
            ret = scalars["eval/episode_reward"]
            out.emit("eval", env_steps=int(num_steps), train_s=train, metrics=scalars, **{"return": ret})
        if out.clock() >= args.budget_s:
            raise _Budget

    env = envs.get_environment(args.brax_env, backend=args.brax_backend)
    with contextlib.suppress(_Budget):
        trainer.train(environment=env, progress_fn=progress, **kwargs)


def work(args: Any) -> None:
    spec = Spec.parse(args.worker)
    out = Stream(Path(args.stream), args.t0)
    out.emit("start", config=spec.text, seed=args.seed)
    (run_brax if spec.brax else run_ours)(spec, args, out)
    out.emit("end")
