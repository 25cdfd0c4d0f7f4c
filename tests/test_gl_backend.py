"""`mnse_jax.host.gl_backend`: MUJOCO_GL=egl on Linux where unset, a user's choice kept, other systems untouched;
and `import mnse_jax` makes that choice before mujoco is imported (a fresh interpreter, no MUJOCO_GL)."""

from __future__ import annotations

import os
import subprocess
import sys

from mnse_jax.host.gl_backend import choose_gl_backend


def test_egl_on_linux_where_unset_and_a_set_value_kept() -> None:
    env: dict[str, str] = {}
    assert choose_gl_backend(env, "linux") == "egl" and env == {"MUJOCO_GL": "egl"}
    env = {"MUJOCO_GL": ""}
    assert choose_gl_backend(env, "linux") == "egl"
    env = {"MUJOCO_GL": "osmesa"}
    assert choose_gl_backend(env, "linux") == "osmesa" and env == {"MUJOCO_GL": "osmesa"}
    for platform in ("darwin", "win32"):
        env = {}
        assert choose_gl_backend(env, platform) is None and env == {}


def test_import_mnse_jax_sets_the_backend_before_mujoco_reads_it() -> None:
    code = "import sys, os\nimport mnse_jax, mujoco\nprint(os.environ.get('MUJOCO_GL'), mujoco.GLContext.__module__)"
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["egl", "mujoco.egl"], proc.stdout
