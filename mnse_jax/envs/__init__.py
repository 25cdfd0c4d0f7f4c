"""Environments for MNSE: nonlinear actuators, auto-reset with final_obs, toy envs and a registry."""

import contextlib
import io

# mujoco.mjx prints "Failed to import warp" on import when its optional Warp backend is absent; we use the JAX
# backend, so keep that line out of every command's output.
with contextlib.redirect_stdout(io.StringIO()):
    import mujoco.mjx  # noqa: F401

from mnse_jax.envs.actuators import (
    ACTUATORS,
    ActuatorWrapper,
    apply_actuator,
    deadzone,
    redundant_mask,
    saturation,
)
from mnse_jax.envs.onestep import OneStep
from mnse_jax.envs.pointmass import PointMass, PointMassState
from mnse_jax.envs.registry import DEFAULT_ACTUATOR, ENV_NAMES, make, make_pair, spec, traced
from mnse_jax.envs.wrappers import AutoResetWrapper, EpisodeWrapper, TracedOnce

__all__ = [
    "ACTUATORS",
    "DEFAULT_ACTUATOR",
    "ENV_NAMES",
    "ActuatorWrapper",
    "AutoResetWrapper",
    "EpisodeWrapper",
    "OneStep",
    "PointMass",
    "PointMassState",
    "TracedOnce",
    "apply_actuator",
    "deadzone",
    "make",
    "make_pair",
    "redundant_mask",
    "saturation",
    "spec",
    "traced",
]
