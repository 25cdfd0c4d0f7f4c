"""Named speed variants of our training program, measured against each other by the throughput benchmark.

A variant is a set of TrainConfig overrides (the same math, other loop structure) plus XLA compiler options passed
to `Lowered.compile(compiler_options=...)`, so every variant runs in the same process, on the same device, as the
baseline it is compared with. `pick` names the fastest variant of the update section if it beats `base` by a margin.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

# Command-buffer (CUDA graph) command types; XLA's default set leaves WHILE out, so each of the
# `updates_per_vector_step` iterations of the update loop is launched from the host, kernel by kernel.
_CMDBUF_WHILE = "FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE"


@dataclass(frozen=True)
class Variant:
    """TrainConfig overrides and XLA compiler options of one speed variant."""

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


def pick(update_cases: dict[str, Any], algo: str = "sac", seeds: int = 1, margin: float = 0.05) -> str | None:
    """The variant with the lowest ms/update for (algo, seeds) if it is `margin` faster than base, else None.

    Case names are `<algo>/seeds<n>` for base and `<algo>/seeds<n>/<variant>` for the others.
    """
    prefix = f"{algo}/seeds{seeds}"
    base = update_cases.get(prefix, {}).get("ms_per_update")
    if base is None:
        return None
    timed = {
        name.split("/")[-1]: case["ms_per_update"]
        for name, case in update_cases.items()
        if name.startswith(prefix + "/") and case.get("ms_per_update") is not None
    }
    if not timed:
        return None
    best = min(timed, key=timed.__getitem__)
    return best if timed[best] <= (1.0 - margin) * base else None
