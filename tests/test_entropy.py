"""Tests of the Kozachenko-Leonenko estimator against closed-form entropies and hand-computed values."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import special

from mnse_jax.core.entropy import knn_entropy, log_unit_ball_volume, pairwise_sq_dists

N = 2000


def _estimate(x: jax.Array, k: int, jit: bool) -> float:
    fn = jax.jit(knn_entropy, static_argnames="k") if jit else knn_entropy
    return float(fn(x, k=k))


def _gauss_entropy(cov: np.ndarray) -> float:
    d = cov.shape[0]
    return 0.5 * (d * math.log(2 * math.pi * math.e) + math.log(np.linalg.det(cov)))


def test_log_unit_ball_volume() -> None:
    # V_1 = 2 (segment of radius 1), V_2 = pi, V_3 = 4 pi / 3.
    np.testing.assert_allclose(
        [log_unit_ball_volume(d) for d in (1, 2, 3)], np.log([2.0, math.pi, 4 * math.pi / 3]), rtol=1e-12
    )


def test_pairwise_sq_dists() -> None:
    x = jax.random.normal(jax.random.key(0), (7, 4))
    want = np.sum((np.asarray(x)[:, None] - np.asarray(x)[None]) ** 2, -1)
    np.testing.assert_allclose(pairwise_sq_dists(x), want, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("jit", [False, True])
def test_hand_computed(jit: bool) -> None:
    # Points 0, 1, 3 on a line, k = 1: nearest-neighbour radii (1, 1, 2).
    x = jnp.array([[0.0], [1.0], [3.0]])
    want = special.digamma(3) - special.digamma(1) + math.log(2.0) + (0.0 + 0.0 + math.log(2)) / 3
    np.testing.assert_allclose(_estimate(x, 1, jit), want, rtol=1e-6)
    # k = 2: second-neighbour radii (3, 2, 3).
    want2 = special.digamma(3) - special.digamma(2) + math.log(2.0) + (2 * math.log(3) + math.log(2)) / 3
    np.testing.assert_allclose(_estimate(x, 2, jit), want2, rtol=1e-6)


@pytest.mark.parametrize("jit", [False, True])
def test_gaussian_1d_3d_correlated(jit: bool) -> None:
    k1, k2, k3 = jax.random.split(jax.random.key(0), 3)
    x1 = 2.0 * jax.random.normal(k1, (N, 1))
    assert abs(_estimate(x1, 3, jit) - _gauss_entropy(np.array([[4.0]]))) < 0.08
    x3 = jax.random.normal(k2, (N, 3))
    assert abs(_estimate(x3, 3, jit) - _gauss_entropy(np.eye(3))) < 0.08
    cov = np.array([[1.0, 0.8, 0.3], [0.8, 1.0, 0.5], [0.3, 0.5, 1.0]])
    xc = jax.random.normal(k3, (N, 3)) @ jnp.asarray(np.linalg.cholesky(cov)).T
    assert abs(_estimate(xc, 3, jit) - _gauss_entropy(cov)) < 0.08


@pytest.mark.parametrize("jit", [False, True])
def test_uniform_box(jit: bool) -> None:
    widths = jnp.array([3.0, 0.5])
    x = jax.random.uniform(jax.random.key(3), (N, 2)) * widths
    truth = float(jnp.sum(jnp.log(widths)))  # log(1.5)
    est = _estimate(x, 3, jit)
    assert abs(est - truth) < 0.1


def test_jit_matches_eager_and_k_matters() -> None:
    x = jax.random.normal(jax.random.key(5), (500, 2))
    np.testing.assert_allclose(_estimate(x, 4, True), _estimate(x, 4, False), rtol=1e-5)
    assert _estimate(x, 1, False) != _estimate(x, 4, False)


@pytest.mark.parametrize("c", [0.01, 3.0, -2.0])
def test_scale_equivariance(c: float) -> None:
    x = jax.random.normal(jax.random.key(7), (800, 3))
    np.testing.assert_allclose(float(knn_entropy(c * x)), float(knn_entropy(x)) + 3 * math.log(abs(c)), atol=2e-4)


def test_duplicates_are_floored() -> None:
    # 4 copies each of two points in 1-D: every 3rd-neighbour distance is 0 -> floored at min_dist.
    x = jnp.array([[0.0]] * 4 + [[1.0]] * 4)
    min_dist = 1e-6
    want = special.digamma(8) - special.digamma(3) + math.log(2.0) + math.log(min_dist)
    got = float(knn_entropy(x, k=3, min_dist=min_dist))
    assert np.isfinite(got)
    np.testing.assert_allclose(got, want, rtol=1e-5)
    g = jax.grad(lambda y: knn_entropy(y, k=3))(x + 0.0)
    assert np.all(np.isfinite(np.asarray(g)))


def test_bad_inputs() -> None:
    x = jnp.zeros((10, 2))
    with pytest.raises(ValueError, match="shape"):
        knn_entropy(jnp.zeros(10))
    with pytest.raises(ValueError, match="k must"):
        knn_entropy(x, k=0)
    with pytest.raises(ValueError, match="more than k"):
        knn_entropy(x, k=10)
    with pytest.raises(ValueError, match="min_dist"):
        knn_entropy(x, min_dist=0.0)
    with pytest.raises(ValueError, match="d must"):
        log_unit_ball_volume(0)
