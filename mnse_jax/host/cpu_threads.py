"""One XLA:CPU worker thread where the physics runs on the CPU: jaxlib 0.10's batched LAPACK kernels can deadlock more.

jaxlib 0.10.0 to 0.11.0 split a batched LAPACK call (the per-world `cho_factor` of MJX's Newton solver, and
`cho_solve`'s triangular solves) into chunks that it schedules on XLA's intra-op thread pool, and then waits for them
on a thread of that same pool. When every pool thread is such a waiting kernel, no thread is left to run the chunks:
the compiled program never returns (a 2-core CPU hung at its first evaluation, where 2048 MJX copies are stepped at
once). With one thread in the pool, jaxlib runs the whole batch inline (`GetLapackBatchChunkSize` returns the batch
when the pool has one thread), so the deadlock cannot happen. XLA sizes that pool, once, when JAX creates its CPU
client, from the `PJRT_NPROC` environment variable (else the CPU affinity). `limit_cpu_pool` sets `PJRT_NPROC=1`
before that, on a host whose physics will run on the CPU, with an affected jaxlib; the programs, and so the physics,
are the ones XLA compiles anyway (the same Newton solver as on a GPU). Its cost is XLA's other intra-op parallelism:
measured by benchmarks/cpu_threads.py and benchmarks/cpu_deadlock_stress.py.

A `PJRT_NPROC` (or `NPROC`) already in the environment is left alone: `PJRT_NPROC=2` restores XLA's default on a
2-core host, with the risk above. With several CPU devices (`--xla_force_host_platform_device_count=N`), XLA's pool
has at least N threads whatever `PJRT_NPROC` says; the stall watchdog (`stall_timeout_s`) still ends such a run.
"""

from __future__ import annotations

import os
import sys
from collections.abc import MutableMapping
from importlib import metadata
from pathlib import Path

__all__ = ["ENV", "accelerator_expected", "cpu_pool_limited", "lapack_fans_out", "limit_cpu_pool", "warn_if_unlimited"]

ENV = "PJRT_NPROC"
_USER_ENVS = (ENV, "NPROC")  # what XLA reads, in this order
_ACCELERATOR_PLUGINS = ("jax-cuda12-plugin", "jax-cuda13-plugin", "jax-rocm60-plugin", "jax-rocm7-plugin", "libtpu")
_DEVICE_NODES = ("/dev/nvidiactl", "/dev/kfd", "/dev/accel0", "/dev/vfio/0")


def accelerator_expected(environ: MutableMapping[str, str] | None = None) -> bool:
    """Whether JAX will pick a GPU or TPU backend here, decided without starting JAX (which would be too late).

    `JAX_PLATFORMS` decides when set (its first platform); otherwise an accelerator plugin must be installed and a
    device node present (an installed CUDA plugin on a machine without a GPU falls back to the CPU).
    """
    env = os.environ if environ is None else environ
    platforms = env.get("JAX_PLATFORMS", "").strip().lower()
    if platforms:
        return platforms.split(",")[0].strip() not in ("cpu", "")
    installed = False
    for name in _ACCELERATOR_PLUGINS:
        try:
            metadata.version(name)
            installed = True
            break
        except metadata.PackageNotFoundError:
            continue
    return installed and any(Path(node).exists() for node in _DEVICE_NODES)


def lapack_fans_out(version: str | None = None) -> bool:
    """Whether this jaxlib (default: the installed one) splits batched LAPACK calls over XLA's pool.

    jaxlib 0.10.0 started to; upstream turned it off for open-source builds after 0.11.0 ("Don't try to parallelize
    LAPACK kernels in opensource builds"), so 0.11.1 and later run the batch inline. Unknown: assumed to.
    """
    if version is None:
        try:
            version = metadata.version("jaxlib")
        except metadata.PackageNotFoundError:
            return True
    parts = []
    for piece in version.split(".")[:3]:
        digits = "".join(c for c in piece if c.isdigit()) if piece[:1].isdigit() else ""
        if not digits:
            break
        parts.append(int(digits))
    release = tuple(parts + [0] * (3 - len(parts)))
    return not parts or _FANOUT[0] <= release < _FANOUT[1]


_FANOUT = ((0, 10, 0), (0, 11, 1))  # the jaxlib releases whose batched LAPACK kernels wait on XLA's pool


def _backends_started() -> bool:
    bridge = sys.modules.get("jax._src.xla_bridge")
    return bool(bridge is not None and bridge.backends_are_initialized())


def limit_cpu_pool(environ: MutableMapping[str, str] | None = None) -> str:
    """Set `PJRT_NPROC=1` if JAX's CPU backend is not started yet, none is set and no accelerator is expected.

    Returns what happened: "set", "user" (the environment already sets the pool size), "accelerator" (the physics
    will not run on the CPU), "unaffected" (a jaxlib that runs LAPACK batches inline: `lapack_fans_out`) or "late"
    (JAX's backends already exist: the pool keeps its size). Cheap and idempotent: `import mnse_jax` calls it, and
    `training.run` again before anything touches a device.
    """
    env = os.environ if environ is None else environ
    if any(name in env for name in _USER_ENVS):
        return "user"
    if not lapack_fans_out():
        return "unaffected"
    if _backends_started():
        return "late"
    if accelerator_expected(env):
        return "accelerator"
    env[ENV] = "1"
    return "set"


def cpu_pool_limited(environ: MutableMapping[str, str] | None = None) -> bool:
    """Whether XLA's CPU pool has (or will have) one thread, as far as the environment says."""
    env = os.environ if environ is None else environ
    for name in _USER_ENVS:
        if name in env:
            return env[name].strip() == "1"
    return False


_WARNED: list[bool] = []


def warn_if_unlimited(*, physics: bool) -> None:
    """Limit the pool if still possible; else one warning per process if MuJoCo physics may run on a larger one."""
    if limit_cpu_pool() != "late" or cpu_pool_limited() or not physics or _WARNED or not lapack_fans_out():
        return
    import jax

    if jax.default_backend() == "cpu":
        _WARNED.append(True)
        print(
            "warning: JAX's CPU backend started before mnse_jax could give XLA one thread (PJRT_NPROC=1): MuJoCo "
            "physics on the CPU can then deadlock in jaxlib's batched LAPACK kernels; import mnse_jax before using "
            "jax, or set PJRT_NPROC=1 (docs/failures.md)",
            file=sys.stderr,
        )
