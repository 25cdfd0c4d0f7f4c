"""Sharded runs on 4 fake CPU devices, for tests/test_sharding.py (XLA_FLAGS is set before jax is imported)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"

import jax
import numpy as np

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.runner.loop import run
from mnse_jax.runner.metrics import read_metrics
from mnse_jax.runner.sharding import Layout
from mnse_jax.training import make_trainer
from mnse_jax.training.programs import compile_trainer, seed_keys

TINY = dict(algo="sac", env="pointmass", num_envs=8, hidden=(32, 32), total_steps=1_200, learning_starts=400)
TINY.update(log_every=400, eval_every=800, checkpoint_every=400, progress=False)
out = sys.argv[1]
result: dict = {"devices": len(jax.devices())}


def rows(name: str) -> list[dict]:
    return [
        {k: v for k, v in r.items() if k not in ("env_steps_per_s", "time_s")}
        for r in read_metrics(f"{out}/{name}/metrics.jsonl")
    ]


def go(name: str, **kw) -> list[dict]:
    run(TrainConfig.from_preset("smoke", **{**TINY, **kw}), run_dir=f"{out}/{name}")
    return rows(name)


# init and prefill: bitwise the state of the same runs vmapped on one device
config = TrainConfig.from_preset("smoke", **TINY, seeds=3, devices=2)
layout, trainer = Layout.of(config), make_trainer(config)
sharded = layout.compile(trainer)
state = sharded.prefill(sharded.init(layout.keys(config)))
plain = compile_trainer(trainer)
ref = plain.prefill(jax.device_put(plain.init(seed_keys(config)), jax.devices()[0]))
result["prefill_bitwise"] = all(
    np.array_equal(np.asarray(a)[:3], np.asarray(b))
    for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(ref), strict=True)
)
result["padding_is_last_run"] = all(np.array_equal(np.asarray(a)[3], np.asarray(a)[2]) for a in jax.tree.leaves(state))
hlo = sharded.chunk.lower(state).compile().as_text()
result["collectives"] = [op for op in ("all-gather", "all-reduce", "collective-permute", "all-to-all") if op in hlo]
result["sharding"] = str(state.env_steps.sharding.spec) if hasattr(state, "env_steps") else None

result["one"] = go("one", seeds=3, devices=1)
result["two"] = go("two", seeds=3, devices=2)  # 3 runs on 2 devices: one padding run
result["four4"] = go("four4", seeds=4, devices=4)
result["one4"] = go("one4", seeds=4, devices=1)
result["layout"] = json.loads(Path(f"{out}/two/layout.json").read_text())
# resume of a sharded run: the same rows as the uninterrupted one; another layout is refused in one line
run(TrainConfig.from_preset("smoke", **TINY, seeds=3, devices=2), run_dir=f"{out}/split", max_chunks=1)
split = TrainConfig.from_preset("smoke", **TINY, seeds=3, devices=2, resume=f"{out}/split")
try:
    run(split.replace(devices=1))
    result["refusal"] = None
except ConfigError as err:
    result["refusal"] = str(err)
run(split)
result["split"] = rows("split")
print("RESULT " + json.dumps(result))
