"""Does the theta update do what MNSE needs? One-step MDP behind an actuator at eap 0.4, fixed inner policy.

Problem: e ~ pi_i (fixed), a = f_theta(e) (N = 20, slope floor 0.1), s' = actuator(a) + SD xi. p_inv is the exact
Bayes posterior over M = 20 bins of e for the current theta (Step 1 solved exactly; smooth in s'). The estimator is
the default, `model`: the pathwise loss through a learned forward model g(s, a) (MLP, fit by MSE on each batch with
its own Adam, from scratch) with the residual trick (losses.mnse.residual_next_state). After STEPS Adam steps on
theta the share of applied actions in the actuator's redundant region must fall and the next-state entropy H(S')
must rise, both measured exactly by quadrature against the identity map.

Checked by hand once for each case: with theta frozen (lr 0) and with the estimator's sign flipped (ascending the
loss), every case of `test_model_estimator_removes_redundancy` fails; the numbers are in the comment above CASES.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from jax.scipy.stats import norm

from mnse_jax.agents.mnse import action_map as am
from mnse_jax.agents.mnse import inverse_dynamics as inv
from mnse_jax.agents.mnse import losses as mnse
from mnse_jax.agents.mnse.forward_model import ForwardModel, model_loss
from mnse_jax.envs.actuators import apply_actuator, redundant_mask

EAP, SD, N_BINS, FLOOR = 0.4, 0.05, 20, 0.1
BATCH, STEPS, THETA_LR, MODEL_LR = 1024, 300, 0.05, 3e-3
GRID = -1.0 + (2.0 * jnp.arange(N_BINS * 8) + 1.0) / (N_BINS * 8)  # e midpoints, 8 per p_inv bin
FINE = -1.0 + (2.0 * jnp.arange(4000) + 1.0) / 4000  # e midpoints for the measurements
S_GRID = jnp.linspace(-1.4, 1.4, 2801)  # s' grid for the entropy integral


def _log_pi(e: jax.Array, mu: float, sig: float) -> jax.Array:
    """Inner log density on [-1, 1], up to a constant: truncated normal, or uniform when sig is inf."""
    return jnp.zeros_like(e) if np.isinf(sig) else norm.logpdf((e - mu) / sig)


def _sample(key: jax.Array, mu: float, sig: float) -> jax.Array:
    if np.isinf(sig):
        return jax.random.uniform(key, (BATCH, 1), minval=-1.0, maxval=1.0)
    return mu + sig * jax.random.truncated_normal(key, (-1 - mu) / sig, (1 - mu) / sig, (BATCH, 1))


def bayes_logits(theta: jax.Array, s_next: jax.Array, kind: str, mu: float, sig: float) -> jax.Array:
    """Exact posterior log-masses over the 20 e-bins given s' (B,) for the current theta. (B, 1, 20)."""
    mean = apply_actuator(am.forward(theta, GRID[:, None], FLOOR)[:, 0], EAP, kind)  # (G,)
    ll = -((s_next[:, None] - mean) ** 2) / (2 * SD**2) + _log_pi(GRID, mu, sig)  # (B, G)
    onehot = jax.nn.one_hot(inv.bin_index(GRID, N_BINS), N_BINS)  # (G, 20)
    ll = ll - ll.max(-1, keepdims=True)
    return jnp.log(jnp.exp(ll) @ onehot + 1e-30)[:, None, :]


def measure(theta: jax.Array, kind: str, mu: float, sig: float) -> tuple[float, float]:
    """(share of applied actions in the redundant region, H(S') in nats) by quadrature over e and s'."""
    w = jnp.exp(_log_pi(FINE, mu, sig))
    w = w / jnp.sum(w)  # (F,)
    a = am.forward(theta, FINE[:, None], FLOOR)[:, 0]  # (F,)
    share = jnp.sum(w * redundant_mask(a, EAP, kind))
    y = apply_actuator(a, EAP, kind)
    dens = w @ norm.pdf((S_GRID[None, :] - y[:, None]) / SD) / SD  # (S,) density of s'
    ds = S_GRID[1] - S_GRID[0]
    ent = -jnp.sum(jnp.where(dens > 0, dens * jnp.log(jnp.maximum(dens, 1e-300)), 0.0)) * ds
    return float(share), float(ent)


@functools.partial(jax.jit, static_argnames=("kind", "mu", "sig", "sign", "lr", "steps", "exact_model"))
def run_theta(
    key: jax.Array,
    kind: str,
    mu: float,
    sig: float,
    sign: float = 1.0,
    lr: float = THETA_LR,
    steps: int = STEPS,
    exact_model: bool = False,
) -> tuple[jax.Array, jax.Array]:
    """`steps` joint steps of the forward model (MSE) and theta (estimator `model`); returns theta and the MSEs.

    ``exact_model`` uses g = the true mean dynamics instead of the fitted MLP (the pathwise gradient itself).
    """
    net = ForwardModel(1, (64, 64))
    obs = jnp.zeros((BATCH, 1))
    theta_tx, model_tx = optax.adam(lr), optax.adam(MODEL_LR)
    theta = am.init_theta(1, N_BINS)
    params = net.init(jax.random.PRNGKey(1), obs, obs)

    def step(carry, k):
        theta, th_opt, params, m_opt = carry
        k1, k2 = jax.random.split(k)
        e_t = _sample(k1, mu, sig)
        a_t = am.forward(theta, e_t, FLOOR)  # (B, 1), what the environment sees
        s_next = apply_actuator(a_t, EAP, kind) + SD * jax.random.normal(k2, a_t.shape)  # (B, 1)
        (mse, _), g = jax.value_and_grad(model_loss, has_aux=True)(params, net.apply, obs, a_t, s_next)
        up, m_opt = model_tx.update(g, m_opt, params)
        params = optax.apply_updates(params, up)
        e = am.inverse(theta, a_t, FLOOR)  # re-inverted, as the agent does
        th0 = jax.lax.stop_gradient(theta)

        def log_pinv_of_action(a):
            model = (
                (lambda aa: apply_actuator(aa, EAP, kind)) if exact_model else (lambda aa: net.apply(params, obs, aa))
            )
            sp = mnse.residual_next_state(model, a, a_t, s_next)
            return inv.log_prob(bayes_logits(th0, sp[:, 0], kind, mu, sig), e)

        gt = jax.grad(mnse.pathwise_theta_loss)(theta, e, log_pinv_of_action, None, FLOOR)
        up, th_opt = theta_tx.update(sign * gt, th_opt, theta)
        return (optax.apply_updates(theta, up), th_opt, params, m_opt), mse

    carry = (theta, theta_tx.init(theta), params, model_tx.init(params))
    (theta, *_), mses = jax.lax.scan(step, carry, jax.random.split(key, steps))
    return theta, mses


# (kind, inner mean, inner sigma, must the redundant share fall?). Measured with seed 0, 300 steps (share, H(S') in
# nats, identity map -> learned map; frozen theta leaves both unchanged, so every case fails frozen):
# - saturation, N(0, 0.2): share 0.045 -> 0.118, H 0.656 -> 0.750; sign flipped: 0.999, H -1.57 (fails).
#   The share RISES here, with the exact model too (0.045 -> 0.049 at 300 steps, 0.064 at 40): stretching the centre
#   separates the bins of a concentrated policy more than the tails lose by saturating, so the gap term's optimum is
#   not the least-saturated map. The test asserts H rises and the share stays below 0.2 (Eq. 13 reached 0.23 on
#   this problem without a floor, and the flipped sign 0.999).
# - saturation, uniform: share 0.600 -> 0.380, H 0.281 -> 0.647; flipped: 0.977, H -0.79 (fails).
# - dead zone, N(0.5, 0.2): share 0.696 -> 0.138, H -0.755 -> 0.122; flipped: 0.012, H -1.16 (fails on H).
#   (Centred at 0, 99.7% of a sigma-0.2 policy is dead and d s'/da = 0 there: no estimator that uses the
#   dynamics' slope has anything to follow, so the concentrated dead-zone case sits at the zone's edge.)
# - dead zone, uniform: share 0.600 -> 0.091, H -0.154 -> 0.761; flipped: 0.955, H -1.33 (fails).
CASES = [
    ("saturation", 0.0, 0.2, False),
    ("saturation", 0.0, float("inf"), True),
    ("deadzone", 0.5, 0.2, True),
    ("deadzone", 0.0, float("inf"), True),
]


@pytest.mark.parametrize(("kind", "mu", "sig", "share_falls"), CASES)
def test_model_estimator_removes_redundancy(kind: str, mu: float, sig: float, share_falls: bool) -> None:
    """The learned map lowers the redundant share (where the gap's optimum does) and raises H(S'); a frozen theta
    (lr 0) or a flipped sign (ascending the loss) fails each case: checked by hand, numbers above."""
    theta, mses = run_theta(jax.random.PRNGKey(0), kind, mu, sig)
    share0, ent0 = measure(am.init_theta(1, N_BINS), kind, mu, sig)
    share, ent = measure(theta, kind, mu, sig)
    assert float(mses[-1]) < 2 * SD**2, mses[-20:]  # the model fit the dynamics (noise floor SD^2)
    if share_falls:
        assert share < 0.8 * share0, (share0, share)
    else:
        assert share < 0.2, (share0, share)
    assert ent > ent0 + 0.05, (ent0, ent)


def test_exact_model_gives_the_exact_gradient() -> None:
    """With g = the true mean dynamics, the model estimator's expectation is the exact grad J (quadrature over e and
    the noise); with a fitted g it is within the tolerance stated in docs/mnse.md."""
    kind, mu, sig = "saturation", 0.0, float("inf")
    theta = jnp.asarray(np.random.default_rng(0).normal(size=(1, N_BINS)) * 0.5, jnp.float32)
    xh, wh = np.polynomial.hermite_e.hermegauss(20)
    nodes = -1.0 + (2.0 * jnp.arange(1200) + 1.0) / 1200
    e_q = jnp.repeat(nodes, len(xh))[:, None]  # (1200 * 20, 1) midpoints in e times Gauss-Hermite in xi
    xi_q = jnp.tile(jnp.asarray(xh, jnp.float32), len(nodes))[:, None]
    w_q = jnp.tile(jnp.asarray(wh / wh.sum(), jnp.float32), len(nodes)) / len(nodes)  # uniform pi_i

    def log_pinv(s_next: jax.Array) -> jax.Array:  # p_inv fixed: the Bayes posterior of `theta`
        return inv.log_prob(bayes_logits(theta, s_next[:, 0], kind, mu, sig), e_q)

    def j(th: jax.Array) -> jax.Array:  # J(theta') = E_e E_xi log p_inv(e | sat(f_theta'(e)) + SD xi)
        return jnp.sum(w_q * log_pinv(apply_actuator(am.forward(th, e_q, FLOOR), EAP, kind) + SD * xi_q))

    a_q = am.forward(theta, e_q, FLOOR)
    s_q = apply_actuator(a_q, EAP, kind) + SD * xi_q

    def model_grad(model) -> jax.Array:
        fn = lambda a: log_pinv(mnse.residual_next_state(model, a, a_q, s_q))
        return -jax.grad(mnse.pathwise_theta_loss)(theta, e_q, fn, w_q, FLOOR)

    jj = jax.jit(j)
    eps = 1e-2
    some = [2, 7, 10, 16]
    fd = np.array([(jj(theta.at[0, i].add(eps)) - jj(theta.at[0, i].add(-eps))) / (2 * eps) for i in some])
    exact = np.asarray(jax.grad(j)(theta))[0]
    np.testing.assert_allclose(exact[some], fd, atol=5e-3 * np.abs(exact).max())
    g_true = np.asarray(jax.jit(model_grad, static_argnums=0)(lambda a: apply_actuator(a, EAP, kind)))[0]
    np.testing.assert_allclose(g_true, exact, atol=1e-6)
    # A fitted g: the MLP of the agent, 1500 Adam steps on (a, s') batches from the current map.
    net, obs = ForwardModel(1, (64, 64)), jnp.zeros((BATCH, 1))
    tx = optax.adam(MODEL_LR)

    def fit(carry, k):
        params, opt = carry
        k1, k2 = jax.random.split(k)
        a = am.forward(theta, jax.random.uniform(k1, (BATCH, 1), minval=-1.0, maxval=1.0), FLOOR)
        s = apply_actuator(a, EAP, kind) + SD * jax.random.normal(k2, a.shape)
        g = jax.grad(lambda p: model_loss(p, net.apply, obs, a, s)[0])(params)
        up, opt = tx.update(g, opt, params)
        return (optax.apply_updates(params, up), opt), None

    params = net.init(jax.random.PRNGKey(1), obs, obs)
    (params, _), _ = jax.lax.scan(
        jax.jit(fit), (params, tx.init(params)), jax.random.split(jax.random.PRNGKey(2), 3000)
    )
    zeros = jnp.zeros_like(a_q)
    g_fit = np.asarray(model_grad(lambda a: net.apply(params, zeros, a)))[0]
    rel = np.linalg.norm(g_fit - exact) / np.linalg.norm(exact)
    cos = float(g_fit @ exact / (np.linalg.norm(g_fit) * np.linalg.norm(exact)))
    print(f"fitted g: rel {rel:.3f} cos {cos:.3f}")
    assert rel < 0.3 and cos > 0.98, (rel, cos)  # docs/mnse.md: the error of a fitted g is mostly a scale
