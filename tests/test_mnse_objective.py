"""theta's objective: the joint loss (Eq. 9) against finite differences, no gain from re-binning, and a multi-state
toy where reward and entropy pull apart; the applied-action bookkeeping (Eq. 8) in SAC's losses.

The two mechanism tests run the old objective (the gap alone, on re-inverted inner actions: `mnse.objective=paper`)
beside the new one, so each shows the failure that the fix removes: with the fix reverted (the joint loss given the
re-inverted e, or its Q term dropped) the new objective's assertions fail as the old one's numbers do (checked by
hand once; the numbers are in the comments).
"""

from __future__ import annotations

import functools
import re

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from batches import random_batch
from jax.scipy.stats import norm

from mnse_jax.agents.mnse import action_map as am
from mnse_jax.agents.mnse import inverse_dynamics as inv
from mnse_jax.agents.mnse import losses as mnse
from mnse_jax.agents.sac.losses import make_sac_losses
from mnse_jax.core.networks import GaussianPolicy, TwinQ, init_actor_critic
from mnse_jax.envs.actuators import apply_actuator

EAP, SD, M, FLOOR = 0.4, 0.05, 20, 0.1
GRID = -1.0 + (2.0 * jnp.arange(M * 8) + 1.0) / (M * 8)  # e (or a) midpoints, 8 per bin


@pytest.mark.parametrize("jit", [False, True], ids=["eager", "jit"])
def test_joint_loss_gradient_matches_finite_differences(jit: bool) -> None:
    """-grad of the joint surrogate is grad_theta [mean Q(f(e_p)) + alpha mean L(f(e_s))] (central differences)."""
    rng = np.random.default_rng(0)
    theta = jnp.asarray(rng.normal(size=(2, M)) * 0.5, jnp.float32)
    e_p = jnp.asarray(rng.uniform(-0.95, 0.95, size=(64, 2)), jnp.float32)
    e_s = jnp.asarray(rng.uniform(-0.95, 0.95, size=(64, 2)), jnp.float32)
    q_fn = lambda a: -jnp.sum((a - 0.3) ** 2, axis=-1)  # (B,)
    l_fn = lambda a: -jnp.sum(jnp.sin(3.0 * a) ** 2, axis=-1)  # (B,)
    alpha = jnp.asarray(0.5)

    def loss(th: jax.Array) -> jax.Array:
        return mnse.joint_theta_loss(th, e_p, q_fn, e_s, l_fn, alpha, FLOOR)[0]

    def objective(th: jax.Array) -> jax.Array:  # an independent computation of the same objective
        q = jnp.mean(q_fn(am.forward(th, e_p, FLOOR)))
        return q + alpha * jnp.mean(l_fn(am.forward(th, e_s, FLOOR)))

    grad = jax.jit(jax.grad(loss)) if jit else jax.grad(loss)
    g = -np.asarray(grad(theta))
    eps = 1e-2
    th64 = np.asarray(theta, np.float64)
    for d, i in [(0, 3), (0, 11), (1, 7), (1, 18)]:
        plus, minus = th64.copy(), th64.copy()
        plus[d, i] += eps
        minus[d, i] -= eps
        fd = (float(objective(jnp.asarray(plus, jnp.float32))) - float(objective(jnp.asarray(minus, jnp.float32)))) / (
            2 * eps
        )
        np.testing.assert_allclose(g[d, i], fd, atol=2e-3 * np.abs(g).max() + 1e-5)
    value, parts = mnse.joint_theta_loss(theta, e_p, q_fn, e_s, l_fn, alpha, FLOOR)
    np.testing.assert_allclose(-float(value), float(objective(theta)), rtol=1e-6)
    assert set(parts) == {"theta_q", "theta_gap"}


def _bayes_logits(s_next: jax.Array, a_grid: jax.Array, w_grid: jax.Array, bins: jax.Array) -> jax.Array:
    """Exact posterior log-masses P(bin | s') (B, 1, M) for next states s' = sat(a) + SD xi, a on a weighted grid
    whose points fall in `bins` (the bin of the inner action each grid point is labelled with)."""
    ll = -((s_next[:, None] - apply_actuator(a_grid, EAP, "saturation")[None, :]) ** 2) / (2 * SD**2)  # (B, G)
    ll = ll + jnp.log(w_grid)[None, :]
    ll = ll - ll.max(-1, keepdims=True)
    return jnp.log(jnp.exp(ll) @ jax.nn.one_hot(bins, M) + 1e-30)[:, None, :]


def _bin_entropy(e: jax.Array) -> float:
    p = np.bincount(np.asarray(inv.bin_index(e[:, 0], M)), minlength=M) / e.shape[0]
    return float(-np.sum(p[p > 0] * np.log(p[p > 0])))


@functools.partial(jax.jit, static_argnames=("joint",))
def _fixed_data_run(key: jax.Array, joint: bool) -> tuple[jax.Array, jax.Array, jax.Array]:
    """300 theta steps against a fixed replay of applied actions a ~ N(0, 0.09^2) behind saturation at eap 0.4,
    p_inv the exact Bayes posterior of the inner actions each objective trains on. Returns (theta, e used at the
    start, e used at the end)."""
    k1, k2 = jax.random.split(key)
    a = jnp.clip(0.09 * jax.random.normal(k1, (4096, 1)), -1.0, 1.0)  # the stored applied actions, fixed
    s_next = apply_actuator(a, EAP, "saturation") + SD * jax.random.normal(k2, a.shape)  # (B, 1), fixed
    e_stored = a  # collected through the identity map: the inner actions the policy sampled
    w_grid = norm.pdf(GRID / 0.09)  # the data's density of a on the grid
    tx = optax.adam(0.05)
    theta = am.init_theta(1, M)

    def used_e(th: jax.Array) -> jax.Array:
        return e_stored if joint else am.inverse(th, a, FLOOR)

    def step(carry: tuple, _: None) -> tuple[tuple, None]:
        th, opt = carry
        th0 = jax.lax.stop_gradient(th)
        e = used_e(th0)
        # p_inv fit exactly (Eq. 11 at its optimum) on the e this objective uses: grid points labelled alike.
        grid_bins = inv.bin_index(GRID if joint else am.inverse(th0, GRID[:, None], FLOOR)[:, 0], M)

        def log_pinv_of_action(x: jax.Array) -> jax.Array:
            sp = mnse.residual_next_state(lambda y: apply_actuator(y, EAP, "saturation"), x, a, s_next)
            return inv.log_prob(_bayes_logits(sp[:, 0], GRID, w_grid, grid_bins), e)

        if joint:
            zero_q = lambda x: jnp.zeros(x.shape[:-1])
            g = jax.grad(lambda t: mnse.joint_theta_loss(t, e, zero_q, e, log_pinv_of_action, 1.0, FLOOR)[0])(th)
        else:
            g = jax.grad(mnse.pathwise_theta_loss)(th, e, log_pinv_of_action, None, FLOOR)
        up, opt = tx.update(g, opt, th)
        return (optax.apply_updates(th, up), opt), None

    (theta_end, _), _ = jax.lax.scan(step, (theta, tx.init(theta)), None, length=300)
    return theta_end, used_e(theta), used_e(theta_end)


def _gap_on_data(e: jax.Array, key: jax.Array, label_grid: jax.Array) -> float:
    """The gap term E log p_inv(bin(e) | s') on the fixed data, p_inv the exact posterior for these labels."""
    k1, k2 = jax.random.split(key)
    a = jnp.clip(0.09 * jax.random.normal(k1, (4096, 1)), -1.0, 1.0)
    s_next = apply_actuator(a, EAP, "saturation") + SD * jax.random.normal(k2, a.shape)
    logits = _bayes_logits(s_next[:, 0], GRID, norm.pdf(GRID / 0.09), inv.bin_index(label_grid, M))
    return float(jnp.mean(inv.log_prob(logits, e)))


def test_no_gain_from_rebinning_the_same_applied_actions() -> None:
    """With the applied actions held fixed H(S') cannot change. The old objective still 'gains': re-inverting the
    same a with a moving theta lumps them into fewer bins (measured: gap -0.372 -> -0.001, bin entropy 1.37 -> 0.006).
    The joint objective trains on the stored inner actions, so the bin entropy and the gap stay exactly where they
    were. With the fix reverted (the joint loss given am.inverse(theta, a)) it fails as the old one does."""
    key = jax.random.PRNGKey(0)
    for joint in (False, True):
        theta, e0, e1 = _fixed_data_run(key, joint)
        labels0 = GRID
        labels1 = GRID if joint else am.inverse(theta, GRID[:, None], FLOOR)[:, 0]
        g0, g1 = _gap_on_data(e0, key, labels0), _gap_on_data(e1, key, labels1)
        h0, h1 = _bin_entropy(e0), _bin_entropy(e1)
        if joint:
            assert h1 == h0 and abs(g1 - g0) < 1e-6, (h0, h1, g0, g1)
            assert float(jnp.max(jnp.abs(theta))) > 0.1  # theta did move: only the applied actions it maps move
        else:
            assert g1 > g0 + 0.15 and h1 < h0 - 0.5, (g0, g1, h0, h1)  # the spurious gain the fix removes


TARGETS = jnp.asarray([-0.6, -0.2, 0.2, 0.6])  # per state: the best actuator output y; u* = EAP * y
SIGMA, ALPHA = 0.09, 0.05


def _toy_measure(theta: jax.Array, mu: jax.Array) -> tuple[float, float]:
    """(expected reward, saturated share) of the 4-state toy by quadrature over the inner Gaussian N(mu_s, SIGMA)."""
    x, w = np.polynomial.hermite_e.hermegauss(64)
    e = jnp.clip(mu[:, None] + SIGMA * jnp.asarray(x)[None, :], -1.0, 1.0)  # (S, Q)
    a = am.forward(theta, e.reshape(-1, 1), FLOOR).reshape(e.shape)
    y = apply_actuator(a, EAP, "saturation")
    w = jnp.asarray(w / w.sum())
    reward = jnp.mean(jnp.sum(w * -((y - TARGETS[:, None]) ** 2), axis=-1))
    share = jnp.mean(jnp.sum(w * (jnp.abs(a) > EAP), axis=-1))
    return float(reward), float(share)


@functools.partial(jax.jit, static_argnames=("joint",))
def _toy_run(key: jax.Array, joint: bool) -> tuple[jax.Array, jax.Array]:
    """A 4-state one-step problem (reward -(y - target_s)^2, y = sat(a) at eap 0.4), an inner policy N(mu_s, 0.09)
    whose means an actor trains on Q = the reward, and a shared map theta trained on the gap alone (old) or on
    Q + alpha * gap (joint). p_inv is the exact Bayes posterior per state, s' = (s, y + SD xi). Returns (theta, mu)."""
    batch = 256
    theta, mu = am.init_theta(1, M), EAP * TARGETS  # the inner means start at the best inner actions
    th_tx, mu_tx = optax.adam(0.05), optax.adam(0.01)

    def q_fn(a: jax.Array) -> jax.Array:  # (S, B, 1) -> (S, B): the exact one-step Q
        return -((apply_actuator(a[..., 0], EAP, "saturation") - TARGETS[:, None]) ** 2)

    def step(carry: tuple, k: jax.Array) -> tuple[tuple, None]:
        th, th_opt, mu, mu_opt = carry
        k1, k2, k3 = jax.random.split(k, 3)
        e = jnp.clip(mu[:, None, None] + SIGMA * jax.random.normal(k1, (4, batch, 1)), -1.0, 1.0)  # (S, B, 1)
        xi = SD * jax.random.normal(k2, e.shape)
        th0, mu0 = jax.lax.stop_gradient((th, mu))
        grid_w = norm.pdf((GRID[None, :] - mu0[:, None]) / SIGMA)  # (S, G) the inner density per state
        grid_a = am.forward(th0, GRID[:, None], FLOOR)[:, 0]  # (G,)

        def log_pinv_of_action(a: jax.Array, e_: jax.Array) -> jax.Array:  # (S, B, 1) -> (S, B)
            s_next = apply_actuator(a, EAP, "saturation") + xi
            logits = jax.vmap(lambda sp, w: _bayes_logits(sp[:, 0], grid_a, w, inv.bin_index(GRID, M)))(s_next, grid_w)
            return inv.log_prob(logits, e_)

        flat = lambda f: lambda a: f(a.reshape(4, batch, 1)).reshape(-1)
        e_flat = e.reshape(-1, 1)
        lp = flat(lambda a: log_pinv_of_action(a, e))
        if joint:
            g = jax.grad(lambda t: mnse.joint_theta_loss(t, e_flat, flat(q_fn), e_flat, lp, ALPHA, FLOOR)[0])(th)
        else:
            g = jax.grad(mnse.pathwise_theta_loss)(th, e_flat, lp, None, FLOOR)
        up, th_opt = th_tx.update(g, th_opt, th)
        th = optax.apply_updates(th, up)
        # The actor: the reparameterized sample through the new map, Q only (sigma is pinned).
        eps = jax.random.normal(k3, (4, batch, 1))
        actor = lambda m: -jnp.mean(q_fn(am.forward(th, jnp.clip(m[:, None, None] + SIGMA * eps, -1, 1), FLOOR)))
        up, mu_opt = mu_tx.update(jax.grad(actor)(mu), mu_opt, mu)
        return (th, th_opt, optax.apply_updates(mu, up), mu_opt), None

    carry = (theta, th_tx.init(theta), mu, mu_tx.init(mu))
    (theta, _, mu, _), _ = jax.lax.scan(step, carry, jax.random.split(key, 300))
    return theta, mu


def test_joint_objective_keeps_the_reward_where_the_gap_alone_gives_it_up() -> None:
    """Reward and entropy pull apart: the gap alone stretches the centre of the map (more next-state entropy for a
    narrow policy), which saturates more and loses reward; with Q in theta's objective the map keeps the reward.
    Measured (seed 0, 300 steps; expected reward, saturated share): identity map -0.049, 0.012; the gap alone
    -0.080, 0.071; joint -0.016, 0.003 (its map flattens the centre, which lowers the applied noise of the pinned
    sigma). Dropping the Q term of the joint loss makes it the old objective, so the assertions then fail."""
    key = jax.random.PRNGKey(0)
    r0, s0 = _toy_measure(am.init_theta(1, M), EAP * TARGETS)
    r_old, s_old = _toy_measure(*_toy_run(key, False))
    r_new, s_new = _toy_measure(*_toy_run(key, True))
    msg = dict(identity=(r0, s0), old=(r_old, s_old), joint=(r_new, s_new))
    assert r_new > r_old + 0.005 and s_new < s_old - 0.02, msg
    assert r_new > r0 - 0.01, msg  # the joint map costs (almost) no reward against the identity


def test_applied_entropy_bookkeeping_is_eq8() -> None:
    """With log_det_fn the actor's log-density is log pi(a|s) = log pi_i(e|s) - log|df/de| (Eq. 8, computed by
    action_map.log_prob_env_action); without it the inner one, bitwise as before."""
    policy_net, q_net = GaussianPolicy(2, (16,), "relu"), TwinQ((16,), "relu")
    policy, q = init_actor_critic(policy_net, q_net, jax.random.PRNGKey(0), 3, 2)
    losses = make_sac_losses(policy_net.apply, q_net.apply, gamma=0.99, reward_scale=1.0, target_entropy=-2.0)
    theta = jnp.asarray(np.random.default_rng(1).normal(size=(2, M)), jnp.float32)
    obs, key = jnp.ones((5, 3)), jax.random.PRNGKey(2)
    fwd = lambda e: am.forward(theta, e, FLOOR)
    log_det = lambda e: am.log_det_jacobian(theta, e, FLOOR)
    _, inner = losses.actor(policy, q, 0.1, obs, key, fwd)
    _, applied = losses.actor(policy, q, 0.1, obs, key, fwd, log_det)
    np.testing.assert_array_equal(inner["e"], applied["e"])
    expected = am.log_prob_env_action(theta, inner["log_prob"], inner["e"], FLOOR)
    np.testing.assert_allclose(applied["log_prob"], expected, rtol=1e-6)
    assert float(jnp.max(jnp.abs(applied["log_prob"] - inner["log_prob"]))) > 0.1


@pytest.mark.parametrize("objective", ["paper", "joint"])
def test_agent_fits_p_inv_on_the_inner_action_its_objective_names(objective: str) -> None:
    """joint: p_inv's NLL is on the stored inner action extras["e"] (Algorithm 1, line 6); paper: on f^{-1}(a_t)
    under the current map. The batch's stored e differs from f^{-1}(a), so the two cannot be confused."""
    from mnse_jax.agents.mnse.agent import make_agent as make_mnse
    from mnse_jax.config import TrainConfig

    config = TrainConfig.from_preset(
        "smoke", algo="mnse", env="onestep", hidden=(16,), **{"mnse.objective": objective, "mnse.inverse_hidden": [16]}
    )
    agent = make_mnse(config, 3, 2)
    state = agent.init(jax.random.PRNGKey(0))
    state = state.replace(theta=jnp.asarray(np.random.default_rng(0).normal(size=(2, M)), jnp.float32))
    batch = random_batch(32, 3, 2)
    _, metrics = jax.jit(agent.update)(state, batch, jax.random.PRNGKey(3))
    net = inv.InverseDynamics(2, M, (16,), jax.nn.relu)
    logits = net.apply(state.inverse, batch.obs, batch.next_obs)
    nll = {
        "joint": -jnp.mean(inv.log_prob(logits, batch.extras["e"])),
        "paper": -jnp.mean(inv.log_prob(logits, am.inverse(state.theta, batch.action, FLOOR))),
    }
    np.testing.assert_allclose(metrics["inv_nll"], nll[objective], rtol=1e-5)
    assert abs(float(nll["joint"] - nll["paper"])) > 1e-3
    assert ("theta_q" in metrics) == (objective == "joint")
    for key in ("applied_entropy", "inner_entropy", "map_log_det"):
        assert np.isfinite(float(metrics[key])), key


def test_objective_and_entropy_keys_are_validated() -> None:
    """One-line errors naming the bad value and what is allowed; the joint objective needs the model estimator."""
    from mnse_jax.config import ConfigError, TrainConfig

    cases = {
        "mnse.objective": ("both", "mnse.objective='both' is not allowed; allowed: paper, joint"),
        "mnse.entropy": ("env", "mnse.entropy='env' is not allowed; allowed: inner, applied"),
    }
    for key, (value, message) in cases.items():
        with pytest.raises(ConfigError) as err:
            TrainConfig.from_preset("smoke", algo="mnse", **{key: value})
        assert str(err.value) == message
    with pytest.raises(
        ConfigError, match=re.escape("mnse.theta_estimator='paper' does not fit mnse.objective='joint'")
    ):
        TrainConfig.from_preset("smoke", algo="mnse", **{"mnse.objective": "joint", "mnse.theta_estimator": "paper"})
    with pytest.raises(ConfigError, match=re.escape("mnse.theta_lr=-1.0 is out of range; allowed: >= 0")):
        TrainConfig.from_preset("smoke", algo="mnse", **{"mnse.theta_lr": -1.0})


@pytest.mark.parametrize("keys", [{}, {"mnse.entropy": "inner"}, {"mnse.objective": "paper"}], ids=str)
def test_frozen_identity_map_gives_sacs_update_on_the_same_state_batch_and_key(keys: dict) -> None:
    """With theta_lr=0 the MNSE update's SAC part is SAC's update (state, batch and key alike) and theta stays the
    identity, so `mnse_frozen` differs from SAC only in its random streams: the init key is split for p_inv and the
    joint objective draws its policy sample from the update key first. Three updates, so Adam's moments count too."""
    import chex

    from mnse_jax.agents.mnse.agent import make_agent as make_mnse
    from mnse_jax.agents.sac.agent import make_agent as make_sac
    from mnse_jax.config import TrainConfig
    from mnse_jax.core.types import Transition

    common = dict(env="onestep", hidden=(16,))
    mnse_config = TrainConfig.from_preset(
        "smoke", algo="mnse", **common, **{"mnse.theta_lr": 0.0, "mnse.inverse_hidden": [16], **keys}
    )
    sac_config = TrainConfig.from_preset("smoke", algo="sac", **common)
    assert mnse_config.sac == sac_config.sac and mnse_config.replace(algo="sac", mnse=sac_config.mnse) == sac_config
    mnse_agent, sac_agent = make_mnse(mnse_config, 3, 2), make_sac(sac_config, 3, 2)
    mnse_state = mnse_agent.init(jax.random.PRNGKey(0))
    sac_state = mnse_state.sac
    theta0 = mnse_state.theta
    rng = np.random.default_rng(1)
    obs = jnp.asarray(rng.normal(size=(32, 3)), jnp.float32)
    key = jax.random.PRNGKey(5)
    a_mnse, _ = mnse_agent.act(mnse_state, obs, key)
    np.testing.assert_allclose(a_mnse, sac_agent.act(sac_state, obs, key)[0], atol=1e-6)  # f = identity
    mnse_random, sac_random = mnse_agent.random_act(mnse_state, key, 4)[0], sac_agent.random_act(sac_state, key, 4)[0]
    np.testing.assert_allclose(mnse_random, sac_random, atol=1e-6)  # the identity map rounds in the last bit
    mnse_update, sac_update = jax.jit(mnse_agent.update), jax.jit(sac_agent.update)
    joint = mnse_config.mnse.objective == "joint"
    for i in range(3):
        e = jnp.asarray(rng.uniform(-0.9, 0.9, size=(32, 2)), jnp.float32)
        batch = Transition(
            obs=jnp.asarray(rng.normal(size=(32, 3)), jnp.float32),
            action=e,  # what the identity map applied
            reward=jnp.asarray(rng.normal(size=32), jnp.float32),
            discount=jnp.ones(32),
            next_obs=jnp.asarray(rng.normal(size=(32, 3)), jnp.float32),
            extras={"e": e},
        )
        key = jax.random.PRNGKey(10 + i)
        mnse_state, _ = mnse_update(mnse_state, batch, key)
        sac_state, _ = sac_update(sac_state, batch, jax.random.split(key)[1] if joint else key)
        np.testing.assert_array_equal(mnse_state.theta, theta0)
        chex.assert_trees_all_close(mnse_state.sac, sac_state, rtol=1e-5, atol=1e-6)
