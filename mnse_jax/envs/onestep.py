"""OneStep: the paper's toy one-step MDP (section 4.1) with transition s' = max(a, 0).

* observation: 1-D; every episode starts at s = [0.0];
* action: a in [-1, 1] (1-D; values outside are clipped);
* transition: s' = [max(a, 0)], so every a <= 0 is redundant (all lead to s' = 0);
* reward: always 0.0, so only the entropy bonus drives learning. Policy entropy is blind to the
  redundancy (it is the same for any mean of a Gaussian), while next-state entropy rewards moving the
  mean of the action distribution above zero (paper Eq. 4);
* termination: done = 1 after the single step. Under ``AutoResetWrapper`` the step output's ``obs`` is
  the reset obs [0.0] and ``info["final_obs"]`` holds [max(a, 0)].

The state is fully described by the observation, so ``pipeline_state`` is None.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mnse_jax.envs.brax_base import Env, State


class OneStep(Env):
    """One-step MDP s' = max(a, 0), zero reward, always done after one step."""

    @property
    def observation_size(self) -> int:
        """Observation is the scalar state, shape (1,)."""
        return 1

    @property
    def action_size(self) -> int:
        """Action is a scalar in [-1, 1], shape (1,)."""
        return 1

    @property
    def backend(self) -> str:
        """No physics engine: plain JAX."""
        return "jax"

    def reset(self, rng: jax.Array) -> State:
        """Deterministic start s = [0.0]; ``rng`` is unused."""
        del rng
        zero = jnp.zeros(())
        return State(pipeline_state=None, obs=jnp.zeros(1), reward=zero, done=zero, metrics={})

    def step(self, state: State, action: jax.Array) -> State:
        """s' = max(clip(a, -1, 1), 0); reward 0; done 1."""
        next_obs = jnp.maximum(jnp.clip(jnp.reshape(action, (1,)), -1.0, 1.0), 0.0)  # (1,)
        return state.replace(obs=next_obs, reward=jnp.zeros(()), done=jnp.ones(()))
