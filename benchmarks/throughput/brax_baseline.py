"""The baseline: Brax's own SAC trainer (`brax.training.agents.sac.train`) at our settings."""

from __future__ import annotations

import argparse
import functools
import time
from collections.abc import Callable
from typing import Any

import jax

from benchmarks.throughput.harness import median
from benchmarks.throughput.settings import ints, train_config


def brax_case(a: argparse.Namespace, n: int, ratio: float) -> dict[str, Any]:
    """Brax's `brax.training.agents.sac.train` at the same settings; median `training/sps` after epoch 1.

    Benchmark-only changes to Brax, none inside its timed epochs: `brax_shim` (jax >= 0.11), its evaluator
    replaced by a no-op (its `training/sps` excludes evaluation anyway), and `observation_size` precomputed
    with `jax.eval_shape` instead of Brax's unjitted reset (tens of seconds for MJX ant).
    """
    from benchmarks import brax_shim

    shim_used = brax_shim.install()
    import brax.envs
    from brax.training import acting
    from brax.training.agents.sac import train as brax_sac

    from mnse_jax.envs import PointMass

    env = PointMass() if a.train_env == "pointmass" else brax.envs.get_environment(a.train_env, backend="mjx")
    obs_size = int(jax.eval_shape(env.reset, jax.random.PRNGKey(0)).obs.shape[-1])
    env.__class__ = type(type(env).__name__, (type(env),), {"observation_size": property(lambda self: obs_size)})
    vector_steps = train_config(a, "sac", n, ratio, 1).steps_per_chunk
    epochs = 1 + a.repeats
    sps: list[float] = []

    def progress(step: int, metrics: dict[str, Any]) -> None:
        if "training/sps" in metrics:  # absent from the initial (step 0) call
            sps.append(float(metrics["training/sps"]))

    original, start = acting.Evaluator, time.perf_counter()
    acting.Evaluator = _NoEvaluator
    try:
        brax_sac.train(
            environment=env,
            num_timesteps=n + epochs * vector_steps * n,
            episode_length=a.episode_length,
            num_envs=n,
            num_eval_envs=1,
            learning_rate=3e-4,
            discounting=0.99,
            seed=0,
            batch_size=a.batch_size,
            num_evals=epochs + 1,
            normalize_observations=True,
            reward_scaling=1.0,
            tau=0.005,
            min_replay_size=n,
            max_replay_size=a.buffer_size,
            grad_updates_per_step=round(n * ratio),
            deterministic_eval=True,
            network_factory=_brax_networks(tuple(ints(a.hidden))),
            progress_fn=progress,
        )
    finally:
        acting.Evaluator = original
    updates = vector_steps * round(n * ratio)
    steady = sps[1:] or sps
    return {
        "env_steps_per_s": median(steady),
        "ms_per_update": 1e3 * vector_steps * n / median(steady) / updates,
        "epoch_sps": sps,
        "env_steps_per_epoch": vector_steps * n,
        "updates_per_epoch": updates,
        "wall_s": time.perf_counter() - start,
        "shim_used": shim_used,
    }


class _NoEvaluator:
    """Stands in for Brax's `acting.Evaluator` during the benchmark: passes the training metrics through."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def run_evaluation(self, params: Any, training_metrics: dict, aggregate_episodes: bool = True) -> dict:
        return dict(training_metrics)


def _brax_networks(hidden: tuple[int, ...]) -> Callable[..., Any]:
    from brax.training.agents.sac import networks as sac_networks

    return functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=hidden)
