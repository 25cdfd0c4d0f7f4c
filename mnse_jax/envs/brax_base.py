"""Brax's env types, imported after `mujoco.mjx` so that its "Failed to import warp" lines are dropped
(`envs.warp_messages`): every module of `envs` that builds on Brax imports them from here."""

from mnse_jax.envs.warp_messages import import_mjx

import_mjx()

from brax.envs.base import Env, State, Wrapper  # noqa: E402

__all__ = ["Env", "State", "Wrapper"]
