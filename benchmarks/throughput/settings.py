"""The benchmark's settings: the sections, the defaults of the full (GPU) and quick (CPU) runs, the command line,
and the TrainConfig of our programs."""

from __future__ import annotations

import argparse
import ast
import math
from pathlib import Path
from typing import Any

from mnse_jax.agents import registry as algorithms
from mnse_jax.config import SECTIONS as CONFIG_SECTIONS
from mnse_jax.config import TrainConfig, section_fields
from mnse_jax.config.cli import FIELDS

# Default order: compile first, so its numbers are those of a cold process (as a user's first run); physics
# last, the least likely to change between commits, so a tight --budget-s cuts it first.
SECTIONS = ("compile", "update", "train", "seeds", "physics")
JSON_NAME = "bench_throughput.json"
# Defaults of the full (GPU) run and of --quick (CPU, pointmass, tiny); a flag given on the command line wins.
FULL: dict[str, Any] = dict(
    physics_envs="ant,halfcheetah",
    physics_num_envs="128,1024,4096",
    raw_num_envs="1024",
    physics_steps=100,
    train_env="ant",
    train_num_envs="128,1024",
    ratios="0.25,1.0",
    algos="sac,mnse",
    seeds="1,16,4",
    seeds_num_envs=128,
    seeds_ratio=0.25,
    update_seeds="1,16",
    update_k=200,
    update_variants="unroll4,cmdbuf_while,cmdbuf_none,unroll4_cmdbuf_while",
    train_variants="auto",
    chunk_updates=2048,
    hidden="256,256",
    batch_size=256,
    buffer_size=1_000_000,
    episode_length=1000,
    compile_env="ant",
    repeats=5,
    budget_s=480.0,
)
QUICK: dict[str, Any] = dict(
    physics_envs="pointmass",
    physics_num_envs="16,64",
    raw_num_envs="",
    physics_steps=20,
    train_env="pointmass",
    train_num_envs="8",
    ratios="0.25",
    algos="sac,mnse",
    seeds="1,2",
    seeds_num_envs=8,
    seeds_ratio=0.25,
    update_seeds="1",
    update_k=5,
    update_variants="unroll4,cmdbuf_none",
    train_variants="unroll4",
    chunk_updates=16,
    hidden="32,32",
    batch_size=32,
    buffer_size=10_000,
    episode_length=100,
    compile_env="pointmass",
    repeats=2,
    budget_s=1e9,
)


def ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


def floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def words(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def overrides(a: argparse.Namespace) -> dict[str, Any]:
    """`--set KEY=VALUE` pairs, values read as Python literals where they parse as one."""
    out = {}
    for item in a.set or []:
        key, sep, text = item.partition("=")
        section, dot, name = key.partition(".")
        known = name in section_fields(section) if dot and section in CONFIG_SECTIONS else key in FIELDS
        if not sep or not known:
            raise ValueError(f"--set {item!r} is not KEY=VALUE with KEY a TrainConfig field (mnse_jax.train --help)")
        try:
            out[key] = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            out[key] = text
    return out


SECTION_HIDDEN = {"mnse": "mnse.inverse_hidden", "noveld": "noveld.hidden", "minred": "minred.hidden"}
"""The hidden widths of each section's own networks (set only for an algorithm that reads the section)."""


def hidden_sizes(algo: str, hidden: tuple[int, ...]) -> dict[str, tuple[int, ...]]:
    """`hidden` for the actor and critics and for every extra network that `algo` has."""
    sections = algorithms.get(algo).sections
    return {"hidden": hidden, **{key: hidden for name, key in SECTION_HIDDEN.items() if name in sections}}


def base_config(a: argparse.Namespace, env: str, **kw: Any) -> TrainConfig:
    given = {**overrides(a), **kw}
    sizes = dict(
        **hidden_sizes(given.get("algo", TrainConfig.algo), tuple(ints(a.hidden))),
        batch_size=a.batch_size,
        buffer_size=a.buffer_size,
        episode_length=a.episode_length,
        total_steps=max(a.buffer_size, 20_000),  # above the fast preset's 10k learning starts
        progress=False,
    )
    return TrainConfig.from_preset("fast", env=env, **{**sizes, **given})


def train_config(a: argparse.Namespace, algo: str, n: int, ratio: float, seeds: int) -> TrainConfig:
    """Matched settings; a chunk holds about `chunk_updates` updates (at least 2 vector steps)."""
    vector_steps = max(2, math.ceil(a.chunk_updates / round(n * ratio)))
    chunk = vector_steps * n
    return base_config(
        a,
        a.train_env,
        algo=algo,
        num_envs=n,
        updates_per_step=ratio,
        seeds=seeds,
        learning_starts=0,
        log_every=chunk,
        eval_every=chunk,
        checkpoint_every=chunk,
    )


# Compiled init programs by configuration, less the fields init does not read (the ratio, the chunk length),


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("results/bench_throughput"), help="output directory")
    p.add_argument("--quick", action="store_true", help="tiny CPU variant on pointmass (defaults in QUICK)")
    p.add_argument("--sections", default=",".join(SECTIONS), help=f"comma list, run in order, of {SECTIONS}")
    p.add_argument("--skip-brax", action="store_true", help="no Brax SAC baseline in the train section")
    p.add_argument("--profile", action="store_true", help="trace one more call of each update/train case")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="TrainConfig override for our programs")
    for name, value in FULL.items():
        kind = type(value) if not isinstance(value, str) else str
        p.add_argument(
            "--" + name.replace("_", "-"),
            type=kind,
            default=None,
            help=f"default {value!r} (quick {QUICK[name]!r})",
        )
    args = p.parse_args(argv)
    for name, value in (QUICK if args.quick else FULL).items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    bad = [s for s in words(args.sections) if s not in SECTIONS]
    if bad:
        raise ValueError(f"--sections {bad} not allowed; allowed: {', '.join(SECTIONS)}")
    return args
