"""The PNGs in the paper's layout, from a figure's collected runs (`summary.collect`): one panel per environment.

Figure 4: final evaluation return against EAP per algorithm (IQM with its 95 % interval as error bars);
Figure 3: learning curves per algorithm (mean over seeds, shaded min-max); Figure 5: final return against N.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from experiments.paper.summary import group_of, label


def _panels(envs: list[str]) -> tuple[Figure, list[Any]]:
    cols = min(len(envs), 3)
    rows = math.ceil(len(envs) / cols)
    fig = Figure(figsize=(4.8 * cols, 3.8 * rows), layout="constrained")
    return fig, [fig.add_subplot(rows, cols, i + 1) for i in range(len(envs))]


def _save(fig: Figure, path: Path) -> Path:
    tmp = path.with_suffix(".tmp.png")
    FigureCanvasAgg(fig).print_png(str(tmp))
    os.replace(tmp, path)
    return path


def _by_x(runs: list[dict], stats: dict, env: str, algo: str, key: str) -> tuple[list, list, list, list]:
    """x values (EAP or N) and the IQM with its interval of `algo` on `env`, from the statistics per group."""
    xs = sorted({r[key] for r in runs if r["env"] == env and label(r) == algo})
    pts = []
    for x in xs:
        g = group_of(next(r for r in runs if r["env"] == env and r[key] == x))
        s = stats.get(g, {}).get("algos", {}).get(algo)
        if s is not None:
            pts.append((x, s["iqm"], *s["iqm_ci"]))
    return [list(c) for c in zip(*pts, strict=True)] if pts else ([], [], [], [])


def plot(figure: str, runs: list[dict], stats: dict, path: Path) -> Path:
    """Write `figure`'s PNG to `path`."""
    runs = [r for r in runs if not r["job"].endswith("-select")]
    envs = sorted({r["env"] for r in runs}) or ["(no runs)"]
    algos = sorted({label(r) for r in runs})
    fig, axes = _panels(envs)
    for ax, env in zip(axes, envs, strict=True):
        for algo in algos:
            if figure == "fig3":
                mine = [r for r in runs if r["env"] == env and label(r) == algo and r["eval_return"]]
                if not mine:
                    continue
                n = min(len(r["eval_return"]) for r in mine)
                y = np.array([[np.nan if v is None else v for v in r["eval_return"][:n]] for r in mine], float)
                x = np.asarray(mine[0]["env_steps"][:n], float)
                ax.plot(x, np.nanmean(y, 0), label=f"{algo} ({len(mine)})")
                ax.fill_between(x, np.nanmin(y, 0), np.nanmax(y, 0), alpha=0.2)
            else:
                key = "eap" if figure == "fig4" else "N"
                xs, mid, lo, hi = _by_x(runs, stats, env, algo, key)
                if xs:
                    err = [np.subtract(mid, lo), np.subtract(hi, mid)]
                    ax.errorbar(xs, mid, yerr=err, marker="o", capsize=3, label=algo)
        ax.set_title(env)
        ax.set_xlabel({"fig3": "env steps", "fig4": "effective action proportion", "fig5": "N (map pieces)"}[figure])
        ax.set_ylabel("evaluation return")
        if figure == "fig4":
            ax.invert_xaxis()  # the paper: from full control (1.0) to 10 %
        if figure == "fig5":
            ax.set_xscale("log")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    band = "mean, shaded min-max over seeds" if figure == "fig3" else "IQM with 95 % stratified bootstrap interval"
    fig.suptitle(f"{figure} ({band})")
    return _save(fig, path)
