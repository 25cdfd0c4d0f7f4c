"""Records MNSE's update outputs (new state and metrics of two successive updates) for each objective and estimator.

    python tests/data/mnse_update_reference.py   # from the repository root: writes mnse_update_reference.npz here

tests/test_mnse_update_reference.py checks that the agent's update still gives these outputs (to float tolerance)
on the same state, batch and key, so that a change that shares computation inside the update cannot change it.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import jax
import numpy as np

HERE = Path(__file__).resolve().parent
OUT = HERE / "mnse_update_reference.npz"
SIZES = {"obs": 5, "act": 3, "batch": 32}
BASE = {
    "env": "pointmass",
    "algo": "mnse",
    "eap": 0.5,
    "hidden": (16, 16),
    "mnse.inverse_hidden": (16, 16),
    "mnse.mapping_bins": 5,
    "mnse.inverse_bins": 6,
    "mnse.theta_lr": 0.01,
}
CASES: dict[str, dict[str, Any]] = {
    "joint": {},
    "joint_applied_target": {"mnse.inverse_target": "applied", "mnse.gap_weight": 0.5, "mnse.entropy": "inner"},
    "paper_model": {"mnse.objective": "paper", "mnse.entropy": "inner"},
    "paper_eq13": {
        "mnse.objective": "paper",
        "mnse.theta_estimator": "paper",
        "mnse.theta_baseline": "mean",
        "mnse.gap_reward": True,
    },
    "paper_score": {"mnse.objective": "paper", "mnse.theta_estimator": "score", "mnse.inverse_target": "applied"},
}


def outputs(case: str) -> dict[str, np.ndarray]:
    """Every leaf of the state and the metrics after each of two updates of `case`, keyed `step/path`."""
    sys.path.insert(0, str(HERE.parent))
    from batches import random_batch

    from mnse_jax import TrainConfig
    from mnse_jax.agents.mnse.agent import make_agent

    config = TrainConfig.from_preset("smoke", batch_size=SIZES["batch"], **BASE, **CASES[case])
    agent = make_agent(config, SIZES["obs"], SIZES["act"])
    state = agent.init(jax.random.PRNGKey(0))
    update = jax.jit(agent.update)
    out: dict[str, np.ndarray] = {}
    for step in range(2):
        batch = random_batch(SIZES["batch"], SIZES["obs"], SIZES["act"], seed=10 + step)
        state, metrics = update(state, batch, jax.random.PRNGKey(100 + step))
        for path, leaf in jax.tree_util.tree_flatten_with_path(state)[0]:
            out[f"{step}/state{jax.tree_util.keystr(path)}"] = np.asarray(leaf)
        for name, value in metrics.items():
            out[f"{step}/metric/{name}"] = np.asarray(value)
    return out


def main() -> None:
    record = {f"{case}|{k}": v for case in CASES for k, v in outputs(case).items()}
    np.savez_compressed(OUT, **record)
    print(f"wrote {len(record)} arrays to {OUT}")


if __name__ == "__main__":
    main()
