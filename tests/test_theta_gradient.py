"""Theta-gradient estimators vs exact quadrature on a 1-D problem, and a dead-zone sanity check.

Problem (1-D): e ~ pi_i = N(MU, SIG^2) truncated to [-1, 1]; a = f_theta(e) with N_MAP segments;
s' = a + SD * xi, xi ~ N(0, 1); fixed p_inv with M_BINS bins and logits_j(s') = -(s' - c_j)^2 / (2 TAU^2),
smooth in s'. J(theta) = E_e E_xi log p_inv(e | s'). With N_MAP = 6 and M_BINS = 4 the knot at e = 0 coincides
with a bin edge, and the others do not, so both kinds of moving breakpoints are exercised.
"""

from __future__ import annotations

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from jax.scipy.stats import norm

from mnse_jax.agents.mnse import action_map as am
from mnse_jax.agents.mnse import inverse_dynamics as inv
from mnse_jax.agents.mnse import losses as mnse

N_MAP, M_BINS = 6, 4
MU, SIG, SD, TAU = 0.3, 0.5, 0.3, 0.4
CENTRES = -1.0 + (2.0 * jnp.arange(M_BINS) + 1.0) / M_BINS
LOG_Z = float(np.log(norm.cdf((1 - MU) / SIG) - norm.cdf((-1 - MU) / SIG)))
THETA = jnp.asarray(np.random.default_rng(0).normal(size=(1, N_MAP)) * 0.7, jnp.float32)


def log_pi_inner(e: jax.Array) -> jax.Array:
    """Truncated-normal inner log density. e (B, 1) -> (B,)."""
    return norm.logpdf((e[..., 0] - MU) / SIG) - np.log(SIG) - LOG_Z


def log_pinv(e: jax.Array, s_next: jax.Array) -> jax.Array:
    """Fixed binned inverse dynamics log-mass. e (B, 1), s_next (B,) -> (B,)."""
    logits = -((s_next[:, None] - CENTRES) ** 2) / (2 * TAU**2)  # (B, M)
    return inv.log_prob(logits[:, None, :], e)


def _quadrature() -> tuple[jax.Array, jax.Array, jax.Array, np.ndarray]:
    """Nodes (e, xi) and weights W = w_e w_xi pi_i(e) for E_e E_xi[.]; Gauss-Legendre between breakpoints."""
    bps = np.unique(np.concatenate([np.linspace(-1, 1, N_MAP + 1), np.linspace(-1, 1, M_BINS + 1)]))
    xg, wg = np.polynomial.legendre.leggauss(24)
    en = np.concatenate([(hi - lo) / 2 * xg + (hi + lo) / 2 for lo, hi in itertools.pairwise(bps)])
    ew = np.concatenate([(hi - lo) / 2 * wg for lo, hi in itertools.pairwise(bps)])
    xh, wh = np.polynomial.hermite_e.hermegauss(60)
    wh = wh / wh.sum()
    e = jnp.asarray(np.repeat(en, len(xh)), jnp.float32)[:, None]
    xi = jnp.asarray(np.tile(xh, len(en)), jnp.float32)
    w = jnp.asarray(np.repeat(ew, len(xh)) * np.tile(wh, len(en)), jnp.float32) * jnp.exp(log_pi_inner(e))
    return e, xi, w, bps[1:-1]


E_Q, XI_Q, W_Q, BREAKS = _quadrature()


def exact_j(theta: jax.Array) -> jax.Array:
    """J(theta) by quadrature in e-space, where theta enters only through s' = f_theta(e) + SD xi."""
    return jnp.sum(W_Q * log_pinv(E_Q, am.forward(theta, E_Q)[:, 0] + SD * XI_Q))


def _estimator_grad(theta, a, w, weights, estimator: str, baseline: str = "none", jit: bool = False):
    fn = jax.grad(mnse.theta_loss)
    if jit:
        fn = jax.jit(fn, static_argnums=(4, 5, 6))
    return -fn(theta, a, w, weights, estimator, baseline, log_pi_inner)


@functools.partial(jax.jit, static_argnames="estimator")
def quad_expectation(estimator: str, theta: jax.Array = THETA, weight_shift: float = 0.0) -> jax.Array:
    """E[estimator] by quadrature: the masked mean with mask = quadrature weights is the integral."""
    a = am.forward(theta, E_Q)
    lw = log_pinv(E_Q, a[:, 0] + SD * XI_Q) - weight_shift
    if estimator == "pathwise":
        fn = lambda aa: log_pinv(E_Q, aa[:, 0] + SD * XI_Q)
        return -jax.grad(mnse.pathwise_theta_loss)(theta, E_Q, fn, W_Q)
    return _estimator_grad(theta, a, lw, W_Q, estimator)


@functools.partial(jax.jit, static_argnums=1)
def boundary_terms(theta: jax.Array, g_fn=None) -> jax.Array:
    """Reynolds-transport terms the a-space score function misses (docs/mnse.md, Eq. B):
    sum_p dF(p)/dtheta * pi_i(p) * [G(p-, F(p)) / k(p-) - G(p+, F(p)) / k(p+)] over moving breakpoints p."""
    xh, wh = np.polynomial.hermite_e.hermegauss(60)
    xh, wh = jnp.asarray(xh, jnp.float32), jnp.asarray(wh / wh.sum(), jnp.float32)
    if g_fn is None:  # G(e, a) = E_xi log p_inv(e | a + SD xi)
        g_fn = lambda e, a: jnp.sum(wh * log_pinv(jnp.full((60, 1), e), a + SD * xh))
    total = jnp.zeros_like(theta)
    for p in BREAKS:
        pe = jnp.full((1, 1), p, jnp.float32)
        dfp = jax.jacfwd(lambda th, pe=pe: am.forward(th, pe)[0, 0])(theta)  # (1, N)
        fp = am.forward(theta, pe)[0, 0]
        kl = jnp.exp(am.log_det_jacobian(theta, pe - 1e-4)[0])
        kr = jnp.exp(am.log_det_jacobian(theta, pe + 1e-4)[0])
        jump = g_fn(p - 1e-4, fp) / kl - g_fn(p + 1e-4, fp) / kr
        total = total + dfp * jnp.exp(log_pi_inner(pe))[0] * jump
    return total


def _mc(estimator: str, baseline: str, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Batch estimate and per-component standard error from n samples (per-sample gradients by vmap)."""
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
    e = MU + SIG * jax.random.truncated_normal(k1, (-1 - MU) / SIG, (1 - MU) / SIG, (n, 1))
    xi = jax.random.normal(k2, (n,))
    a = am.forward(THETA, e)
    lw = log_pinv(am.inverse(THETA, a), a[:, 0] + SD * xi)
    if estimator == "pathwise":
        per = jax.vmap(
            lambda ei, xii: (
                -jax.grad(mnse.pathwise_theta_loss)(
                    THETA, ei[None], lambda aa: log_pinv(ei[None], aa[:, 0] + SD * xii[None])
                )
            )
        )(e, xi)
        batch = -jax.grad(mnse.pathwise_theta_loss)(THETA, e, lambda aa: log_pinv(e, aa[:, 0] + SD * xi))
    else:
        shifted = lw - jnp.mean(lw) if baseline == "mean" else lw
        one = lambda ai, wi: _estimator_grad(THETA, ai[None], wi[None], None, estimator)
        per = jax.jit(jax.vmap(one))(a, shifted)  # (n, 1, N)
        batch = _estimator_grad(THETA, a, lw, None, estimator, baseline, jit=True)
    per = np.asarray(per)
    np.testing.assert_allclose(batch, per.mean(0), atol=1e-6)  # the batch loss is the per-sample mean
    return np.asarray(batch), per.std(0) / np.sqrt(n)


def test_exact_gradient_matches_finite_differences() -> None:
    g = jax.grad(exact_j)(THETA)
    jj = jax.jit(exact_j)
    eps = 1e-2  # J is smooth in theta (quadratic error ~ eps^2 * J''')
    fd = np.array([(jj(THETA.at[0, i].add(eps)) - jj(THETA.at[0, i].add(-eps))) / (2 * eps) for i in range(N_MAP)])
    np.testing.assert_allclose(g[0], fd, atol=3e-5)
    np.testing.assert_allclose(jnp.sum(W_Q), 1.0, atol=1e-5)


@pytest.mark.parametrize(
    ("estimator", "baseline"), [("paper", "none"), ("score", "none"), ("paper", "mean"), ("pathwise", "none")]
)
def test_monte_carlo_matches_quadrature(estimator: str, baseline: str) -> None:
    """Each estimator's MC mean equals its own exact expectation (within 4 standard errors)."""
    mean, se = _mc(estimator, baseline, 20_000, seed=1)
    if baseline == "mean":  # E[S (L - E L)] = Cov(S, L), up to O(1/B)
        expect = quad_expectation(estimator, weight_shift=float(exact_j(THETA)))
    else:
        expect = quad_expectation(estimator)
    assert np.all(np.abs(mean - expect) <= 4 * se + 1e-6), (mean, expect, se)


def test_score_plus_boundary_terms_is_exact_gradient() -> None:
    """Identity: grad J = E[full score * log p_inv] + moving-breakpoint terms; those terms are not 0."""
    exact = jax.grad(exact_j)(THETA)
    score = quad_expectation("score")
    bnd = boundary_terms(THETA)
    np.testing.assert_allclose(score + bnd, exact, atol=2e-6)
    assert float(jnp.linalg.norm(bnd)) > 0.5 * float(jnp.linalg.norm(exact))
    # With G = 1 the same identity says the pointwise score has a NON-zero mean (d/dtheta 1 = 0).
    ones_mean = _estimator_grad(THETA, am.forward(THETA, E_Q), jnp.ones_like(W_Q), W_Q, "score")
    bnd1 = boundary_terms(THETA, lambda e, a: jnp.ones(()))
    np.testing.assert_allclose(ones_mean + bnd1, 0.0, atol=2e-6)
    assert float(jnp.max(jnp.abs(ones_mean))) > 0.05


def test_score_function_estimators_are_biased_pathwise_is_not() -> None:
    """Over 8 random theta: every score-function variant misses grad J by >= 10% (quadrature error ~1e-6)
    and for each variant some theta gives a direction nearly orthogonal or opposite to grad J."""
    norm_ = lambda x: float(jnp.linalg.norm(x))
    worst_cos = {"paper": 1.0, "score": 1.0, "paper_mean": 1.0, "score_mean": 1.0}
    for seed in range(8):
        theta = jnp.asarray(np.random.default_rng(seed).normal(size=(1, N_MAP)) * 0.7, jnp.float32)
        exact, j = jax.grad(exact_j)(theta), exact_j(theta)
        np.testing.assert_allclose(quad_expectation("pathwise", theta), exact, atol=1e-6)
        for name in worst_cos:
            est = name.split("_")[0]
            g = quad_expectation(est, theta, j if name.endswith("mean") else 0.0)
            assert norm_(g - exact) > 0.1 * norm_(exact), (seed, name)
            worst_cos[name] = min(worst_cos[name], float(jnp.sum(g * exact)) / (norm_(g) * norm_(exact)))
    # Seed 0 (THETA) numbers and the 8-seed table are in docs/mnse.md.
    assert all(c < 0.3 for c in worst_cos.values()), worst_cos


@pytest.mark.parametrize("jit", [False, True])
def test_constant_weight_paper_estimator_is_env_entropy_gradient(jit: bool) -> None:
    """With log p_inv = c: E[paper] = -c grad H(pi_theta(a)), where H(pi_theta) = H(pi_i) + E log k_bin(e)."""
    a = am.forward(THETA, E_Q)
    g = _estimator_grad(THETA, a, jnp.full_like(W_Q, -1.0), W_Q, "paper", jit=jit)
    ent_grad = jax.grad(lambda th: jnp.sum(W_Q * am.log_det_jacobian(th, E_Q)))(THETA)
    np.testing.assert_allclose(g, ent_grad, atol=1e-6)
    # Closed form: P_j - softmax_j, P_j = inner mass of segment j.
    seg = am.segment_index(THETA, E_Q)[:, 0]
    mass = jnp.zeros(N_MAP).at[seg].add(W_Q)
    np.testing.assert_allclose(g[0], mass - jax.nn.softmax(THETA[0]), atol=1e-6)


@pytest.mark.parametrize("jit", [False, True])
def test_paper_estimator_hand_formula_multidim_masked(jit: bool) -> None:
    """-grad theta_loss = sum_i m_i w_i (softmax_d - onehot(seg_id)) / sum_i m_i, per dimension d."""
    theta = jnp.asarray(np.random.default_rng(3).normal(size=(3, 5)), jnp.float32)
    rng = np.random.default_rng(4)
    a = jnp.asarray(rng.uniform(-1, 1, size=(16, 3)), jnp.float32)
    w = jnp.asarray(-rng.uniform(0, 3, size=16), jnp.float32)
    mask = jnp.asarray(rng.uniform(size=16) < 0.7)
    fn = jax.grad(mnse.theta_loss)
    fn = jax.jit(fn, static_argnums=(4, 5)) if jit else fn
    g = -fn(theta, a, w, mask, "paper", "none")
    seg = np.asarray(am.segment_index(theta, am.inverse(theta, a)))  # (16, 3)
    sm = np.asarray(jax.nn.softmax(theta, -1))
    m, wn = np.asarray(mask, float), np.asarray(w, float)
    expect = sum(m[i] * wn[i] * (sm - np.eye(5)[seg[i]]) for i in range(16)) / m.sum()
    np.testing.assert_allclose(g, expect, atol=1e-5)
    # The baseline subtracts the masked mean of w only.
    g_mean = -fn(theta, a, w, mask, "paper", "mean")
    wb = wn - (m * wn).sum() / m.sum()
    expect_mean = sum(m[i] * wb[i] * (sm - np.eye(5)[seg[i]]) for i in range(16)) / m.sum()
    np.testing.assert_allclose(g_mean, expect_mean, atol=1e-5)


def test_bad_options_raise() -> None:
    a, w = jnp.zeros((3, 1)), jnp.zeros(3)
    with pytest.raises(ValueError, match="estimator"):
        mnse.theta_loss(THETA, a, w, estimator="reinforce")
    with pytest.raises(ValueError, match="baseline"):
        mnse.theta_loss(THETA, a, w, baseline="median")
    with pytest.raises(ValueError, match="log_pi_inner_fn"):
        mnse.theta_loss(THETA, a, w, estimator="score")
    with pytest.raises(ValueError, match="log_pinv_weight"):
        mnse.theta_loss(THETA, a, jnp.zeros(4))


# --------------------------------------------------------------------------------------------- dead zone
DZ, DZ_SD, DZ_B = 0.6, 0.05, 1024
_GRID = -1.0 + (2.0 * jnp.arange(20 * 8) + 1.0) / (20 * 8)  # midpoints, 8 per p_inv bin


def _deadzone(a: jax.Array) -> jax.Array:
    """Actuator with a dead zone |a| < DZ (40% effective action proportion). (B,) -> (B,)."""
    return jnp.sign(a) * jnp.maximum(jnp.abs(a) - DZ, 0.0) / (1.0 - DZ)


def _bayes_logits(theta: jax.Array, s_next: jax.Array) -> jax.Array:
    """Exact posterior over 20 e-bins given s' for uniform pi_i (Step 1 solved exactly). (B, 1, 20)."""
    mean = _deadzone(am.forward(theta, _GRID[:, None])[:, 0])  # (G,)
    ll = -((s_next[:, None] - mean) ** 2) / (2 * DZ_SD**2)  # (B, G)
    onehot = jax.nn.one_hot(inv.bin_index(_GRID, 20), 20)  # (G, 20)
    ll = ll - ll.max(-1, keepdims=True)
    return jnp.log(jnp.exp(ll) @ onehot + 1e-30)[:, None, :]


def _deadzone_share(theta: jax.Array) -> float:
    """Share of uniform inner actions mapped into the dead zone = (f^{-1}(DZ) - f^{-1}(-DZ)) / 2."""
    return float((am.inverse(theta, jnp.array([[DZ]])) - am.inverse(theta, jnp.array([[-DZ]])))[0, 0] / 2)


@pytest.mark.parametrize(("estimator", "baseline"), [("paper", "none"), ("paper", "mean"), ("pathwise", "none")])
def test_ascent_shrinks_dead_zone_share(estimator: str, baseline: str) -> None:
    opt = optax.adam(0.05)

    @jax.jit
    def step(theta, opt_state, key):
        k1, k2 = jax.random.split(key)
        e = jax.random.uniform(k1, (DZ_B, 1), minval=-1.0, maxval=1.0)
        xi = jax.random.normal(k2, (DZ_B,))
        th0 = jax.lax.stop_gradient(theta)
        a = am.forward(theta, e)
        s_next = _deadzone(a[:, 0]) + DZ_SD * xi
        lw = inv.log_prob(_bayes_logits(th0, s_next), am.inverse(theta, a))
        if estimator == "pathwise":
            fn = lambda aa: inv.log_prob(_bayes_logits(th0, _deadzone(aa[:, 0]) + DZ_SD * xi), e)
            g = jax.grad(mnse.pathwise_theta_loss)(theta, e, fn)
        else:
            g = jax.grad(mnse.theta_loss)(theta, a, lw, None, estimator, baseline)
        up, opt_state = opt.update(g, opt_state, theta)
        return optax.apply_updates(theta, up), opt_state, jnp.mean(lw)

    theta = am.init_theta(1, 20)
    opt_state = opt.init(theta)
    gaps = []
    for key in jax.random.split(jax.random.PRNGKey(0), 40):
        theta, opt_state, gap = step(theta, opt_state, key)
        gaps.append(float(gap))
    assert abs(_deadzone_share(am.init_theta(1, 20)) - DZ) < 1e-6
    assert _deadzone_share(theta) < 0.45, _deadzone_share(theta)
    assert np.mean(gaps[-5:]) > gaps[0] + 0.3, gaps  # the gap term (<= 0) rose towards 0
