"""PointMass: a 2-D point mass pushed toward a random goal; pure JAX, compiles in about a second on CPU.

State: position p, velocity v (both 2-D) and a goal g, all in ``pipeline_state`` (a ``PointMassState``).
Dynamics (semi-implicit Euler, unit mass, dt = 0.1, linear damping c = 1, max force F = 2)::

    f  = F * clip(a, -1, 1)
    v' = v + dt * (f - c * v)
    p' = p + dt * v'

Reset: p ~ U[-1, 1]^2, v = 0, g ~ U[-1.5, 1.5]^2. Observation (6,): [p, v, g - p].
Reward: ``exp(-|p' - g|)`` in (0, 1]. It is dense and positive on purpose: with the naive ``-|p' - g|``
leaving the arena (termination) would end the stream of negative rewards, so crashing out would pay.
Termination (done = 1): ``|p'|_inf > 2`` (outside the arena); the reward of that step is still given.

Measured returns, episode_length = 100, no actuator nonlinearity, 1024 episodes (reproduced by
``tests/test_envs.py::test_pointmass_random_vs_controller``; see ``docs/environments.md``):

* uniform random actions in [-1, 1]^2: mean 26.5, std 16.0 (24% of episodes leave the arena)
* zero action (stand still):           mean 30.9, std 18.2
* PD controller ``a = clip(4 (g - p) - 1.6 v, -1, 1)``: mean 93.1, std 3.4 (the optimum is < 100
  because the mass needs a few steps to reach the goal)

A mean evaluation return of 70 is a clear "learned" threshold. A minimal SAC (1 env, batch 256, 2x128
MLPs, one update per step, 1000 random warm-up steps) reached 72 after 7.5k and 79 after 10k env steps.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from mnse_jax.envs.brax_base import Env, State


@struct.dataclass
class PointMassState:
    """Physical state of the point mass: position, velocity and goal, each (2,)."""

    pos: jax.Array  # (2,)
    vel: jax.Array  # (2,)
    goal: jax.Array  # (2,)


class PointMass(Env):
    """2-D point mass reaching a random goal; see the module docstring for dynamics and returns."""

    def __init__(
        self,
        dt: float = 0.1,
        damping: float = 1.0,
        max_force: float = 2.0,
        arena: float = 2.0,
        start_range: float = 1.0,
        goal_range: float = 1.5,
    ) -> None:
        for name, value in (("dt", dt), ("max_force", max_force), ("arena", arena)):
            if not value > 0:
                raise ValueError(f"{name}={value!r} must be > 0")
        if damping < 0:
            raise ValueError(f"damping={damping!r} must be >= 0")
        if not 0 <= start_range < arena or not 0 <= goal_range < arena:
            raise ValueError(
                f"start_range={start_range!r} and goal_range={goal_range!r} must lie in [0, arena={arena!r})"
            )
        self.dt = dt
        self.damping = damping
        self.max_force = max_force
        self.arena = arena
        self.start_range = start_range
        self.goal_range = goal_range

    @property
    def observation_size(self) -> int:
        """Observation [pos, vel, goal - pos] has 6 entries."""
        return 6

    @property
    def action_size(self) -> int:
        """Action is a 2-D force in [-1, 1]^2."""
        return 2

    @property
    def backend(self) -> str:
        """No physics engine: plain JAX."""
        return "jax"

    def _obs(self, ps: PointMassState) -> jax.Array:
        return jnp.concatenate([ps.pos, ps.vel, ps.goal - ps.pos])  # (6,)

    def reset(self, rng: jax.Array) -> State:
        """Sample start position and goal; zero velocity."""
        k_pos, k_goal = jax.random.split(rng)
        pos = jax.random.uniform(k_pos, (2,), minval=-self.start_range, maxval=self.start_range)
        goal = jax.random.uniform(k_goal, (2,), minval=-self.goal_range, maxval=self.goal_range)
        ps = PointMassState(pos=pos, vel=jnp.zeros(2), goal=goal)
        zero = jnp.zeros(())
        metrics = {"distance": jnp.linalg.norm(goal - pos)}
        return State(pipeline_state=ps, obs=self._obs(ps), reward=zero, done=zero, metrics=metrics)

    def step(self, state: State, action: jax.Array) -> State:
        """One Euler step; reward exp(-distance); done when the mass leaves the arena."""
        ps: PointMassState = state.pipeline_state
        force = self.max_force * jnp.clip(action, -1.0, 1.0)  # (2,)
        vel = ps.vel + self.dt * (force - self.damping * ps.vel)  # (2,)
        pos = ps.pos + self.dt * vel  # (2,)
        nps = ps.replace(pos=pos, vel=vel)
        dist = jnp.linalg.norm(ps.goal - pos)
        reward = jnp.exp(-dist)
        done = (jnp.max(jnp.abs(pos)) > self.arena).astype(jnp.float32)
        metrics = {**state.metrics, "distance": dist}
        return state.replace(pipeline_state=nps, obs=self._obs(nps), reward=reward, done=done, metrics=metrics)
