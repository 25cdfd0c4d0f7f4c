"""Episodes of a loaded policy on its run's own evaluation environment, with what rendering them needs.

The loop is the evaluation's (`training.evaluate`): the same environment stack (actuator, EAP, time limit, solver
settings), the same reset keys (`Policy.episode_keys`), the same masking after an episode's first `done`, so the
deterministic return of episode i is the one the run's last evaluation computed for it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mnse_jax.config import TrainConfig
from mnse_jax.envs import Env, make
from mnse_jax.envs.eap_state import with_eap
from mnse_jax.policy.network import Policy
from mnse_jax.training.base import env_kwargs


@dataclass(frozen=True)
class Episodes:
    """N episodes of T steps (arrays step-major: (T + 1, N, ...) for states, (T, N) for per-step values)."""

    env: Env
    returns: np.ndarray  # (N,) undiscounted return up to and including the first done
    lengths: np.ndarray  # (N,) steps up to and including the first done
    rewards: np.ndarray  # (T, N)
    alive: np.ndarray  # (T, N) 1 while the episode runs (the step that ends it included)
    redundant: np.ndarray  # (T, N) share of action components in the actuator's redundant (saturated) region
    states: dict[str, np.ndarray]  # what the renderer reads, from the reset state on: (T + 1, N, ...)

    def redundant_share(self, i: int) -> float:
        """Episode i's mean redundant share over its steps."""
        n = int(self.lengths[i])
        return float(np.mean(self.redundant[:n, i])) if n else 0.0


def eval_env(config: TrainConfig, episodes: int) -> Env:
    """The run's evaluation environment (no auto-reset), as `training.base.make_envs` builds it."""
    return make(config.env, auto_reset=False, **env_kwargs(config, episodes))


def render_fields(pipeline_state: Any, obs: jax.Array) -> dict[str, jax.Array]:
    """The parts of a state a frame is drawn from: joint positions (and mocap bodies, body frames) of a physics
    state, the point mass's position and goal, or the observation of a state-less env."""
    ps = pipeline_state
    if ps is None:
        return {"obs": obs}
    if hasattr(ps, "goal") and hasattr(ps, "pos"):  # PointMass
        return {"pos": ps.pos, "goal": ps.goal}
    out = {"qpos": ps.q if hasattr(ps, "q") else ps.qpos}
    for name in ("mocap_pos", "mocap_quat", "body_pos"):
        if hasattr(ps, name):
            out[name] = getattr(ps, name)
    if hasattr(ps, "x") and hasattr(ps.x, "pos"):  # a brax state: the body frames the HTML viewer draws
        out["x_pos"], out["x_rot"] = ps.x.pos, ps.x.rot
    return out


def rollout(policy: Policy, episodes: int = 1, *, key: jax.Array | None = None, steps: int | None = None) -> Episodes:
    """The first `episodes` of the evaluation at the policy's step (its reset keys) with the deterministic policy, or
    with the stochastic one when `key` is given; `steps` cuts them short (None: the config's episode length).

    The program is laid out as the trainer's evaluation is: every evaluation episode and the entropy's start states
    reset in one batch, every evaluation episode stepped in one batch, under a run axis of one. On a chaotic
    environment (ant's contacts) a program that batches otherwise rounds differently and its episodes drift apart.
    """
    config = policy.config
    if not 1 <= episodes <= config.eval_episodes:
        raise ValueError(f"episodes={episodes} is not allowed; allowed: 1..{config.eval_episodes} (eval_episodes)")
    env = eval_env(config, config.eval_episodes + config.nse_states)
    length = steps or config.episode_length or _entry_length(config.env)
    eval_key = jnp.asarray(policy.leaves["eval_key"])
    probe_key, _ = jax.random.split(jax.random.fold_in(eval_key, 7))
    reset_keys = jnp.concatenate([policy.episode_keys(), jax.random.split(probe_key, config.nse_states)])
    eap = config.run_eaps[policy.run] if config.eaps is not None else None
    first_n = lambda tree: jax.tree.map(lambda x: x[:episodes], tree)

    def run_one(leaves: dict[str, Any], keys: jax.Array, act_key: jax.Array) -> tuple[Any, Any, Any]:
        state = jax.tree.map(lambda x: x[: config.eval_episodes], jax.vmap(env.reset)(keys))
        if eap is not None:  # an EAP sweep: this run's EAP, as evaluation sets it
            state = with_eap(state, eap)

        def body(carry: tuple[Any, jax.Array, jax.Array], t: jax.Array) -> tuple[Any, dict[str, jax.Array]]:
            state, alive, total = carry
            if key is None:
                action = policy.mode_fn(leaves, state.obs)
            else:
                action = policy.act_fn(leaves, state.obs, jax.random.fold_in(act_key, t))
            nxt = jax.vmap(env.step)(state, action)
            out = {"reward": nxt.reward, "alive": alive, "redundant": nxt.info["redundant_fraction"]}
            out = first_n({**out, "render": render_fields(nxt.pipeline_state, nxt.obs)})
            return (nxt, alive * (1.0 - nxt.done), total + alive * nxt.reward), out  # summed as evaluation sums

        alive = jnp.ones((config.eval_episodes,))
        (_, _, total), per_step = jax.lax.scan(body, (state, alive, jnp.zeros_like(alive)), jnp.arange(length))
        return first_n(render_fields(state.pipeline_state, state.obs)), first_n(total), per_step

    run = jax.jit(jax.vmap(run_one))  # the run axis of one, as the trainer's programs have
    one = lambda x: jnp.asarray(x)[None]
    act_key = jax.random.PRNGKey(0) if key is None else key
    out = jax.device_get(run(jax.tree.map(one, policy.leaves), one(reset_keys), one(act_key)))
    first, total, per_step = jax.tree.map(lambda x: x[0], out)
    alive = np.asarray(per_step["alive"])
    rewards = np.asarray(per_step["reward"])
    states = {k: np.concatenate([np.asarray(first[k])[None], np.asarray(v)]) for k, v in per_step["render"].items()}
    return Episodes(
        env=env,
        returns=np.asarray(total),
        lengths=np.sum(alive, axis=0).astype(int),
        rewards=rewards,
        alive=alive,
        redundant=np.asarray(per_step["redundant"]),
        states=states,
    )


def _entry_length(env: str) -> int:
    from mnse_jax.envs.registry import get

    return get(env).episode_length
