"""Frames of a rollout: MuJoCo's own offscreen renderer for the physics envs, a 2-D drawing for the toy envs, a side
panel with the step, the return so far and the actuator's saturated (redundant) share; the video file.

Offscreen rendering needs an OpenGL backend chosen before mujoco is imported: `import mnse_jax` sets `MUJOCO_GL=egl`
on Linux when nothing is set (Mesa's software EGL on a machine without a GPU: Debian's libegl1 and libegl-mesa0;
mnse_jax/host/gl_backend.py). A backend that cannot open a context is one line (`RenderError`), not a traceback.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from mnse_jax.config import ConfigError
from mnse_jax.policy.rollout import Episodes

PANEL = 200  # width of the text panel beside a frame, pixels
BACKGROUND = (245, 245, 240)


class RenderError(ConfigError):
    """MuJoCo's renderer cannot open an OpenGL context with this machine's `MUJOCO_GL` backend."""


def _renderer(model: Any, size: tuple[int, int]) -> Any:
    """`mujoco.Renderer` of `size` (width, height); RenderError (one line) where no OpenGL context opens."""
    import os

    import mujoco

    try:
        return mujoco.Renderer(model, height=size[1], width=size[0])
    except Exception as err:  # mujoco.FatalError, ImportError of a backend, GLFW's and EGL's errors
        first = (str(err).strip().splitlines() or [type(err).__name__])[0][:160]
        backend = os.environ.get("MUJOCO_GL", "")
        raise RenderError(
            f"MUJOCO_GL={backend!r}: MuJoCo cannot open an OpenGL context ({first}); allowed: MUJOCO_GL=egl "
            "(libegl1 and libegl-mesa0 without a GPU), osmesa (libosmesa6), or glfw with a display"
        ) from err


def mj_model(env: Any) -> Any | None:
    """The `mujoco.MjModel` of a physics env stack (None for the toy envs)."""
    from mnse_jax.envs import traced

    base = traced(env).env
    sys = getattr(base, "sys", None)
    return getattr(sys, "mj_model", None) or getattr(base, "mj_model", None)


def _mujoco_frames(
    model: Any, states: dict[str, np.ndarray], i: int, n: int, size: tuple[int, int], shadows: bool = False
) -> Iterator:
    """Episode i's first n states rendered by MuJoCo (the env's "track" camera if it has one); shadows and
    reflections only if asked (on Mesa's software renderer they make a frame much slower: docs/performance.md)."""
    import mujoco

    model = _copy_with_body_pos(model, states, i)
    data = mujoco.MjData(model)
    camera = "track" if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "track") >= 0 else -1
    with _renderer(model, size) as renderer:
        for t in range(n):
            data.qpos[:] = states["qpos"][t, i]
            if "mocap_pos" in states:
                data.mocap_pos[:], data.mocap_quat[:] = states["mocap_pos"][t, i], states["mocap_quat"][t, i]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = shadows
            yield renderer.render()


def _copy_with_body_pos(model: Any, states: dict[str, np.ndarray], i: int) -> Any:
    """The model with the episode's body positions (Meta-World resets move some bodies), else the model itself."""
    if "body_pos" not in states:
        return model
    import copy

    model = copy.copy(model)
    model.body_pos[:] = states["body_pos"][0, i]
    return model


def _toy_frames(states: dict[str, np.ndarray], i: int, n: int, size: tuple[int, int]) -> Iterator[np.ndarray]:
    """PointMass: the arena, the goal, the trail and the mass; OneStep: the action axis and s' = max(a, 0)."""
    w, h = size
    for t in range(n):
        img = Image.new("RGB", size, BACKGROUND)
        draw = ImageDraw.Draw(img)
        if "pos" in states:  # arena [-2, 2]^2
            scale = min(w, h) / 4.4
            to_px = lambda p, scale=scale: (w / 2 + p[0] * scale, h / 2 - p[1] * scale)
            draw.rectangle([to_px((-2, 2)), to_px((2, -2))], outline=(80, 80, 80), width=2)
            gx, gy = to_px(states["goal"][t, i])
            draw.ellipse([gx - 8, gy - 8, gx + 8, gy + 8], outline=(200, 40, 40), width=3)
            trail = [to_px(states["pos"][s, i]) for s in range(t + 1)]
            if len(trail) > 1:
                draw.line(trail, fill=(90, 140, 220), width=2)
            x, y = trail[-1]
            draw.ellipse([x - 7, y - 7, x + 7, y + 7], fill=(20, 60, 160))
        else:  # OneStep: the state s (0 at reset, max(a, 0) after the step) on [-1, 1]
            y, left, right = h / 2, w * 0.1, w * 0.9
            draw.line([(left, y), (right, y)], fill=(80, 80, 80), width=2)
            for v in (-1.0, 0.0, 1.0):
                x = left + (v + 1) / 2 * (right - left)
                draw.line([(x, y - 6), (x, y + 6)], fill=(80, 80, 80), width=2)
            s = float(states["obs"][t, i, 0])
            x = left + (s + 1) / 2 * (right - left)
            draw.ellipse([x - 9, y - 9, x + 9, y + 9], fill=(20, 60, 160))
        yield np.asarray(img)


def _panel(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """The frame with a text panel on its right."""
    h, w = frame.shape[:2]
    img = Image.new("RGB", (w + PANEL, h), BACKGROUND)
    img.paste(Image.fromarray(frame[..., :3]), (0, 0))
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default(size=14)
    for k, line in enumerate(lines):
        draw.text((w + 10, 10 + 20 * k), line, fill=(20, 20, 20), font=font)
    return np.asarray(img)


def frames(
    episodes: Episodes, title: str, *, size: tuple[int, int] = (320, 240), every: int = 1, shadows: bool = False
) -> Iterator[np.ndarray]:
    """Every `every`-th state of every episode (reset state first, up to the step that ends it), with the panel."""
    model = mj_model(episodes.env)
    states = episodes.states
    for i in range(episodes.returns.shape[0]):
        n = int(episodes.lengths[i]) + 1  # the reset state and the state after every step
        if model is not None:
            pictures = _mujoco_frames(model, states, i, n, size, shadows)
        else:
            pictures = _toy_frames(states, i, n, size)
        for t, picture in enumerate(pictures):
            if t % every and t != n - 1:
                continue
            ret = float(np.sum(episodes.rewards[:t, i]))
            share = float(episodes.redundant[t - 1, i]) if t else 0.0
            lines = [title, f"episode {i}", f"step {t} / {n - 1}", f"return {ret:.1f}", f"saturated {100 * share:.0f}%"]
            yield _panel(picture, lines)


def write_video(images: list[np.ndarray], path: Path, fps: float) -> Path:
    """An MP4 (H.264, through the ffmpeg binary that imageio-ffmpeg, a dependency, ships) at `fps` frames per second
    or, where imageio-ffmpeg is missing, a GIF; the path written."""
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        path = path.with_suffix(".gif")
        pictures = [Image.fromarray(f) for f in images]
        pictures[0].save(path, save_all=True, append_images=pictures[1:], duration=1000 / fps, loop=0)
        return path
    path = path.with_suffix(".mp4")
    h, w = images[0].shape[:2]
    pad = lambda f: np.pad(f, ((0, -h % 16), (0, -w % 16), (0, 0)), constant_values=245)  # H.264 wants 16 px blocks
    with warnings.catch_warnings():  # JAX's os.fork() warning: imageio-ffmpeg starts ffmpeg, which execs at once
        warnings.filterwarnings("ignore", r"os\.fork\(\) was called", RuntimeWarning)
        with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=16) as writer:
            for f in images:
                writer.append_data(pad(f))
    return path
