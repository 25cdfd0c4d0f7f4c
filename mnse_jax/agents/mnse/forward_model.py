"""Learned forward model g(s, a) ~ E[s' | s, a] for MNSE's `mnse.theta_estimator=model` (docs/mnse.md, section 3b).

The theta step needs d s'/d a, which a simulator without gradients does not give; g is an MLP on the (normalized)
observation and the environment action, fit by mean squared error on each replay minibatch with its own Adam.
It predicts the change s' - s, so an untrained g is the "nothing moves" model.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp


class ForwardModel(nn.Module):
    """MLP (s, a) -> predicted next observation s + delta(s, a). (..., obs_dim).

    `dtype` is the layers' compute dtype (parameters stay float32); delta is cast to float32 before it is added.
    """

    obs_dim: int
    hidden: Sequence[int] = (256, 256)
    activation: Callable[[jax.Array], jax.Array] = nn.swish
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        if obs.shape[-1] != self.obs_dim or obs.shape[:-1] != action.shape[:-1]:
            raise ValueError(
                f"obs (..., {self.obs_dim}) and action (..., A) must share batch dims, got "
                f"{obs.shape} and {action.shape}"
            )
        h = jnp.concatenate([obs, action], axis=-1)  # (..., obs_dim + A)
        for width in self.hidden:
            h = self.activation(nn.Dense(width, dtype=self.dtype, param_dtype=jnp.float32)(h))
        delta = nn.Dense(self.obs_dim, dtype=self.dtype, param_dtype=jnp.float32)(h)  # (..., obs_dim)
        return obs + delta.astype(jnp.float32)


def model_loss(
    params: Any,
    apply_fn: Callable[..., jax.Array],
    obs: jax.Array,
    action: jax.Array,
    next_obs: jax.Array,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Mean over the batch of the squared error summed over observation dimensions; (loss, metrics)."""
    err = jnp.sum((apply_fn(params, obs, action) - next_obs) ** 2, axis=-1)  # (B,)
    loss = jnp.mean(err)
    return loss, {"model_mse": loss}
