"""Which action p_inv is fit on (`mnse.inverse_target`), and the conversion of an applied-action p_inv to inner bins.

`stored`: p_inv predicts the M bins of the inner action e (the stored e with `mnse.objective=joint`,
f^{-1}(a_t; theta) with `paper`). With the joint objective those e were paired with next states that older maps
produced, so p_inv fits a mixture of past maps.

`applied`: p_inv predicts the M bins A_j of the applied action a, which the data fix whatever theta does, and is
converted to the inner action's bins E_i through the current map. Read as a density uniform within each a-bin,
p(a | s, s') = P_j / w_a on A_j (w_a = 2 / M), the exact mass of e-bin E_i is

    P(E_i | s, s') = int_{f(E_i)} p(a | s, s') da = sum_j P_j |f(E_i) ∩ A_j| / w_a,

because f is increasing and maps E_i onto the interval [f(c_i), f(c_{i+1})]. The masses sum to 1 over i (the images
f(E_i) tile [-1, 1]) and each log mass is <= 0. Where f(E_i) lies inside one a-bin A_j this is
P_j k_i w_e / w_a (k_i the map's slope there): log P(bin(f(e))) + log k(e) + log(w_e / w_a). docs/mnse.md, section 8.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from mnse_jax.agents.mnse import action_map
from mnse_jax.agents.mnse.inverse_dynamics import bin_edges, bin_index, log_prob

INVERSE_TARGETS = ("stored", "applied")
LogPinvFn = Callable[[jax.Array, jax.Array], jax.Array]  # (logits (B, A, M), e (B, A)) -> (B,)


def transfer_matrix(theta: jax.Array, floor: float, n_bins: int) -> jax.Array:
    """T[d, i, j] = |f(E_i) ∩ A_j| / w_a for the M e-bins E_i and a-bins A_j of [-1, 1]. (A, M, M), rows sum to the
    e-bin's image width over w_a, columns to 1."""
    c = bin_edges(n_bins)  # (M + 1,)
    images = action_map.forward(theta, jnp.broadcast_to(c[:, None], (n_bins + 1, theta.shape[0])), floor).T  # (A, M+1)
    lo = jnp.maximum(images[:, :-1, None], c[None, None, :-1])  # (A, M, M): max of the two lower ends
    hi = jnp.minimum(images[:, 1:, None], c[None, None, 1:])
    return jnp.maximum(hi - lo, 0.0) / (2.0 / n_bins)


def inner_log_prob_from_applied(logits: jax.Array, e: jax.Array, transfer: jax.Array) -> jax.Array:
    """log P(bin(e) | s, s') = sum_d log sum_j softmax(logits_d)_j T[d, bin(e_d), j] from a-bin logits. (B,).

    logits (B, A, M) over the applied action's bins, e (B, A), transfer (A, M, M) from `transfer_matrix`.
    """
    n_bins = logits.shape[-1]
    hit = bin_index(e, n_bins)[..., None] == jnp.arange(n_bins)  # (B, A, M) one-hot of e's bin
    row = jnp.sum(jnp.where(hit[..., None], transfer, 0.0), axis=-2)  # (B, A, M): T[d, bin(e_d), :]
    safe = jnp.where(row > 0, row, 1.0)
    terms = jnp.where(row > 0, jax.nn.log_softmax(logits, axis=-1) + jnp.log(safe), -jnp.inf)
    return jnp.sum(jax.nn.logsumexp(terms, axis=-1), axis=-1)


def make_log_pinv(target: str, theta: jax.Array, floor: float, n_bins: int) -> LogPinvFn:
    """(logits, e) -> log p_inv(e | s, s') (B,) for the target; `applied` converts with the map `theta` held fixed."""
    if target not in INVERSE_TARGETS:
        raise ValueError(f"inverse target must be one of {INVERSE_TARGETS}, got {target!r}")
    if target == "stored":
        return log_prob
    transfer = jax.lax.stop_gradient(transfer_matrix(theta, floor, n_bins))
    return lambda logits, e: inner_log_prob_from_applied(logits, e, transfer)


def lag_metrics(log_pinv: LogPinvFn, logits: jax.Array, e_stored: jax.Array, e_current: jax.Array) -> dict:
    """How far p_inv's fit is behind the map: its NLL of the stored inner actions and of f_theta^{-1}(a_t) under the
    current map, and the difference (current - stored; > 0: the fit explains the old maps' e better)."""
    stored, current = -jnp.mean(log_pinv(logits, e_stored)), -jnp.mean(log_pinv(logits, e_current))
    return {"inv_nll_stored_e": stored, "inv_nll_current_e": current, "inv_lag": current - stored}
