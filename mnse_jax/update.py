"""One generic gradient step, shared by every loss: grad, optimizer update, apply; and a shared forward pass."""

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
    """One optimizer step from given gradients: (new params, new optimizer state)."""
    updates, opt_state = optimizer.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state


def shared_forward(
    apply: Callable[[PyTree, jax.Array], PyTree], params: PyTree, fixed: jax.Array, trained: jax.Array
) -> tuple[PyTree, PyTree, Callable[[PyTree], PyTree]]:
    """`apply` on both inputs in one call: one batched forward instead of two.

    Returns (output on `fixed`, held fixed by stop_gradient; output on `trained`; `pullback(cotangent)`, the
    gradient w.r.t. `params` of a loss on the second output given that loss's gradient w.r.t. it). SAC uses it for
    the policy at s' (critic target) and at s (actor loss): both read the same parameters in one update.
    """
    n = fixed.shape[0]
    out, vjp = jax.vjp(lambda p: apply(p, jnp.concatenate([fixed, trained])), params)
    first = jax.tree.map(lambda x: jax.lax.stop_gradient(x[:n]), out)
    second = jax.tree.map(lambda x: x[n:], out)

    def pullback(cotangent: PyTree) -> PyTree:
        return vjp(jax.tree.map(lambda g: jnp.concatenate([jnp.zeros((n, *g.shape[1:]), g.dtype), g]), cotangent))[0]

    return first, second, pullback


def polyak(target: PyTree, online: PyTree, tau: float) -> PyTree:
    """target <- (1 - tau) target + tau online."""
    return jax.tree.map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)
