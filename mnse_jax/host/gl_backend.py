"""MuJoCo's OpenGL backend for offscreen rendering, chosen before mujoco is imported.

MuJoCo reads `MUJOCO_GL` once, when `mujoco` is first imported, and `import mnse_jax` imports it (through Brax). On
Linux its default is GLFW, which needs a display; `mnse_jax` sets `MUJOCO_GL=egl` there when the variable is unset,
so `python -m mnse_jax.play` and `mnse_jax.policy.render` draw without a display (EGL: the GPU driver's, or Mesa's
software renderer on a machine without a GPU, Debian's libegl1 and libegl-mesa0). A value the user set is kept
(`MUJOCO_GL=osmesa`, `MUJOCO_GL=glfw` with a display); macOS and Windows keep MuJoCo's own default.
"""

from __future__ import annotations

import os
import sys

GL_VARIABLE = "MUJOCO_GL"


def choose_gl_backend(environ: dict[str, str] | os._Environ = os.environ, platform: str = sys.platform) -> str | None:
    """Set `MUJOCO_GL=egl` in `environ` on Linux where it is unset; the value in force afterwards (None: unset)."""
    if platform.startswith("linux") and not environ.get(GL_VARIABLE):
        environ[GL_VARIABLE] = "egl"
    return environ.get(GL_VARIABLE)
