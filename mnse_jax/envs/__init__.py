"""Environments for MNSE: nonlinear actuators, auto-reset with final_obs, toy envs and the env registry."""

from mnse_jax.envs.warp_messages import import_mjx

import_mjx()  # before brax imports mujoco.mjx: without its "Failed to import warp" lines

from brax.envs.base import Env, State  # noqa: E402

from mnse_jax.envs import registry  # noqa: E402
from mnse_jax.envs.actuators import (  # noqa: E402
    ACTUATORS,
    ActuatorWrapper,
    apply_actuator,
    deadzone,
    redundant_mask,
    saturation,
)
from mnse_jax.envs.onestep import OneStep  # noqa: E402
from mnse_jax.envs.pointmass import PointMass, PointMassState  # noqa: E402
from mnse_jax.envs.registry import (  # noqa: E402
    ENV_NAMES,
    ENVS,
    PHYSICS_ENVS,
    EnvSpec,
    make,
    make_pair,
    resolve_actuator,
    spec,
    traced,
)
from mnse_jax.envs.wrappers import AutoResetWrapper, EpisodeWrapper, TracedOnce  # noqa: E402

__all__ = [
    "ACTUATORS",
    "ENVS",
    "ENV_NAMES",
    "PHYSICS_ENVS",
    "ActuatorWrapper",
    "AutoResetWrapper",
    "Env",
    "EnvSpec",
    "EpisodeWrapper",
    "OneStep",
    "PointMass",
    "PointMassState",
    "State",
    "TracedOnce",
    "apply_actuator",
    "deadzone",
    "make",
    "make_pair",
    "redundant_mask",
    "registry",
    "resolve_actuator",
    "saturation",
    "spec",
    "traced",
]
