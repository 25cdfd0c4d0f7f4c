"""`map.png`'s curves against an independent computation (numpy interpolation of the softmax knots, the actuators'
closed forms), the picture's panels, and a run's learning curve: one line per seed for few seeds, a band with many."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mnse_jax.analysis.map_plot import map_curves, plot_map
from mnse_jax.analysis.plotting import FEW_SEEDS, plot_run_curves, run_curves_figure, seed_curves


def numpy_map(theta: np.ndarray, e: np.ndarray) -> np.ndarray:
    """f_theta(e) per dimension: the piecewise-linear map of [0, 1] with knot values cumsum(softmax(theta))."""
    mass = np.exp(theta - theta.max(axis=1, keepdims=True))
    mass /= mass.sum(axis=1, keepdims=True)  # (act_dim, N)
    knots = np.concatenate([np.zeros((theta.shape[0], 1)), np.cumsum(mass, axis=1)], axis=1)  # (act_dim, N+1)
    grid = np.linspace(0.0, 1.0, theta.shape[1] + 1)
    return np.stack([2.0 * np.interp((e + 1) / 2, grid, k) - 1.0 for k in knots], axis=1)  # (P, act_dim)


@pytest.mark.parametrize("kind", ["saturation", "deadzone", "none"])
def test_map_curves_match_numpy_and_the_actuators_closed_forms(kind: str) -> None:
    theta = np.random.default_rng(0).normal(size=(3, 7))
    eap = 0.4
    e, u, y, oracle = map_curves(theta, kind, eap, points=101)
    np.testing.assert_allclose(u, numpy_map(theta, e), atol=2e-6)
    x = u / eap
    expected = {
        "saturation": np.clip(x, -1, 1),
        "deadzone": np.sign(x) * np.maximum(np.abs(x) - (1 / eap - 1), 0),
        "none": u,
    }[kind]
    np.testing.assert_allclose(y, expected, atol=2e-5)
    oracle_expected = {"saturation": eap * e, "deadzone": np.sign(e) * (1 - eap + eap * np.abs(e)), "none": e}[kind]
    np.testing.assert_allclose(oracle, oracle_expected, atol=1e-6)


def test_the_identity_map_at_the_start() -> None:
    e, u, _, _ = map_curves(np.zeros((2, 20)), "saturation", 0.5, points=41)
    np.testing.assert_allclose(u, np.stack([e, e], axis=1), atol=1e-6)


def test_plot_map_draws_a_panel_per_action_dimension(tmp_path: Path) -> None:
    thetas = np.random.default_rng(1).normal(size=(2, 5, 6))
    out = plot_map(thetas, tmp_path / "map.png", kind="saturation", eaps=[0.4, 0.4], labels=["seed 0", "seed 1"])
    image = np.asarray(Image.open(out).convert("RGB"))
    assert image.shape[1] > image.shape[0] and image.std() > 10  # 4 columns, 2 rows: wider than tall


def records(runs: int) -> list[dict]:
    rng = np.random.default_rng(runs)
    rows = []
    for k in range(1, 7):
        row = {"env_steps": 1000 * k, "train/episode_return": rng.normal(size=runs).tolist()}
        if k % 2 == 0:
            row["eval/episode_return"] = rng.normal(size=runs).tolist()
        rows.append(row)
    rows[0]["train/episode_return"][0] = None  # a chunk without a finished episode in run 0
    return rows


def test_seed_curves_keep_each_run() -> None:
    rows = records(2)
    xs, values = seed_curves(rows, x="env_steps", y="eval/episode_return")
    np.testing.assert_array_equal(xs, [2000, 4000, 6000])
    np.testing.assert_array_equal(values, [rows[k]["eval/episode_return"] for k in (1, 3, 5)])
    _, train = seed_curves(rows, x="env_steps", y="train/episode_return")
    assert train.shape == (6, 2) and np.isnan(train[0, 0]) and np.isfinite(train[0, 1])


@pytest.mark.parametrize("runs", [1, 2, FEW_SEEDS + 2])
def test_the_learning_curve_has_training_and_evaluation_lines_per_seed_or_a_band(runs: int) -> None:
    ax = run_curves_figure(records(runs), title="r").axes[0]
    labels = [line.get_label() for line in ax.get_lines()]
    bands = len(ax.collections)  # fill_between
    if runs == 1:
        assert labels == ["training episodes", "evaluation (deterministic)"] and bands == 0
        assert "one run" in ax.get_title()
    elif runs <= FEW_SEEDS:
        assert len(labels) == 2 * runs and bands == 0 and "one line per run" in ax.get_title()
    else:
        assert len(labels) == 2 and bands == 2 and f"mean over {runs} runs" in ax.get_title()
    assert "min-max over seeds" not in ax.get_title()


def test_plot_run_curves_writes_a_png(tmp_path: Path) -> None:
    out = plot_run_curves(records(1), tmp_path / "learning_curve.png")
    assert np.asarray(Image.open(out).convert("RGB")).std() > 10
