"""Tests for the piecewise-linear action map: bijectivity, exactness, Jacobians, jit/vmap/grad."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mnse_jax.agents.mnse import action_map as am

ACT_DIM, N = 3, 20


def _theta(seed: int = 0, scale: float = 1.0, act_dim: int = ACT_DIM, n: int = N) -> jax.Array:
    return jnp.asarray(np.random.default_rng(seed).normal(size=(act_dim, n)) * scale, jnp.float32)


def _maybe_jit(fn, jit: bool):
    return jax.jit(fn) if jit else fn


@pytest.mark.parametrize("jit", [False, True])
def test_round_trip(jit: bool) -> None:
    theta = _theta(1)
    fwd, inv = _maybe_jit(am.forward, jit), _maybe_jit(am.inverse, jit)
    x = jax.random.uniform(jax.random.PRNGKey(0), (4096, ACT_DIM), minval=-1.0, maxval=1.0)
    np.testing.assert_allclose(inv(theta, fwd(theta, x)), x, atol=2e-5)
    np.testing.assert_allclose(fwd(theta, inv(theta, x)), x, atol=2e-5)


@pytest.mark.parametrize("jit", [False, True])
def test_strictly_monotonic_and_endpoints_exact(jit: bool) -> None:
    theta = _theta(2)
    fwd, inv = _maybe_jit(am.forward, jit), _maybe_jit(am.inverse, jit)
    grid = jnp.broadcast_to(jnp.linspace(-1.0, 1.0, 2001)[:, None], (2001, ACT_DIM))
    a = np.asarray(fwd(theta, grid))
    assert np.all(np.diff(a, axis=0) > 0)
    assert np.all(np.diff(np.asarray(inv(theta, grid)), axis=0) > 0)
    ends = jnp.array([[-1.0] * ACT_DIM, [1.0] * ACT_DIM, [-3.0] * ACT_DIM, [2.5] * ACT_DIM])
    expect = np.array([[-1.0] * ACT_DIM, [1.0] * ACT_DIM, [-1.0] * ACT_DIM, [1.0] * ACT_DIM])
    np.testing.assert_array_equal(fwd(theta, ends), expect)  # exact, and inputs are clipped
    np.testing.assert_array_equal(inv(theta, ends), expect)


@pytest.mark.parametrize("jit", [False, True])
def test_values_at_knots_are_cumulative_slopes(jit: bool) -> None:
    theta = _theta(3)
    th = np.asarray(theta, np.float64)
    k = N * np.exp(th) / np.exp(th).sum(-1, keepdims=True)  # (act_dim, N), float64 reference
    f_knots = np.concatenate([np.zeros((ACT_DIM, 1)), np.cumsum(k / N, axis=-1)], axis=-1)  # (act_dim, N+1)
    e_knots = (2.0 * np.arange(N + 1) / N - 1.0).astype(np.float32)
    e = jnp.broadcast_to(jnp.asarray(e_knots)[:, None], (N + 1, ACT_DIM))
    a = _maybe_jit(am.forward, jit)(theta, e)  # (N+1, act_dim)
    np.testing.assert_allclose(a, 2.0 * f_knots.T - 1.0, atol=2e-6)
    # The inverse amplifies the float32 rounding of the knot values by 1 / k on flat segments.
    np.testing.assert_allclose(_maybe_jit(am.inverse, jit)(theta, 2.0 * f_knots.T - 1.0), e, atol=2e-5)
    np.testing.assert_allclose(am.slopes(theta), k, rtol=1e-5)


@pytest.mark.parametrize("jit", [False, True])
def test_log_det_matches_jacfwd_and_finite_differences(jit: bool) -> None:
    theta = _theta(4)
    rng = np.random.default_rng(5)
    # Points strictly inside segments (away from knots) so central differences are exact for a linear piece.
    seg = rng.integers(0, N, size=(64, ACT_DIM))
    e = jnp.asarray(-1.0 + 2.0 * (seg + rng.uniform(0.1, 0.9, size=seg.shape)) / N, jnp.float32)
    log_det = _maybe_jit(am.log_det_jacobian, jit)(theta, e)  # (64,)
    jac = jax.jit(jax.vmap(jax.jacfwd(lambda x: am.forward(theta, x))))(e)  # (64, act_dim, act_dim)
    diag = jnp.diagonal(jac, axis1=-2, axis2=-1)
    np.testing.assert_allclose(jac - jax.vmap(jnp.diag)(diag), 0.0, atol=0)  # per-dimension map
    np.testing.assert_allclose(log_det, jnp.sum(jnp.log(jnp.abs(diag)), -1), atol=1e-4)
    h = 0.02 / N  # stays inside the segment: offsets are >= 0.1 / N from a knot
    fwd = jax.jit(am.forward)
    fd = (fwd(theta, e + h) - fwd(theta, e - h)) / (2 * h)
    np.testing.assert_allclose(log_det, jnp.sum(jnp.log(fd), -1), atol=2e-2)
    a = fwd(theta, e)
    np.testing.assert_allclose(am.inverse_log_det_jacobian(theta, a), -log_det, atol=1e-5)


@pytest.mark.parametrize("jit", [False, True])
def test_identity_at_zero(jit: bool) -> None:
    theta = am.init_theta(ACT_DIM, N)
    x = jax.random.uniform(jax.random.PRNGKey(1), (512, ACT_DIM), minval=-1.0, maxval=1.0)
    np.testing.assert_allclose(_maybe_jit(am.forward, jit)(theta, x), x, atol=1e-6)
    np.testing.assert_allclose(_maybe_jit(am.inverse, jit)(theta, x), x, atol=1e-6)
    np.testing.assert_allclose(am.log_det_jacobian(theta, x), 0.0, atol=1e-6)


def test_vmap_over_theta_batch() -> None:
    thetas = jnp.stack([_theta(s) for s in range(5)])  # (5, act_dim, N)
    e = jax.random.uniform(jax.random.PRNGKey(2), (5, 7, ACT_DIM), minval=-1.0, maxval=1.0)
    for fn in (am.forward, am.inverse, am.log_det_jacobian):
        batched = jax.jit(jax.vmap(fn))(thetas, e)
        jfn = jax.jit(fn)
        looped = jnp.stack([jfn(thetas[i], e[i]) for i in range(5)])
        np.testing.assert_allclose(batched, looped, atol=1e-6)


@pytest.mark.parametrize("jit", [False, True])
def test_gradients_finite_at_knots(jit: bool) -> None:
    theta = _theta(6)
    knots_e = jnp.broadcast_to(jnp.linspace(-1.0, 1.0, N + 1)[:, None], (N + 1, ACT_DIM))
    knots_a = am.forward(theta, knots_e)

    def total(th: jax.Array, e: jax.Array, a: jax.Array) -> jax.Array:
        return (
            jnp.sum(am.forward(th, e))
            + jnp.sum(am.inverse(th, a))
            + jnp.sum(am.log_det_jacobian(th, e))
            + jnp.sum(am.inverse_log_det_jacobian(th, a))
        )

    grads = _maybe_jit(jax.grad(total, argnums=(0, 1, 2)), jit)(theta, knots_e, knots_a)
    for g in grads:
        assert np.all(np.isfinite(np.asarray(g)))
    # d forward / d e at an interior knot equals the slope of one of the two adjacent segments.
    k = np.asarray(am.slopes(theta)).T  # (N, act_dim)
    de = np.asarray(jax.grad(lambda e: jnp.sum(am.forward(theta, e)))(knots_e))[1:-1]  # (N-1, act_dim)
    assert np.all(np.isclose(de, k[1:], rtol=1e-4) | np.isclose(de, k[:-1], rtol=1e-4))


def test_theta_gradient_matches_finite_differences() -> None:
    theta = _theta(7, act_dim=1, n=6)
    e = jnp.linspace(-0.97, 0.97, 11)[:, None]
    loss = jax.jit(lambda th: jnp.sum(jnp.sin(3.0 * am.forward(th, e))))
    g = jax.grad(loss)(theta)
    eps = 1e-3
    fd = np.array([(loss(theta.at[0, i].add(eps)) - loss(theta.at[0, i].add(-eps))) / (2 * eps) for i in range(6)])
    np.testing.assert_allclose(g[0], fd, atol=5e-3)


def test_env_action_density_matches_cdf_derivative() -> None:
    """Eq. 8 vs an independent computation: uniform pi_i on [-1,1]^2 has CDF prod_d (f^{-1}(a_d) + 1) / 2."""
    theta = _theta(8, act_dim=2, n=5)
    rng = np.random.default_rng(9)
    seg = rng.integers(0, 5, size=(32, 2))
    e = jnp.asarray(-1.0 + 2.0 * (seg + rng.uniform(0.2, 0.8, size=seg.shape)) / 5, jnp.float32)
    a = am.forward(theta, e)
    log_pi_inner = jnp.full((32,), 2 * np.log(0.5))
    logp = am.log_prob_env_action(theta, log_pi_inner, e)
    h = 1e-3
    cdf = jax.jit(lambda x: (am.inverse(theta, x) + 1.0) / 2.0)  # (B, 2) per-dimension CDF
    dens = (cdf(a + h) - cdf(a - h)) / (2 * h)
    np.testing.assert_allclose(logp, jnp.sum(jnp.log(dens), -1), atol=3e-2)


def test_bijector_class() -> None:
    theta = _theta(10)
    m = am.PiecewiseLinearMap(theta)
    e = jax.random.uniform(jax.random.PRNGKey(3), (16, ACT_DIM), minval=-1.0, maxval=1.0)
    a = m.forward(e)
    np.testing.assert_allclose(a, am.forward(theta, e))
    np.testing.assert_allclose(m.inverse(a), e, atol=2e-5)
    np.testing.assert_allclose(m.inverse_log_det_jacobian(a), -m.log_det_jacobian(e), atol=1e-5)
    ident = am.PiecewiseLinearMap.identity(ACT_DIM, N)
    np.testing.assert_allclose(ident.slopes(), 1.0, rtol=1e-6)
    # A pytree: jit through it and differentiate w.r.t. its theta.
    g = jax.jit(jax.grad(lambda mm: jnp.sum(mm.forward(e) ** 2)))(m)
    assert g.theta.shape == theta.shape and np.all(np.isfinite(np.asarray(g.theta)))


def test_bad_input_raises() -> None:
    theta = _theta(11)
    with pytest.raises(ValueError, match="act_dim"):
        am.forward(theta, jnp.zeros((4, ACT_DIM + 1)))
    with pytest.raises(ValueError, match="theta"):
        am.inverse(jnp.zeros((N,)), jnp.zeros((4, ACT_DIM)))
    with pytest.raises(ValueError, match="n_bins"):
        am.init_theta(ACT_DIM, 0)


@pytest.mark.perf  # reads the HLO text: pins that the gradient has no scatter-add
def test_segment_lookups_equal_indexing_and_their_gradients_have_no_scatter() -> None:
    """The masked-sum lookup equals table[d, idx]; the theta gradients lower without a scatter."""
    theta = _theta(4)
    idx = jax.random.randint(jax.random.PRNGKey(0), (64, ACT_DIM), 0, N)
    table = am.log_slopes(theta)
    np.testing.assert_array_equal(am._gather(table, idx), np.asarray(table)[np.arange(ACT_DIM), np.asarray(idx)])
    e = jnp.full((256, ACT_DIM), 0.99)  # every row in the last segment: a scatter-add's worst case on a GPU
    a = am.forward(theta, e)
    for fn in (
        lambda th: jnp.sum(am.log_det_jacobian(th, e)),
        lambda th: jnp.sum(am.inverse(th, a)),
        lambda th: jnp.sum(am.forward(th, e)),
    ):
        hlo = jax.jit(jax.grad(fn)).lower(theta).as_text()
        assert "scatter" not in hlo and "gather" not in hlo


# ------------------------------------------------------------------------------------------- slope floor
FLOOR = 0.1


@pytest.mark.parametrize("scale", [1.0, 30.0, 1e4])
def test_slope_floor_holds_and_map_stays_a_bijection_for_any_theta(scale: float) -> None:
    """k = k_min + (1 - k_min) N softmax(theta): every k >= k_min, mean k = 1, f(+-1) = +-1, exact inverse."""
    theta = _theta(12, scale)  # scale 1e4: softmax is one-hot, every other slope sits on the floor
    k = np.asarray(am.slopes(theta, FLOOR), np.float64)
    th = np.asarray(theta, np.float64)
    sm = np.exp(th - th.max(-1, keepdims=True))
    np.testing.assert_allclose(k, FLOOR + (1 - FLOOR) * N * sm / sm.sum(-1, keepdims=True), rtol=1e-5)
    assert k.min() >= FLOOR * (1 - 1e-6)
    np.testing.assert_allclose(k.mean(-1), 1.0, rtol=1e-5)
    np.testing.assert_allclose(am.log_slopes(theta, FLOOR), np.log(k), atol=1e-5)
    ends = jnp.array([[-1.0] * ACT_DIM, [1.0] * ACT_DIM])
    np.testing.assert_array_equal(am.forward(theta, ends, FLOOR), ends)
    x = jax.random.uniform(jax.random.PRNGKey(1), (4096, ACT_DIM), minval=-1.0, maxval=1.0)
    fwd, inv = jax.jit(am.forward, static_argnums=2), jax.jit(am.inverse, static_argnums=2)
    np.testing.assert_allclose(inv(theta, fwd(theta, x, FLOOR), FLOOR), x, atol=1e-5)  # error <= eps / k_min
    np.testing.assert_allclose(fwd(theta, inv(theta, x, FLOOR), FLOOR), x, atol=1e-5)
    grid = jnp.broadcast_to(jnp.linspace(-1.0, 1.0, 2001)[:, None], (2001, ACT_DIM))
    assert np.all(np.diff(np.asarray(fwd(theta, grid, FLOOR)), axis=0) > 0)


def test_slope_floor_log_det_matches_autodiff_and_density() -> None:
    """log |da/de| with the floor equals jacfwd of forward, and Eq. 8's density integrates the CDF's slope."""
    theta = _theta(13, 3.0)
    rng = np.random.default_rng(14)
    seg = rng.integers(0, N, size=(64, ACT_DIM))
    e = jnp.asarray(-1.0 + 2.0 * (seg + rng.uniform(0.1, 0.9, size=seg.shape)) / N, jnp.float32)
    jac = jax.vmap(jax.jacfwd(lambda x: am.forward(theta, x, FLOOR)))(e)  # (64, A, A)
    diag = jnp.diagonal(jac, axis1=-2, axis2=-1)
    np.testing.assert_allclose(am.log_det_jacobian(theta, e, FLOOR), jnp.sum(jnp.log(diag), -1), atol=1e-4)
    a = am.forward(theta, e, FLOOR)
    np.testing.assert_allclose(
        am.inverse_log_det_jacobian(theta, a, FLOOR), -am.log_det_jacobian(theta, e, FLOOR), atol=1e-5
    )
    h = 1e-3
    cdf = lambda x: (am.inverse(theta, x, FLOOR) + 1.0) / 2.0
    dens = (cdf(a + h) - cdf(a - h)) / (2 * h)  # density of a for uniform e on [-1, 1]^A, per dimension
    logp = am.log_prob_env_action(theta, jnp.full((64,), ACT_DIM * np.log(0.5)), e, FLOOR)
    np.testing.assert_allclose(logp, jnp.sum(jnp.log(dens), -1), atol=3e-2)
    # The theta-gradient through the floor matches central differences.
    fn = lambda th: jnp.sum(am.forward(th, e, FLOOR) ** 3)
    g = jax.grad(fn)(theta)
    eps = 1e-2  # f is smooth in theta at fixed e; float32 rounding dominates below this
    fd = (fn(theta.at[1, 5].add(eps)) - fn(theta.at[1, 5].add(-eps))) / (2 * eps)
    np.testing.assert_allclose(g[1, 5], fd, rtol=2e-2, atol=2e-3)


def test_slope_floor_zero_is_the_paper_map_and_bad_floor_raises() -> None:
    theta = _theta(15)
    e = jax.random.uniform(jax.random.PRNGKey(2), (8, ACT_DIM), minval=-1.0, maxval=1.0)
    np.testing.assert_array_equal(am.forward(theta, e, 0.0), am.forward(theta, e))
    m = am.PiecewiseLinearMap(theta, slope_floor=FLOOR)
    np.testing.assert_allclose(m.forward(e), am.forward(theta, e, FLOOR))
    np.testing.assert_allclose(m.slopes().min(), am.slopes(theta, FLOOR).min())
    for bad in (-0.1, 1.0, 2.0):
        with pytest.raises(ValueError, match="slope_floor"):
            am.slopes(theta, bad)
