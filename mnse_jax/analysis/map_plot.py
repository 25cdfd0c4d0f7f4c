"""`map.png` of an MNSE run: what the learned action map f_theta does, per action dimension.

Each panel is one action dimension over the inner action e in [-1, 1]: the learned map u = f_theta(e) of every run
(one line per run, at most `MAX_RUNS`), the actuator's output y = actuator(f_theta(e)) through it (dashed), and the
oracle map (`envs.actuators.oracle_map`, dotted), the known map onto the actuator's effective inputs under which
y = e. A map that has learned to skip the actuator's redundant inputs approaches the oracle; the identity is where
it starts. The maps are read from the run's `policy.msgpack`, written at the end of a run (its last state).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from mnse_jax.analysis.plotting import _save

MAP_FILE = "map.png"
MAX_RUNS = 5  # runs drawn per panel


def map_curves(
    theta: np.ndarray, kind: str, eap: float, slope_floor: float = 0.0, points: int = 201
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(e, u = f_theta(e), y = actuator(u), oracle(e)) on `points` values of e in [-1, 1], for theta (act_dim, N);
    u and y are (points, act_dim), e and oracle (points,)."""
    import jax.numpy as jnp

    from mnse_jax.agents.mnse import action_map
    from mnse_jax.envs.actuators import apply_actuator, oracle_map

    e = np.linspace(-1.0, 1.0, points)  # (P,)
    grid = jnp.broadcast_to(jnp.asarray(e, jnp.float32)[:, None], (points, theta.shape[0]))  # (P, act_dim)
    u = action_map.forward(jnp.asarray(theta, jnp.float32), grid, slope_floor)  # (P, act_dim)
    y = apply_actuator(u, eap, kind)
    return e, np.asarray(u), np.asarray(y), np.asarray(oracle_map(jnp.asarray(e), eap, kind))


def plot_map(
    thetas: np.ndarray,
    out_png: str | Path,
    *,
    kind: str,
    eaps: list[float],
    labels: list[str],
    slope_floor: float = 0.0,
    title: str = "",
) -> Path:
    """map.png of `thetas` (runs, act_dim, N), run i behind actuator `kind` at `eaps[i]`; returns the PNG path."""
    runs, act_dim = thetas.shape[0], thetas.shape[1]
    shown = min(runs, MAX_RUNS)
    ncols = min(act_dim, 4)
    nrows = math.ceil(act_dim / ncols)
    fig = Figure(figsize=(3.2 * ncols, 2.8 * nrows + 0.6), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    curves = [map_curves(thetas[i], kind, eaps[i], slope_floor) for i in range(shown)]
    for d, ax in enumerate(axes.ravel()):
        if d >= act_dim:
            ax.set_visible(False)
            continue
        for i, (e, u, y, _) in enumerate(curves):
            (line,) = ax.plot(e, u[:, d], linewidth=1.4, label=f"f_theta(e), {labels[i]}" if d == 0 else None)
            ax.plot(
                e,
                y[:, d],
                linestyle="--",
                linewidth=1.0,
                color=line.get_color(),
                label=f"actuator(f_theta(e)), {labels[i]}" if d == 0 else None,
            )
        e, oracle = curves[0][0], curves[0][3]
        ax.plot(e, oracle, linestyle=":", color="black", linewidth=1.2, label="oracle map" if d == 0 else None)
        ax.set_title(f"action dimension {d}", fontsize=9)
        ax.set_xlabel("inner action e", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    more = f"; {shown} of {runs} runs drawn" if runs > shown else ""
    fig.suptitle(f"{title} learned action map (actuator {kind}){more}", fontsize=10)
    fig.legend(loc="outside lower center", ncols=min(3, 2 * shown + 1), fontsize=7)
    return _save(fig, out_png)


def plot_map_of_run(run_dir: str | Path) -> Path:
    """`RUN_DIR/map.png` from the run's `policy.msgpack` (an MNSE run's); returns the PNG path."""
    from mnse_jax.config.files import config_from_yaml
    from mnse_jax.envs import registry
    from mnse_jax.policy.network import EXPORT_FILE, read_export

    run_dir = Path(run_dir)
    text, _, _, leaves = read_export(run_dir / EXPORT_FILE)
    config = config_from_yaml(text, "policy config")
    kind = registry.get(config.env).actuator if config.actuator == "default" else config.actuator
    eaps = [float(v) for v in np.atleast_1d(config.run_labels["run_eap"])]  # one per run
    labels = [
        f"seed {s}" + (f", eap {e:g}" if config.sweep_leaf == "eap" else "")
        for s, e in zip(config.run_seeds, eaps, strict=True)
    ]
    thetas = np.asarray(leaves["agent/theta"])  # (runs, act_dim, N)
    title = f"{config.env} mnse eap {config.eap:g}:" if config.sweep_leaf != "eap" else f"{config.env} mnse:"
    return plot_map(
        thetas,
        run_dir / MAP_FILE,
        kind=kind,
        eaps=eaps,
        labels=labels,
        slope_floor=config.mnse.slope_floor,
        title=title,
    )
