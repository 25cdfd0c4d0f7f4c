"""Random minibatches for the agents' update tests (imported by test modules as `from batches import random_batch`)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from mnse_jax.core.types import Transition


def random_batch(n: int, obs: int, act: int, seed: int = 1, inner: bool = True) -> Transition:
    """Normal observations and next observations, applied (and, with `inner`, inner) actions uniform in
    [-0.9, 0.9], zero reward, discount 1. (n, obs) / (n, act) arrays; `extras["e"]` is the inner action."""
    rng = np.random.default_rng(seed)
    observations = jnp.asarray(rng.normal(size=(n, obs)), jnp.float32)
    action = jnp.asarray(rng.uniform(-0.9, 0.9, size=(n, act)), jnp.float32)
    next_obs = jnp.asarray(rng.normal(size=(n, obs)), jnp.float32)
    extras = {"e": jnp.asarray(rng.uniform(-0.9, 0.9, size=(n, act)), jnp.float32)} if inner else {}
    return Transition(
        obs=observations, action=action, reward=jnp.zeros(n), discount=jnp.ones(n), next_obs=next_obs, extras=extras
    )
