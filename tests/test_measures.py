"""The entropy measures (`agents.mnse.measures`) and the evaluation's standard error, each against an independent
computation: Monte Carlo samples of the tanh-Gaussian policy with histogram masses, the tanh-Gaussian's differential
entropy by Gauss-Hermite quadrature, numpy's standard deviation; and the agents' per-update metrics built from them."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mnse_jax.agents.mnse import action_map, measures
from mnse_jax.agents.mnse.inverse_dynamics import bin_index
from mnse_jax.envs.actuators import apply_actuator

FLOOR = 0.1
LOC = jnp.asarray([0.3, -0.6, 1.1], jnp.float32)
SCALE = jnp.asarray([0.5, 1.2, 0.2], jnp.float32)
N_MC = 1_000_000


def _samples(seed: int = 1) -> jax.Array:
    """(N_MC, 3) samples of e = tanh(x), x ~ N(LOC, SCALE)."""
    return jnp.tanh(LOC + SCALE * jax.random.normal(jax.random.PRNGKey(seed), (N_MC, 3)))


def _theta(seed: int = 0) -> jax.Array:
    return jnp.asarray(np.random.default_rng(seed).normal(size=(3, 20)) * 0.7, jnp.float32)


def _mixed_entropy(y: np.ndarray, atoms: list[float], bins: int = 800) -> tuple[float, float]:
    """Histogram estimate: -sum_atoms m log m - sum_b p_b log(p_b / width) over the rest; and the atoms' mass."""
    at_atom = np.isin(y, atoms)
    masses = np.array([np.mean(y == a) for a in atoms])
    counts, _ = np.histogram(y[~at_atom], bins=bins, range=(-1.0, 1.0))
    p = counts[counts > 0] / len(y)
    h = -np.sum(p * np.log(p / (2.0 / bins))) - np.sum(masses[masses > 0] * np.log(masses[masses > 0]))
    return float(h), float(masses.sum())


@pytest.mark.parametrize("n_bins", [4, 20])
def test_bin_entropy_matches_monte_carlo_bin_frequencies(n_bins: int) -> None:
    """H(B|s) from normal CDFs at arctanh of the bin edges against the frequencies of sampled bins."""
    counts = np.stack([np.bincount(b, minlength=n_bins) for b in np.asarray(bin_index(_samples(), n_bins)).T])
    freq = counts / N_MC  # (3, M)
    masses = np.asarray(measures.inner_bin_masses(LOC, SCALE, n_bins))
    np.testing.assert_allclose(masses, freq, atol=2e-3)
    np.testing.assert_allclose(masses.sum(-1), 1.0, atol=1e-5)
    plug_in = -np.sum(np.where(freq > 0, freq * np.log(np.where(freq > 0, freq, 1.0)), 0.0))
    assert abs(float(measures.inner_bin_entropy(LOC, SCALE, n_bins)) - plug_in) < 5e-3


@pytest.mark.parametrize(("kind", "eap", "atoms"), [("saturation", 0.4, [-1.0, 1.0]), ("deadzone", 0.3, [0.0])])
def test_actuator_entropy_matches_monte_carlo_through_a_map_and_the_actuator(kind: str, eap: float, atoms) -> None:
    """Atoms' masses and the mixed entropy of y = actuator(f_theta(e)) against samples: atom frequencies plus the
    histogram entropy of the rest, per dimension."""
    theta = _theta()
    y = np.asarray(apply_actuator(action_map.forward(theta, _samples(), FLOOR), eap, kind), np.float64)
    h, mass = measures.actuator_entropy(LOC, SCALE, theta, FLOOR, eap, kind)
    for d in range(3):
        want_h, want_mass = _mixed_entropy(y[:, d], atoms)
        assert abs(float(mass[d]) - want_mass) < 2e-3, (d, float(mass[d]), want_mass)
        assert abs(float(h[d]) - want_h) < 1e-2, (d, float(h[d]), want_h)
    assert float(jnp.max(mass)) > 0.3  # the atoms matter in this problem


@pytest.mark.parametrize(("loc", "scale"), [(0.0, 0.05), (0.4, 0.5), (-1.0, 1.0), (0.5, 2.5)])
def test_identity_without_actuator_gives_the_tanh_gaussian_differential_entropy(loc: float, scale: float) -> None:
    """No actuator and the identity map: h(tanh X) = 1/2 log(2 pi e sigma^2) + E log(1 - tanh^2 X), the expectation
    by 200-point Gauss-Hermite in float64; no atoms."""
    nodes, weights = np.polynomial.hermite_e.hermegauss(200)
    x = loc + scale * nodes
    log_jac = 2.0 * (np.log(2.0) - np.abs(x) - np.log1p(np.exp(-2.0 * np.abs(x))))  # log(1 - tanh^2 x), stably
    e_log_jac = np.sum(weights * log_jac) / np.sqrt(2.0 * np.pi)
    want = 0.5 * np.log(2.0 * np.pi * np.e * scale**2) + e_log_jac
    loc_a, scale_a = jnp.full((1, 2), loc, jnp.float32), jnp.full((1, 2), scale, jnp.float32)
    for theta in (jnp.zeros((2, 1)), jnp.zeros((2, 20))):  # SAC's one-piece identity and MNSE's at theta = 0
        h, mass = measures.actuator_entropy(loc_a, scale_a, theta, FLOOR, 0.4, "none")
        np.testing.assert_allclose(np.asarray(h), want, atol=2e-4)
        assert float(jnp.max(mass)) == 0.0


def test_a_map_that_stretches_adds_its_mean_log_slope() -> None:
    """Without an actuator y = f_theta(e): h(Y) = h(E) + E log k(E), E log k by Monte Carlo over the policy."""
    theta = _theta(3)
    h_map = measures.actuator_entropy(LOC, SCALE, theta, FLOOR, 1.0, "none")[0]
    h_id = measures.actuator_entropy(LOC, SCALE, jnp.zeros((3, 1)), 0.0, 1.0, "none")[0]
    e = _samples(2)
    log_k = np.asarray(action_map.log_slopes(theta, FLOOR))[
        np.arange(3), np.asarray(action_map.segment_index(theta, e))
    ]
    np.testing.assert_allclose(np.asarray(h_map - h_id), log_k.mean(0), atol=3e-3)


def test_return_standard_error_is_numpys() -> None:
    from mnse_jax.training.evaluate import return_standard_error

    returns = np.array([12.0, 3.5, -4.0, 30.25, 7.0, 7.0, 100.0])
    want = np.std(returns, ddof=1) / np.sqrt(len(returns))
    np.testing.assert_allclose(float(return_standard_error(jnp.asarray(returns, jnp.float32))), want, rtol=1e-6)
    assert np.isnan(float(return_standard_error(jnp.asarray([5.0]))))


def _batch(n: int = 80, seed: int = 1):
    from mnse_jax.core.types import Transition

    rng = np.random.default_rng(seed)
    f = lambda *shape, lo=None: jnp.asarray(
        rng.uniform(-0.9, 0.9, size=shape) if lo else rng.normal(size=shape), jnp.float32
    )
    return Transition(
        obs=f(n, 3),
        action=f(n, 2, lo=True),
        reward=jnp.zeros(n),
        discount=jnp.ones(n),
        next_obs=f(n, 3),
        extras={"e": f(n, 2, lo=True)},
    )


@pytest.mark.parametrize("algo", ["sac", "mnse"])
def test_agent_update_logs_the_measures_of_its_new_policy_and_map(algo: str) -> None:
    """The update's bin_entropy, actuator_entropy and atom mass are the measures of the new policy (and map) at the
    batch's first 64 states; MNSE's mutual_info_bound is bin_entropy + gap_term."""
    from mnse_jax.agents import mnse as _  # noqa: F401
    from mnse_jax.agents.mnse.agent import make_agent as make_mnse
    from mnse_jax.agents.sac.agent import make_agent as make_sac
    from mnse_jax.agents.sac.agent import make_sac_parts
    from mnse_jax.config import TrainConfig

    config = TrainConfig.from_preset(
        "smoke", env="pointmass", actuator="saturation", eap=0.4, algo=algo, hidden=(16,),
        **({"mnse.inverse_hidden": (16,)} if algo == "mnse" else {}),
    )  # fmt: skip
    agent = (make_mnse if algo == "mnse" else make_sac)(config, 3, 2)
    state = agent.init(jax.random.PRNGKey(0))
    batch = _batch()
    new, metrics = jax.jit(agent.update)(state, batch, jax.random.PRNGKey(3))
    policy = new.sac.policy if algo == "mnse" else new.policy
    theta, floor = (new.theta, config.mnse.slope_floor) if algo == "mnse" else (jnp.zeros((2, 1)), 0.0)
    loc, scale = make_sac_parts(config, 3, 2).policy_net.apply(policy, batch.obs[: measures.MEASURE_STATES])
    h, mass = measures.actuator_entropy(loc, scale, theta, floor, 0.4, "saturation")
    want_bins = measures.inner_bin_entropy(loc, scale, config.mnse.inverse_bins)
    np.testing.assert_allclose(float(metrics["bin_entropy"]), float(jnp.mean(want_bins)), rtol=1e-5)
    np.testing.assert_allclose(float(metrics["actuator_entropy"]), float(jnp.mean(jnp.sum(h, -1))), rtol=1e-5)
    np.testing.assert_allclose(float(metrics["actuator_atom_mass"]), float(jnp.mean(mass)), rtol=1e-5)
    if algo == "mnse":
        bound = float(metrics["bin_entropy"] + metrics["gap_term"])
        np.testing.assert_allclose(float(metrics["mutual_info_bound"]), bound, rtol=1e-6)
