"""The benchmark's settings: the sections, the defaults of the full (GPU) and quick (CPU) runs, the command line,
the TrainConfig of our programs and the named speed variants."""

from __future__ import annotations

import argparse
import ast
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmarks import throughput as package
from mnse_jax.agents import registry as algorithms
from mnse_jax.config import SECTIONS as CONFIG_SECTIONS
from mnse_jax.config import TOP_FIELDS, TrainConfig, section_fields

# Default order: compile first, so its numbers are those of a cold process (as a user's first run); physics
# last, the least likely to change between commits, so a tight --budget-s cuts it first.
SECTIONS = ("compile", "update", "train", "seeds", "physics")
JSON_NAME = "bench_throughput.json"
# Defaults of the full (GPU) run and of --quick (CPU, pointmass, tiny), by name: (full, quick). Those in FLAGS
# are also command-line flags, and a flag given wins.
DEFAULTS: dict[str, tuple[Any, Any]] = {
    "physics_envs": ("ant,halfcheetah", "pointmass"),
    "physics_num_envs": ("128,1024,4096", "16"),
    "raw_num_envs": ("1024", ""),
    "physics_steps": (100, 20),
    "train_env": ("ant", "pointmass"),
    "train_num_envs": ("128,1024", "8"),
    "ratios": ("0.25,1.0", "0.25"),
    "algos": ("sac,mnse", "sac,mnse"),
    "seeds": ("1,16,4", "1,2"),
    "seeds_num_envs": (128, 8),
    "seeds_ratio": (0.25, 0.25),
    "update_seeds": ("1,16", "1"),
    "update_k": (200, 4),
    "update_variants": ("unroll4,cmdbuf_while,cmdbuf_none,unroll4_cmdbuf_while", "unroll4,cmdbuf_none"),
    "chunk_updates": (2048, 16),
    "hidden": ("256,256", "32,32"),
    "batch_size": (256, 32),
    "buffer_size": (1_000_000, 10_000),
    "episode_length": (1000, 100),
    "compile_env": ("ant", "pointmass"),
    "repeats": (5, 2),
    "budget_s": (480.0, 1e9),
}
FULL = {name: full for name, (full, _) in DEFAULTS.items()}
QUICK = {name: quick for name, (_, quick) in DEFAULTS.items()}
FLAGS = ("algos", "train_num_envs", "ratios", "seeds", "update_seeds", "update_variants", "repeats", "budget_s")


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
        known = name in section_fields(section) if dot and section in CONFIG_SECTIONS else key in TOP_FIELDS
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


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m benchmarks.throughput",
        description=package.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", type=Path, default=Path("results/bench_throughput"), help="output directory")
    p.add_argument("--quick", action="store_true", help="tiny CPU variant on pointmass (defaults in QUICK)")
    p.add_argument("--sections", default=",".join(SECTIONS), help=f"comma list, run in order, of {SECTIONS}")
    p.add_argument("--skip-brax", action="store_true", help="no Brax SAC baseline in the train section")
    p.add_argument("--profile", action="store_true", help="trace one more call of each update/train case")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="TrainConfig override for our programs")
    for name in FLAGS:
        value = FULL[name]
        kind = type(value) if not isinstance(value, str) else str
        p.add_argument("--" + name.replace("_", "-"), type=kind, help=f"default {value!r} (quick {QUICK[name]!r})")
    args = p.parse_args(argv)
    for name, value in (QUICK if args.quick else FULL).items():
        if getattr(args, name, None) is None:
            setattr(args, name, value)
    bad = [s for s in words(args.sections) if s not in SECTIONS]
    if bad:
        raise ValueError(f"--sections {bad} not allowed; allowed: {', '.join(SECTIONS)}")
    for name in words(args.update_variants):
        variant(name)  # unknown names fail here, before any case runs
    return args


# Command-buffer (CUDA graph) command types; XLA's default set leaves WHILE out, so each of the
# `updates_per_vector_step` iterations of the update loop is launched from the host, kernel by kernel.
_CMDBUF_WHILE = "FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE"


@dataclass(frozen=True)
class Variant:
    """A speed variant of our programs: TrainConfig overrides (the same math, other loop structure) and XLA
    compiler options for `Lowered.compile(compiler_options=...)`, measured in the same process as `base`."""

    config: dict[str, Any] = field(default_factory=dict)
    compiler_options: dict[str, Any] = field(default_factory=dict)


VARIANTS: dict[str, Variant] = {
    "base": Variant(),
    "unroll4": Variant(config={"update_unroll": 4}),
    "cmdbuf_while": Variant(compiler_options={"xla_gpu_enable_command_buffer": _CMDBUF_WHILE}),
    "cmdbuf_none": Variant(compiler_options={"xla_gpu_enable_command_buffer": ""}),
    "unroll4_cmdbuf_while": Variant(
        config={"update_unroll": 4}, compiler_options={"xla_gpu_enable_command_buffer": _CMDBUF_WHILE}
    ),
}


def variant(name: str) -> Variant:
    """The variant called `name`; ValueError naming the allowed ones otherwise."""
    if name not in VARIANTS:
        raise ValueError(f"variant {name!r} is not allowed; allowed: {', '.join(VARIANTS)}")
    return VARIANTS[name]
