"""Import ``mujoco.mjx`` without its two "Warp is not installed" lines.

``mujoco.mjx.warp`` (imported by ``mujoco.mjx``, which ``brax`` imports) tries its optional Warp backend and, when
the ``warp`` package is absent, ``print``s to stdout::

    Failed to import warp: No module named 'warp'
    Failed to import mujoco_warp: No module named 'warp'

They are not errors for MJX's JAX backend, which this package uses. ``import_mjx`` imports ``mujoco.mjx`` with
stdout and stderr caught, drops exactly those two lines (``drop_warp_lines``) and writes everything else back;
exceptions propagate unchanged. Any other message (Warp installed but broken, another missing module) still shows.
Only stdlib here: this runs before brax, jax or mujoco are imported by ``mnse_jax.envs``.
"""

from __future__ import annotations

import contextlib
import io
import re
import sys
from collections.abc import Iterator

WARP_ABSENT = re.compile(r"Failed to import (warp|mujoco_warp): No module named 'warp'")
"""A whole line that only says the optional ``warp`` package is not installed."""


def drop_warp_lines(text: str) -> str:
    """``text`` without the lines that fully match ``WARP_ABSENT``; every other line (and its newline) is kept."""
    return "".join(line for line in text.splitlines(keepends=True) if not WARP_ABSENT.fullmatch(line.rstrip("\r\n")))


@contextlib.contextmanager
def warp_lines_dropped() -> Iterator[None]:
    """Catch stdout and stderr inside the block; on exit write them back through ``drop_warp_lines``."""
    out, err = io.StringIO(), io.StringIO()
    real_out, real_err = sys.stdout, sys.stderr
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            yield
    finally:
        real_out.write(drop_warp_lines(out.getvalue()))
        real_err.write(drop_warp_lines(err.getvalue()))


def import_mjx() -> None:
    """Import ``mujoco.mjx`` (once per process) with the Warp-absent lines dropped; a no-op once it is imported."""
    if "mujoco.mjx" in sys.modules:
        return
    with warp_lines_dropped():
        import mujoco.mjx  # noqa: F401
