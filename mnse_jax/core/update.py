"""One generic gradient step, shared by every loss: grad, optimizer update, apply."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import optax

PyTree = Any


def gradient_update(
    loss_fn: Callable[..., tuple[jax.Array, PyTree]], optimizer: optax.GradientTransformation
) -> Callable[..., tuple[PyTree, PyTree, jax.Array, PyTree]]:
    """Wrap `loss_fn(params, *args) -> (loss, aux)` into `step(params, opt_state, *args)`.

    `step` returns `(new_params, new_opt_state, loss, aux)`; the loss is differentiated w.r.t. `params` only.
    """
    grad_fn = jax.value_and_grad(loss_fn, has_aux=True)

    def step(params: PyTree, opt_state: PyTree, *args: Any) -> tuple[PyTree, PyTree, jax.Array, PyTree]:
        (loss, aux), grads = grad_fn(params, *args)
        return (*apply_gradient(optimizer, params, opt_state, grads), loss, aux)

    return step


def apply_gradient(
    optimizer: optax.GradientTransformation, params: PyTree, opt_state: PyTree, grads: PyTree
) -> tuple[PyTree, PyTree]:
    """One optimizer step along `grads` (of a loss to descend): (new_params, new_opt_state)."""
    updates, opt_state = optimizer.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state


def polyak(target: PyTree, online: PyTree, tau: float) -> PyTree:
    """target <- (1 - tau) target + tau online."""
    return jax.tree.map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)


def weighted_mean(x: jax.Array, weights: jax.Array) -> jax.Array:
    """Weighted mean sum(w x) / sum(w) over the batch; 0 if all w = 0."""
    weights = jnp.asarray(weights, x.dtype)
    if weights.shape != x.shape:
        raise ValueError(f"weights must have shape {x.shape}, got {weights.shape}")
    total = jnp.sum(weights)
    return jnp.where(total > 0, jnp.sum(weights * x) / jnp.where(total > 0, total, 1.0), 0.0)
