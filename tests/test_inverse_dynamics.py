"""Tests for the binned inverse dynamics: bin edges, log-mass, masked NLL, and MLE on synthetic data."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mnse_jax.agents.mnse import inverse_dynamics as inv
from mnse_jax.agents.mnse.losses import inverse_dynamics_loss


@pytest.mark.parametrize("n_bins", [20, 7])
@pytest.mark.parametrize("jit", [False, True])
def test_bin_index_edges(n_bins: int, jit: bool) -> None:
    fn = jax.jit(inv.bin_index, static_argnums=1) if jit else inv.bin_index
    edges = (-1.0 + 2.0 * np.arange(n_bins + 1) / n_bins).astype(np.float32)  # nearest float32 to the edge
    below = np.nextafter(edges[1:-1], np.float32(-2.0))  # one ulp below each interior edge
    below[edges[1:-1] == 0] = -1e-30  # the ulp below 0 is denormal, which XLA on CPU flushes to 0
    e = np.concatenate([[-1.0, 1.0, -1.5, 3.0], edges[1:-1], below]).astype(np.float32)
    idx = np.asarray(fn(jnp.asarray(e)[:, None], n_bins))[:, 0]
    interior = np.arange(1, n_bins)
    expect = np.concatenate([[0, n_bins - 1, 0, n_bins - 1], interior, interior - 1])
    np.testing.assert_array_equal(idx, expect)
    # Bin centres land in their own bin.
    centres = jnp.asarray(-1.0 + (2.0 * np.arange(n_bins) + 1.0) / n_bins, jnp.float32)
    np.testing.assert_array_equal(fn(centres[:, None], n_bins)[:, 0], np.arange(n_bins))


@pytest.mark.parametrize("jit", [False, True])
def test_log_prob_hand_computed(jit: bool) -> None:
    fn = jax.jit(inv.log_prob) if jit else inv.log_prob
    logits = jnp.array([[[0.0, 1.0, 2.0], [3.0, 0.0, 0.0]]])  # (B=1, act_dim=2, M=3); edges -1, -1/3, 1/3, 1
    e = jnp.array([[0.0, -0.9]])  # bins 1 and 0
    expect = (1.0 - math.log(1 + math.e + math.e**2)) + (3.0 - math.log(math.e**3 + 2.0))
    np.testing.assert_allclose(fn(logits, e), [expect], rtol=1e-6)
    np.testing.assert_allclose(
        inv.log_prob_per_dim(logits, e),
        [[1.0 - math.log(1 + math.e + math.e**2), 3.0 - math.log(math.e**3 + 2.0)]],
        rtol=1e-6,
    )


def test_log_prob_nonpositive_and_normalised() -> None:
    k1, k2 = jax.random.split(jax.random.PRNGKey(0))
    logits = 5.0 * jax.random.normal(k1, (256, 3, 20))
    e = jax.random.uniform(k2, (256, 3), minval=-1.0, maxval=1.0)
    assert np.all(np.asarray(inv.log_prob(logits, e)) <= 0.0)
    # Summing the mass over every bin centre of one dimension gives 1.
    centres = -1.0 + (2.0 * jnp.arange(20) + 1.0) / 20
    e_all = jnp.stack([centres, jnp.zeros(20), jnp.zeros(20)], -1)  # (20, 3)
    lp0 = inv.log_prob_per_dim(jnp.broadcast_to(logits[0], (20, 3, 20)), e_all)[:, 0]
    np.testing.assert_allclose(jnp.sum(jnp.exp(lp0)), 1.0, rtol=1e-5)


@pytest.mark.parametrize("jit", [False, True])
def test_nll_and_accuracy_against_hand_computed_values(jit: bool) -> None:
    nll = jax.jit(inv.nll_loss) if jit else inv.nll_loss
    acc = jax.jit(inv.accuracy) if jit else inv.accuracy
    logits = jnp.array([[[2.0, 0.0]], [[0.0, 2.0]], [[0.0, 0.0]], [[9.0, -9.0]]])  # (4, 1, 2)
    e = jnp.array([[-0.5], [-0.5], [0.5], [0.5]])  # bins 0, 0, 1, 1
    lp = np.array(
        [-math.log(1 + math.exp(-2)), -math.log(1 + math.exp(2)), -math.log(2.0), -18.0 - math.log1p(math.exp(-18))]
    )
    np.testing.assert_allclose(nll(logits, e), -lp.mean(), rtol=1e-5)
    # argmax hits: row0 yes (bin 0), row1 no, row2 tie -> argmax 0 != 1 no, row3 no.
    np.testing.assert_allclose(acc(logits, e), 1.0 / 4.0, rtol=1e-6)


def test_inverse_dynamics_loss_metrics() -> None:
    model = inv.InverseDynamics(act_dim=2, n_bins=5, hidden=(8,))
    obs = jnp.ones((6, 3))
    params = model.init(jax.random.PRNGKey(0), obs, obs)
    e = jnp.linspace(-1, 1, 12).reshape(6, 2)
    loss, m = inverse_dynamics_loss(params, model.apply, obs, obs * 2, e)
    logits = model.apply(params, obs, obs * 2)
    np.testing.assert_allclose(loss, inv.nll_loss(logits, e), rtol=1e-6)
    np.testing.assert_allclose(m["gap_term"], -loss, rtol=1e-6)
    assert logits.shape == (6, 2, 5)
    with pytest.raises(ValueError, match="next_obs"):
        model.apply(params, obs, obs[:, :2])
    with pytest.raises(ValueError, match="logits"):
        inv.log_prob(logits, e[:, :1])


def _true_logits(obs: jax.Array, next_obs: jax.Array, w: jax.Array) -> jax.Array:
    """Known conditional p(bin | s, s'): linear logits in (s, s' - s). (B, act_dim=2, M=4)."""
    feats = jnp.concatenate([obs, 10.0 * (next_obs - obs)], -1)  # (B, 4)
    return (feats @ w).reshape(-1, 2, 4)


def _synthetic(key: jax.Array, w: jax.Array, n: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    k1, k2, k3, k4 = jax.random.split(key, 4)
    obs = jax.random.normal(k1, (n, 2))
    next_obs = obs + 0.1 * jax.random.normal(k2, (n, 2))
    bins = jax.random.categorical(k3, _true_logits(obs, next_obs, w))  # (n, 2)
    e = -1.0 + 2.0 * (bins + jax.random.uniform(k4, bins.shape)) / 4  # uniform within the bin
    return obs, next_obs, e


def test_mle_recovers_known_conditional() -> None:
    """Adam on Eq. 11 with fresh synthetic batches each step converges to the known p(bin | s, s')."""
    w = jax.random.normal(jax.random.PRNGKey(42), (4, 8))
    model = inv.InverseDynamics(act_dim=2, n_bins=4, hidden=(32, 32))
    params = model.init(jax.random.PRNGKey(2), jnp.zeros((1, 2)), jnp.zeros((1, 2)))
    opt = optax.adam(optax.cosine_decay_schedule(1e-2, 300))

    @jax.jit
    def train(params):
        def step(carry, key):
            p, s = carry
            obs, next_obs, e = _synthetic(key, w, 256)
            (loss, _), g = jax.value_and_grad(inverse_dynamics_loss, has_aux=True)(p, model.apply, obs, next_obs, e)
            up, s = opt.update(g, s, p)
            return (optax.apply_updates(p, up), s), loss

        keys = jax.random.split(jax.random.PRNGKey(1), 300)
        (p, _), losses = jax.lax.scan(step, (params, opt.init(params)), keys)
        return p, losses

    params, losses = train(params)
    t_obs, t_next, _ = _synthetic(jax.random.PRNGKey(3), w, 2048)
    true_logits = _true_logits(t_obs, t_next, w)
    p_true = jax.nn.softmax(true_logits, -1)
    fit_logits = model.apply(params, t_obs, t_next)
    p_hat = jax.nn.softmax(fit_logits, -1)
    tv = 0.5 * jnp.sum(jnp.abs(p_true - p_hat), -1)  # (2048, 2) total variation per dimension
    # Held-out expected NLL of the fit vs the true conditional entropy (the MLE optimum).
    true_nll = -jnp.mean(jnp.sum(p_true * jax.nn.log_softmax(true_logits, -1), (-2, -1)))
    fit_nll = -jnp.mean(jnp.sum(p_true * jax.nn.log_softmax(fit_logits, -1), (-2, -1)))
    assert float(losses[0]) > float(true_nll) + 0.5
    assert 0.0 <= float(fit_nll - true_nll) < 0.03, (float(fit_nll), float(true_nll))
    assert float(jnp.mean(tv)) < 0.06, float(jnp.mean(tv))


@pytest.mark.perf  # reads the HLO text: pins that the gradient has no scatter-add
def test_log_prob_per_dim_equals_indexing_and_its_gradient_has_no_scatter():
    logits = jax.random.normal(jax.random.PRNGKey(0), (32, 3, 20))
    e = jax.random.uniform(jax.random.PRNGKey(1), (32, 3), minval=-1.0, maxval=1.0)
    idx = np.asarray(inv.bin_index(e, 20))
    logp = np.asarray(jax.nn.log_softmax(logits, axis=-1))
    expected = np.take_along_axis(logp, idx[..., None], axis=-1)[..., 0]
    np.testing.assert_array_equal(inv.log_prob_per_dim(logits, e), expected)
    hlo = jax.jit(jax.grad(lambda x: jnp.sum(inv.log_prob(x, e)))).lower(logits).as_text()
    assert "scatter" not in hlo
