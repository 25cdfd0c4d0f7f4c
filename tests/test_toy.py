"""Tests of mnse_jax.analysis.toy against quadrature, Monte Carlo, finite differences and hand-derived identities."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, stats

from mnse_jax.analysis import toy

MUS = (-3.0, -1.5, -0.5, 0.0, 0.7, 2.0)
SIGMAS = (0.2, 0.5, 1.0, 1.5, 2.0, 3.0)
GRID = [(m, s) for m in MUS for s in SIGMAS]


@pytest.fixture
def x64() -> Iterator[None]:
    """Enable float64 for one test and restore the previous setting afterwards."""
    prev = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    yield
    jax.config.update("jax_enable_x64", prev)


def _maybe_jit(fn: Callable, jit: bool) -> Callable:
    return jax.jit(fn) if jit else fn


def _quad_next_state_entropy(mu: float, sigma: float) -> float:
    """-int_0^inf p log p dx by adaptive quadrature, p the N(mu, sigma^2) density."""

    def integrand(x: float) -> float:
        logp = stats.norm.logpdf(x, mu, sigma)
        return -math.exp(logp) * logp

    val, _ = integrate.quad(integrand, 0.0, np.inf, epsabs=1e-12, epsrel=1e-12, limit=200)
    return val


def _quad_paper_last_line(mu: float, sigma: float) -> float:
    """The paper's printed last line of Eq. 16, with its integral done by quadrature."""

    def neg_phi_log_phi(z: float) -> float:
        lp = stats.norm.logpdf(z)
        return -math.exp(lp) * lp

    tail, _ = integrate.quad(neg_phi_log_phi, -np.inf, -mu / sigma, epsabs=1e-12, epsrel=1e-12, limit=200)
    policy_ent = math.log(math.sqrt(2 * math.pi * math.e) * sigma)
    return policy_ent + stats.norm.cdf(mu / sigma) * math.log(sigma) - tail


@pytest.mark.parametrize("jit", [False, True])
def test_next_state_entropy_matches_quadrature(x64: None, jit: bool) -> None:
    mu, sigma = np.array(GRID).T
    got = np.asarray(_maybe_jit(toy.next_state_entropy, jit)(jnp.asarray(mu), jnp.asarray(sigma)))
    want = np.array([_quad_next_state_entropy(m, s) for m, s in GRID])
    np.testing.assert_allclose(got, want, atol=1e-6, rtol=0)


@pytest.mark.parametrize("jit", [False, True])
def test_paper_eq16_matches_its_printed_formula_and_has_extra_log_sigma(x64: None, jit: bool) -> None:
    mu, sigma = np.array(GRID).T
    got = np.asarray(_maybe_jit(toy.paper_eq16, jit)(jnp.asarray(mu), jnp.asarray(sigma)))
    want = np.array([_quad_paper_last_line(m, s) for m, s in GRID])
    np.testing.assert_allclose(got, want, atol=1e-6, rtol=0)
    # The printed line is the correct entropy (independent quadrature) plus log(sigma).
    true = np.array([_quad_next_state_entropy(m, s) for m, s in GRID])
    np.testing.assert_allclose(got - true, np.log(sigma), atol=1e-6, rtol=0)


def test_limits_and_policy_entropy(x64: None) -> None:
    sigma = jnp.array([0.3, 1.0, 2.5])
    pol = toy.policy_entropy(sigma)
    np.testing.assert_allclose(pol, 0.5 * np.log(2 * np.pi * np.e * np.asarray(sigma) ** 2))
    # mu -> +inf: nothing is clipped, so next-state entropy = policy entropy; mu = 0: exactly half of it.
    np.testing.assert_allclose(toy.next_state_entropy(40.0 * sigma, sigma), pol, atol=1e-12)
    np.testing.assert_allclose(toy.next_state_entropy(0.0, sigma), 0.5 * pol, atol=1e-12)
    np.testing.assert_allclose(toy.next_state_entropy(-40.0 * sigma, sigma), 0.0, atol=1e-12)


@pytest.mark.parametrize("jit", [False, True])
def test_next_state_entropy_monte_carlo(jit: bool) -> None:
    mu, sigma, n = -0.6, 1.4, 400_000
    sample = jax.jit(toy.sample_next_states, static_argnums=3) if jit else toy.sample_next_states
    a, s_next = sample(jax.random.key(0), mu, sigma, n)
    a = np.asarray(a, np.float64)
    np.testing.assert_array_equal(np.asarray(s_next), np.maximum(np.asarray(a, np.float32), 0.0))
    vals = np.where(a > 0, -stats.norm.logpdf(a, mu, sigma), 0.0)  # -log p(x) 1[x > 0]
    est, se = vals.mean(), vals.std() / np.sqrt(n)
    assert abs(est - float(toy.next_state_entropy(mu, sigma))) < 4 * se
    # Point mass P(s' = 0) against the empirical frequency.
    freq = np.mean(np.asarray(s_next) == 0.0)
    p0 = float(toy.point_mass(mu, sigma))
    assert abs(freq - p0) < 4 * np.sqrt(p0 * (1 - p0) / n)
    assert float(toy.redundant_probability(mu, sigma)) == p0
    np.testing.assert_allclose(p0, stats.norm.cdf(0.0, mu, sigma), rtol=1e-6)


def test_mixed_entropy_monte_carlo() -> None:
    mu, sigma, n = 0.4, 0.8, 400_000
    _, s_next = toy.sample_next_states(jax.random.key(1), mu, sigma, n)
    s_next = np.asarray(s_next, np.float64)
    p0 = stats.norm.cdf(0.0, mu, sigma)
    # density w.r.t. delta_0 + Lebesgue: P0 at the atom, the Gaussian density elsewhere
    vals = np.where(s_next == 0.0, -np.log(p0), -stats.norm.logpdf(s_next, mu, sigma))
    est, se = vals.mean(), vals.std() / np.sqrt(n)
    assert abs(est - float(toy.mixed_entropy(mu, sigma))) < 4 * se


@pytest.mark.parametrize("jit", [False, True])
def test_gradients_vs_finite_differences(x64: None, jit: bool) -> None:
    mu, sigma = (jnp.asarray(v) for v in np.array(GRID).T)
    h = 1e-5
    fd_mu = (toy.next_state_entropy(mu + h, sigma) - toy.next_state_entropy(mu - h, sigma)) / (2 * h)
    fd_sigma = (toy.next_state_entropy(mu, sigma + h) - toy.next_state_entropy(mu, sigma - h)) / (2 * h)
    g_mu = _maybe_jit(toy.d_next_state_entropy_dmu, jit)(mu, sigma)
    g_sigma = _maybe_jit(toy.d_next_state_entropy_dsigma, jit)(mu, sigma)
    cf_mu, cf_sigma = _maybe_jit(toy.next_state_entropy_grad, jit)(mu, sigma)
    for got in (g_mu, cf_mu):
        np.testing.assert_allclose(got, fd_mu, atol=1e-7, rtol=1e-6)
    for got in (g_sigma, cf_sigma):
        np.testing.assert_allclose(got, fd_sigma, atol=1e-7, rtol=1e-6)


def test_gradients_float32_match_closed_form() -> None:
    mu, sigma = (jnp.asarray(v, jnp.float32) for v in np.array(GRID).T)
    cf_mu, cf_sigma = toy.next_state_entropy_grad(mu, sigma)
    np.testing.assert_allclose(toy.d_next_state_entropy_dmu(mu, sigma), cf_mu, atol=1e-5, rtol=1e-4)
    np.testing.assert_allclose(toy.d_next_state_entropy_dsigma(mu, sigma), cf_sigma, atol=1e-5, rtol=1e-4)


def test_monotonicity_in_mu(x64: None) -> None:
    """Paper claim: H increases with mu for sigma in {1, 1.5, 2}; true on all of R (here mu in [-10, 10])."""
    mu = jnp.linspace(-10.0, 10.0, 4001)
    for sigma in (1.0, 1.5, 2.0):
        h = np.asarray(toy.next_state_entropy(mu, sigma))
        assert np.all(np.diff(h) >= 0)  # saturates to equal float64 values far in the tails
        assert np.all(np.diff(h[np.abs(np.asarray(mu)) <= 5.0]) > 0)
        assert np.all(np.asarray(toy.d_next_state_entropy_dmu(mu, sigma)) > 0)
        assert float(toy.decreasing_mu_halfwidth(sigma)) == 0.0
    # Below sigma* = 1/sqrt(2 pi) the entropy decreases in mu on (-w, w), increases outside.
    sigma = 0.2
    w = float(toy.decreasing_mu_halfwidth(sigma))
    np.testing.assert_allclose(w, sigma * np.sqrt(-2 * np.log(np.sqrt(2 * np.pi) * sigma)))
    g = np.asarray(toy.d_next_state_entropy_dmu(mu, sigma))
    inside = np.abs(np.asarray(mu)) < w
    assert np.all(g[inside] < 0) and np.all(g[np.abs(np.asarray(mu)) > w + 1e-9] >= 0) and inside.any()


def test_entropy_ascent() -> None:
    mus, sigmas = toy.entropy_ascent("policy", -1.0, 1.0, 0.5, 3)
    np.testing.assert_allclose(mus, -1.0)
    # d/dsigma log sigma = 1/sigma: 1 -> 1.5 -> 1.5 + 0.5/1.5 -> ...
    want = [1.0, 1.5, 1.5 + 0.5 / 1.5]
    want.append(want[-1] + 0.5 / want[-1])
    np.testing.assert_allclose(sigmas, want, rtol=1e-6)
    mus, sigmas = toy.entropy_ascent("next_state", -1.0, 1.0, 0.5, 1)
    g_mu, g_sigma = toy.next_state_entropy_grad(-1.0, 1.0)
    np.testing.assert_allclose([mus[1], sigmas[1]], [-1.0 + 0.5 * g_mu, 1.0 + 0.5 * g_sigma], rtol=1e-6)
    assert g_mu > 0 and g_sigma > 0


def test_bad_inputs() -> None:
    with pytest.raises(ValueError, match="sigma"):
        toy.next_state_entropy(0.0, 0.0)
    with pytest.raises(ValueError, match="sigma"):
        toy.policy_entropy(jnp.array([1.0, -1.0]))
    with pytest.raises(ValueError, match="objective"):
        toy.entropy_ascent("bogus", -1.0, 1.0, 0.1, 3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="steps"):
        toy.entropy_ascent("policy", -1.0, 1.0, 0.1, -1)
    with pytest.raises(ValueError, match="n must"):
        toy.sample_next_states(jax.random.key(0), 0.0, 1.0, 0)
