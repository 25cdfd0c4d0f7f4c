"""XLA's cost analysis of each part of one SAC or MNSE update, against the fused update (where MNSE's cost goes).

    python -m benchmarks.update_parts --out results/update_parts_cpu            # ant sizes, batch 256, 256x256
    python -m benchmarks.update_parts --algos sac,mnse+mnse.objective=paper --obs 4 --act 2 --batch 8 --hidden 16 \
        --out /tmp/p

Each part of the update is built from the agent's loss functions and compiled on its own, with the sizes and the
parameters of `agent.init`: SAC's critic, actor and temperature steps, the Polyak target and the entropy measures;
MNSE's inverse-dynamics step, forward-model step, theta step (with its policy sample) and diagnostics (p_inv's
logits at the new model, log p_inv, the lag metrics, the slopes). Printed per part: XLA's FLOPs and bytes and the
part's share of their sum; then the fused `agent.update`'s FLOPs against the sum (what XLA already shares or fuses
across parts). The matrix products of the fused update are also counted per network layer from its jaxpr
(`benchmarks.repeats`): how many each layer computes, and the FLOPs of exact repeats (same inputs, same
parameters), the most that sharing could save without changing an output. Writes `--out/update_parts.json` with
its provenance. Parts are rebuilt from the loss functions, not from the agent's closures, so the per-part numbers
describe the update as the losses define it; the fused number is the agent's.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import optax

from benchmarks import repeats
from benchmarks.records import write_record
from benchmarks.throughput.settings import hidden_sizes
from benchmarks.update_cost import parse_entry, zero_batch
from mnse_jax import TrainConfig
from mnse_jax.agents.mnse import action_map, inverse_dynamics
from mnse_jax.agents.mnse.forward_model import ForwardModel, model_loss
from mnse_jax.agents.mnse.inverse_target import lag_metrics, make_log_pinv
from mnse_jax.agents.mnse.losses import inverse_dynamics_loss, joint_theta_gradient, residual_next_state
from mnse_jax.agents.mnse.measures import make_measures
from mnse_jax.agents.sac.agent import make_sac_parts
from mnse_jax.agents.sac.config import actuator_log_slope
from mnse_jax.agents.sac.losses import make_sac_losses
from mnse_jax.core.networks import ACTIVATIONS
from mnse_jax.core.update import apply_gradient, gradient_update, polyak
from mnse_jax.training.off_policy import make_agent

Part = tuple[Callable[..., Any], tuple[Any, ...]]


def sac_parts(config: TrainConfig, obs: int, act: int, state: Any, batch: Any, theta: jax.Array | None) -> dict:
    """SAC's steps as separate programs; `theta` (MNSE) puts the map into the critic target and the actor."""
    sac = make_sac_parts(config, obs, act)
    losses = make_sac_losses(
        sac.policy_net.apply,
        sac.q_net.apply,
        gamma=config.gamma,
        reward_scale=config.reward_scale,
        target_entropy=config.sac.target_entropy_for(act, actuator_log_slope(config)),
    )
    floor = config.mnse.slope_floor
    identity_map = jnp.zeros((act, 1), jnp.float32)
    mapped = theta is not None
    theta = identity_map if theta is None else theta
    action_fn = (lambda e: action_map.forward(theta, e, floor)) if mapped else (lambda e: e)
    log_det = (lambda e: action_map.log_det_jacobian(theta, e, floor)) if mapped else None
    loss_log_det = log_det if mapped and config.mnse.entropy == "applied" else None
    critic = gradient_update(losses.critic, optax.adam(config.critic_lr))
    actor = gradient_update(losses.actor, optax.adam(config.actor_lr))
    alpha = gradient_update(losses.alpha, optax.adam(config.sac.alpha_lr))
    measure = make_measures(config, sac.policy_net.apply, floor)
    key, temp = jax.random.PRNGKey(2), jnp.exp(state.log_alpha)

    def actor_part(policy: Any, policy_opt: Any, q: Any, obs_b: jax.Array) -> Any:
        out = actor(policy, policy_opt, q, temp, obs_b, key, action_fn, loss_log_det)
        return out if log_det is None else (out, jnp.mean(log_det(out[3]["e"])))

    return {
        "critic": (
            lambda q, q_opt, p, tq, b: critic(q, q_opt, p, tq, temp, b, key, action_fn, loss_log_det),
            (state.q, state.q_opt, state.policy, state.target_q, batch),
        ),
        "actor": (actor_part, (state.policy, state.policy_opt, state.q, batch.obs)),
        "alpha": (alpha, (state.log_alpha, state.alpha_opt, jnp.zeros(config.batch_size))),
        "target": (lambda t, q: polyak(t, q, config.tau), (state.target_q, state.q)),
        "measures": (measure, (state.policy, batch.obs, theta)),
    }


def mnse_parts(config: TrainConfig, obs: int, act: int, state: Any, batch: Any) -> dict[str, Part]:
    """MNSE's own steps (inverse dynamics, forward model, theta, diagnostics) as separate programs."""
    mc, floor = config.mnse, config.mnse.slope_floor
    if mc.theta_estimator != "model":
        raise ValueError(f"mnse.theta_estimator={mc.theta_estimator!r}: update_parts covers only 'model'")
    sac = make_sac_parts(config, obs, act)
    inverse_net = inverse_dynamics.InverseDynamics(
        act, mc.inverse_bins, tuple(mc.inverse_hidden), ACTIVATIONS[config.activation]
    )
    model_net = ForwardModel(obs, tuple(mc.inverse_hidden))
    inverse_step = gradient_update(
        lambda p, *a: inverse_dynamics_loss(p, inverse_net.apply, *a), optax.adam(mc.inverse_lr)
    )
    model_step = gradient_update(lambda p, *a: model_loss(p, model_net.apply, *a), optax.adam(mc.inverse_lr))
    theta_tx, joint = optax.adam(mc.theta_lr), mc.objective == "joint"
    e_stored = batch.extras["e"]

    def theta_part(theta: jax.Array, theta_opt: Any, policy: Any, q: Any, log_alpha: jax.Array, inv: Any, model: Any):
        pinv = make_log_pinv(mc.inverse_target, theta, floor, mc.inverse_bins)
        e = e_stored if joint else action_map.inverse(theta, batch.action, floor)  # (B, A)

        def log_pinv_of_action(a: jax.Array) -> jax.Array:  # (B,)
            s_next = residual_next_state(
                lambda x: model_net.apply(model, batch.obs, x), a, batch.action, batch.next_obs
            )
            return pinv(inverse_net.apply(inv, batch.obs, s_next), e)

        if not joint:
            loss = lambda th: -jnp.mean(log_pinv_of_action(action_map.forward(th, e, floor)))
            return apply_gradient(theta_tx, theta, theta_opt, jax.grad(loss)(theta))
        e_policy, _ = sac.sample(policy, batch.obs, jax.random.PRNGKey(3))  # (B, A)
        q_of_action = lambda a: jnp.min(sac.q_net.apply(q, batch.obs, a), axis=0)  # (B,)
        grad, metrics = joint_theta_gradient(
            theta, e_policy, q_of_action, e_stored, log_pinv_of_action, jnp.exp(log_alpha), floor, mc.gap_weight
        )
        return apply_gradient(theta_tx, theta, theta_opt, grad), metrics

    def diagnostics(theta: jax.Array, inv: Any) -> dict[str, jax.Array]:
        pinv = make_log_pinv(mc.inverse_target, theta, floor, mc.inverse_bins)
        e_current = action_map.inverse(theta, batch.action, floor)  # (B, A)
        logits = inverse_net.apply(inv, batch.obs, batch.next_obs)  # (B, A, M)
        k = action_map.slopes(theta, floor)
        gap = jnp.mean(pinv(logits, e_stored if joint else e_current))
        return {**lag_metrics(pinv, logits, e_stored, e_current), "gap": gap, "kmin": k.min(), "kmax": k.max()}

    def inverse_part(inv: Any, inv_opt: Any, theta: jax.Array) -> Any:
        e = e_stored if joint else action_map.inverse(theta, batch.action, floor)  # (B, A)
        target = batch.action if mc.inverse_target == "applied" else e
        return inverse_step(inv, inv_opt, batch.obs, batch.next_obs, target)

    s = state
    return {
        "inverse": (inverse_part, (s.inverse, s.inverse_opt, s.theta)),
        "model": (model_step, (s.model, s.model_opt, batch.obs, batch.action, batch.next_obs)),
        "theta": (theta_part, (s.theta, s.theta_opt, s.sac.policy, s.sac.q, s.sac.log_alpha, s.inverse, s.model)),
        "diagnostics": (diagnostics, (s.theta, s.inverse)),
    }


def cost(fn: Callable[..., Any], args: tuple[Any, ...]) -> dict[str, float]:
    """XLA's FLOPs and bytes accessed of `fn` compiled for `args`."""
    c = jax.jit(fn).lower(*args).compile().cost_analysis()
    c = c[0] if isinstance(c, list) else c
    return {"flops": float(c["flops"]), "bytes_accessed": float(c.get("bytes accessed", 0.0))}


def analyse(config: TrainConfig, obs: int, act: int) -> dict[str, Any]:
    """Per-part and fused costs of one update, and the fused update's matrix products per network layer."""
    agent = make_agent(config, obs, act)
    state, batch = agent.init(jax.random.PRNGKey(0)), zero_batch(config, obs, act)
    mnse = config.algo == "mnse"
    if config.algo not in ("sac", "mnse"):
        raise ValueError(f"algo={config.algo!r}: update_parts covers sac and mnse")
    sac_state = state.sac if mnse else state
    parts = sac_parts(config, obs, act, sac_state, batch, state.theta if mnse else None)
    if mnse:
        parts = {**mnse_parts(config, obs, act, state, batch), **parts}
    costs = {name: cost(fn, args) for name, (fn, args) in parts.items()}
    total = {k: sum(c[k] for c in costs.values()) for k in ("flops", "bytes_accessed")}
    for c in costs.values():
        c["flops_share"] = c["flops"] / total["flops"]
    args = (state, batch, jax.random.PRNGKey(1))
    fused = cost(agent.update, args)
    nets = {"policy": sac_state.policy, "critic": sac_state.q}
    if mnse:
        nets.update(inverse=state.inverse, **({"model": state.model} if hasattr(state, "model") else {}))
    dots = repeats.dot_products(agent.update, *args, names=repeats.kernel_names(nets))
    return {
        "parts": costs,
        "sum_of_parts": total,
        "fused": {**fused, "over_sum_of_parts": fused["flops"] / total["flops"]},
        "dot_products": dots,
        "exact_repeat_flops": sum(r["repeat_flops"] for r in dots.values()),
    }


def report(entry: str, r: dict[str, Any], base_flops: float) -> str:
    """The printed table of one entry."""
    lines = [f"{entry}: {'part':12s} {'MFLOP':>9s} {'MB':>8s} {'share':>6s}"]
    for name, c in r["parts"].items():
        lines.append(f"  {name:12s} {c['flops'] / 1e6:9.1f} {c['bytes_accessed'] / 1e6:8.2f} {c['flops_share']:6.1%}")
    f, s = r["fused"], r["sum_of_parts"]
    lines.append(f"  {'sum':12s} {s['flops'] / 1e6:9.1f} {s['bytes_accessed'] / 1e6:8.2f}")
    lines.append(
        f"  {'fused':12s} {f['flops'] / 1e6:9.1f} {f['bytes_accessed'] / 1e6:8.2f}"
        f"  fused/sum {f['over_sum_of_parts']:.3f}"
    )
    lines.append(f"  fused / first entry's fused: {f['flops'] / base_flops:.3f}")
    lines.append(
        f"  matrix products (jaxpr): {'layer':28s} {'dots':>5s} {'MFLOP':>8s} {'repeats':>8s} {'rep. MFLOP':>10s}"
    )
    for layer, d in r["dot_products"].items():
        lines.append(
            f"  {'':25s} {layer:28s} {d['dots']:5d} {d['flops'] / 1e6:8.1f}"
            f" {d['repeats']:8d} {d['repeat_flops'] / 1e6:10.2f}"
        )
    lines.append(f"  exact repeats: {r['exact_repeat_flops'] / 1e6:.2f} MFLOP")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algos", default="sac,mnse", help="comma-separated entries algo[+key=value...] (sac, mnse)")
    parser.add_argument("--obs", type=int, default=27, help="observation size (ant: 27)")
    parser.add_argument("--act", type=int, default=8, help="action size (ant: 8)")
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--hidden", default="256,256", help="hidden widths of every network")
    parser.add_argument("--out", required=True, type=Path)
    a = parser.parse_args(argv)
    entries = [x for x in a.algos.split(",") if x]
    bad = [x for x in entries if x.split("+")[0] not in ("sac", "mnse")]
    if not entries or bad:
        parser.error(f"--algos={a.algos!r}: allowed are comma-separated entries of sac and mnse")
    hidden = tuple(int(w) for w in a.hidden.split(","))
    results: dict[str, Any] = {}
    for entry in entries:
        algo, overrides = parse_entry(entry)
        keys = {**hidden_sizes(algo, hidden), **overrides}
        config = TrainConfig.from_preset("fast", env="ant", algo=algo, batch_size=a.batch, **keys)
        try:
            results[entry] = analyse(config, a.obs, a.act)
        except ValueError as err:
            print(f"error: --algos entry {entry!r}: {err}", file=sys.stderr)
            raise SystemExit(2) from None
        print(report(entry, results[entry], results[entries[0]]["fused"]["flops"]))
    sizes = {"obs": a.obs, "act": a.act, "batch": a.batch, "hidden": list(hidden)}
    return write_record(a.out, "update_parts.json", "benchmarks.update_parts", argv, sizes=sizes, algos=results)


if __name__ == "__main__":
    main()
