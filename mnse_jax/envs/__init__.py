"""Environments for MNSE: nonlinear actuators, auto-reset with final_obs, toy envs and the env registry.

The names below are imported on first use (PEP 562), so that reading the registry or the actuator kinds
(`envs.registry`, `envs.actuators`, as the configuration does) imports no Brax; `make` and the env classes do.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "Env": "brax_base",
    "State": "brax_base",
    "ACTUATORS": "actuators",
    "apply_actuator": "actuators",
    "deadzone": "actuators",
    "redundant_mask": "actuators",
    "saturation": "actuators",
    "ActuatorWrapper": "action_wrappers",
    "OneStep": "onestep",
    "PointMass": "pointmass",
    "PointMassState": "pointmass",
    "ENV_NAMES": "registry",
    "ENVS": "registry",
    "PHYSICS_ENVS": "registry",
    "EnvSpec": "registry",
    "resolve_actuator": "registry",
    "make": "build",
    "make_pair": "build",
    "spec": "build",
    "traced": "build",
    "AutoResetWrapper": "wrappers",
    "EpisodeWrapper": "wrappers",
    "TracedOnce": "wrappers",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'mnse_jax.envs' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"mnse_jax.envs.{_WHERE[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_WHERE})
