"""Meta-World v3 manipulation tasks on MJX's Warp backend (the paper's table 2): pick-place, hammer, door-open,
assembly. Needs the ``metaworld`` extra (``pip install -e ".[metaworld]"``, which brings ``warp-lang``)."""

from __future__ import annotations

from mnse_jax.envs.metaworld.task import Task
from mnse_jax.envs.metaworld.tasks import ASSEMBLY, DOOR_OPEN, HAMMER, PICK_PLACE

TASKS: dict[str, Task] = {t.name: t for t in (PICK_PLACE, HAMMER, DOOR_OPEN, ASSEMBLY)}


def require_warp(name: str) -> None:
    """A one-line ``ValueError`` when ``warp`` (MJX's Warp backend) is not installed."""
    try:
        import warp
    except ImportError:  # also when sys.modules["warp"] is None
        raise ValueError(
            f'env={name!r} runs on the Warp backend of MJX, which needs warp-lang: pip install -e ".[metaworld]"'
        ) from None
    warp.config.log_level = warp.LOG_WARNING  # no start-up banner and per-kernel load lines; warnings still show


def make_sawyer(name: str, max_worlds: int = 16384):
    """The bare Meta-World env ``name`` (a ``SawyerEnv``); ``max_worlds`` sizes Warp's shared contact buffer."""
    if name not in TASKS:
        raise ValueError(f"env={name!r} is not a Meta-World task; allowed: {', '.join(TASKS)}")
    require_warp(name)
    from mnse_jax.envs.metaworld.sawyer import SawyerEnv

    return SawyerEnv(TASKS[name], max_worlds=max_worlds)


__all__ = ["TASKS", "Task", "make_sawyer", "require_warp"]
