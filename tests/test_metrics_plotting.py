"""metrics.jsonl writer / reader (conversion, durability, truncation) and the learning-curve plots."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from matplotlib.image import imread

from mnse_jax.analysis.plotting import curve, plot_learning_curves, plot_metric_grid
from mnse_jax.analysis.stats import bootstrap_ci
from mnse_jax.core.jsonable import to_jsonable
from mnse_jax.runner.metrics import MetricsWriter, drop_records_after, read_metrics


def _strict_loads(line: str) -> Any:
    """json.loads that rejects the non-standard NaN / Infinity tokens."""

    def bad(tok: str) -> None:
        raise AssertionError(f"non-standard JSON token {tok}")

    return json.loads(line, parse_constant=bad)


# ------------------------------------------------------------------------------------------------ metrics
@pytest.mark.parametrize("jit", [False, True])
def test_to_jsonable_converts_jax_and_numpy(jit: bool) -> None:
    def metrics_fn(x: jax.Array) -> dict[str, Any]:
        return {
            "loss": jnp.mean(x),
            "per_seed": x,
            "count": jnp.int32(7),
            "done": x > 0.5,
            "half": x.astype(jnp.bfloat16),
            "bad": jnp.array([jnp.nan, jnp.inf, -jnp.inf, 1.0]),
        }

    fn = jax.jit(metrics_fn) if jit else metrics_fn
    x = jnp.array([0.25, 0.75, 1.5], jnp.float32)
    raw = fn(x)
    out = to_jsonable({**raw, "np": np.arange(4, dtype=np.uint8).reshape(2, 2), "t": (np.float64(2.5), "s")})
    assert out["loss"] == float(np.asarray(raw["loss"]))  # the exact float32 value, widened losslessly
    assert out["loss"] == pytest.approx(2.5 / 3, rel=1e-6)
    assert type(out["loss"]) is float and type(out["count"]) is int and out["count"] == 7
    assert out["per_seed"] == [0.25, 0.75, 1.5]
    assert out["done"] == [False, True, True]
    assert out["half"] == [0.25, 0.75, 1.5]  # exactly representable in bfloat16
    assert out["bad"] == [None, None, None, 1.0]
    assert out["np"] == [[0, 1], [2, 3]]
    assert out["t"] == [2.5, "s"]
    assert to_jsonable(float("nan")) is None and to_jsonable(np.float32(np.inf)) is None


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ({1: 2.0}, "keys must be str"),
        (object(), "cannot convert"),
        (jax.random.key(0), "PRNG key"),
        (np.array([1 + 2j]), "dtype"),
    ],
)
def test_to_jsonable_rejects(value: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        to_jsonable({"v": value} if not isinstance(value, dict) else value)


def test_writer_round_trip_strict_json_and_fsync(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "run" / "metrics.jsonl"
    synced: list[int] = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd))[1])
    recs = [
        {"env_steps": i * 1000, "eval/episode_return": [float(i), i + 0.5], "alpha": jnp.float32(0.1 * i)}
        for i in range(3)
    ]
    with MetricsWriter(path) as w:
        for r in recs:
            w.write(r)
        assert len(synced) == 3  # one fsync per record, so a killed run keeps every finished line
    with pytest.raises(ValueError, match="closed"):
        w.write({"a": 1})
    lines = path.read_text().splitlines()
    assert len(lines) == 3
    assert [_strict_loads(line) for line in lines] == read_metrics(path)
    got = read_metrics(path)
    assert [g["env_steps"] for g in got] == [0, 1000, 2000]
    assert got[2]["alpha"] == float(np.float32(0.2))
    with MetricsWriter(path) as w:  # reopening appends
        w.write({"env_steps": 3000, "x": float("nan")})
    got = read_metrics(path)
    assert len(got) == 4 and got[3] == {"env_steps": 3000, "x": None}


def test_killed_process_keeps_finished_lines(tmp_path: Path) -> None:
    """SIGKILL right after writing: no buffering can save the lines, only flush + fsync-before-return does."""
    path = tmp_path / "metrics.jsonl"
    code = (
        "import os, signal\n"
        "from mnse_jax.runner.metrics import MetricsWriter\n"
        f"w = MetricsWriter({str(path)!r})\n"
        "for i in range(3): w.write({'env_steps': i})\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120)
    assert proc.returncode == -9, proc.stderr.decode()
    assert [r["env_steps"] for r in read_metrics(path)] == [0, 1, 2]


def test_truncated_last_line(tmp_path: Path) -> None:
    path = tmp_path / "metrics.jsonl"
    with MetricsWriter(path) as w:
        for i in range(3):
            w.write({"env_steps": i})
    with open(path, "a") as f:
        f.write('{"env_steps": 3, "eval/epi')  # killed mid-write
    assert [r["env_steps"] for r in read_metrics(path)] == [0, 1, 2]
    with MetricsWriter(path) as w:  # resumed run: the fragment is trimmed, not glued to the new record
        w.write({"env_steps": 3})
    assert [r["env_steps"] for r in read_metrics(path)] == [0, 1, 2, 3]
    assert path.read_text().count("\n") == 4
    # A complete record lacking only its newline is kept.
    with open(path, "a") as f:
        f.write('{"env_steps": 4}')
    assert read_metrics(path)[-1] == {"env_steps": 4}
    with MetricsWriter(path) as w:
        w.write({"env_steps": 5})
    assert [r["env_steps"] for r in read_metrics(path)] == [0, 1, 2, 3, 4, 5]


def test_read_metrics_errors(tmp_path: Path) -> None:
    path = tmp_path / "m.jsonl"
    path.write_text('{"a": 1}\n{"a": \n{"a": 3}\n')
    with pytest.raises(ValueError, match=r"m.jsonl:2"):
        read_metrics(path)
    path.write_text('{"a": 1}\n[1, 2]\n')
    with pytest.raises(ValueError, match="JSON object"):
        read_metrics(path)
    with pytest.raises(ValueError, match="does not exist"):
        read_metrics(tmp_path / "missing.jsonl")
    with pytest.raises(ValueError, match="directory"):
        MetricsWriter(tmp_path)
    path.write_text("")
    assert read_metrics(path) == []
    with MetricsWriter(tmp_path / "w.jsonl") as w, pytest.raises(ValueError, match="record must be a dict"):
        w.write([1])  # type: ignore[arg-type]


def test_drop_records_after(tmp_path: Path) -> None:
    path = tmp_path / "metrics.jsonl"
    with MetricsWriter(path) as w:
        for i in range(5):
            w.write({"env_steps": [i * 10, i * 10]})
        w.write({"note": "no step"})
    assert drop_records_after(path, key="env_steps", value=20) == 2
    assert [r.get("env_steps") for r in read_metrics(path)] == [[0, 0], [10, 10], [20, 20], None]
    assert drop_records_after(tmp_path / "absent.jsonl", value=0) == 0
    assert not (tmp_path / "absent.jsonl").exists()


# ------------------------------------------------------------------------------------------------ plotting
def _records(k: int, n: int = 5) -> list[dict[str, Any]]:
    """n eval records with k seeds each (returns = step/100 + seed), interleaved with train-only records."""
    out: list[dict[str, Any]] = []
    for i in range(n):
        step = (n - i) * 100  # deliberately unsorted
        ret = [step / 100 + s for s in range(k)] if k > 1 else step / 100
        out.append({"env_steps": step, "eval/episode_return": ret, "loss/critic": [1.0 / step] * max(k, 1)})
        out.append({"env_steps": step + 50, "loss/critic": 0.5})  # no eval key
    return out


def test_curve_mean_and_bands_hand_computed() -> None:
    recs = [*_records(3), {"env_steps": 900, "eval/episode_return": [None, 2.0, 4.0]}]
    xs, mean, lo, hi, k = curve(recs, x="env_steps", y="eval/episode_return", band="minmax")
    np.testing.assert_array_equal(xs, [100, 200, 300, 400, 500, 900])
    np.testing.assert_allclose(mean, [2, 3, 4, 5, 6, 3])  # mean of step/100 + {0, 1, 2}; null seed ignored
    np.testing.assert_allclose(lo, [1, 2, 3, 4, 5, 2])
    np.testing.assert_allclose(hi, [3, 4, 5, 6, 7, 4])
    assert k == 3
    _, mean_ci, lo_ci, hi_ci, _ = curve(recs, x="env_steps", y="eval/episode_return", band="ci")
    np.testing.assert_allclose(mean_ci, mean)
    assert np.all((lo <= lo_ci) & (lo_ci < mean) & (mean < hi_ci) & (hi_ci <= hi))
    assert (lo_ci[0], hi_ci[0]) == bootstrap_ci([1.0, 2.0, 3.0], n_resamples=1000, seed=0)
    _, mean1, lo1, _, k1 = curve(_records(1), x="env_steps", y="eval/episode_return")
    np.testing.assert_allclose(mean1, [1, 2, 3, 4, 5])
    np.testing.assert_array_equal(lo1, mean1)
    assert k1 == 1
    assert curve(recs, x="env_steps", y="missing")[0].size == 0


def _png(path: Path) -> np.ndarray:
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    return img


def test_plot_learning_curves(tmp_path: Path) -> None:
    metrics_path = tmp_path / "run_a" / "metrics.jsonl"
    with MetricsWriter(metrics_path) as w:
        for r in _records(4):
            w.write(r)
    runs = {"mnse": metrics_path, "sac": _records(1), "one": _records(3, n=1), "empty": [{"env_steps": 1}]}
    out = plot_learning_curves(runs, tmp_path / "plots" / "curve.png", title="Hopper")
    assert out == tmp_path / "plots" / "curve.png"
    ci = _png(out)
    out_none = plot_learning_curves(runs, tmp_path / "none.png", title="Hopper", band="none")
    flat = _png(out_none)
    assert ci.shape == flat.shape and not np.array_equal(ci, flat)  # the shaded bands are drawn
    assert not list((tmp_path / "plots").glob(".*tmp*"))  # no temporary file left behind
    # Nothing to plot at all still gives a figure.
    _png(plot_learning_curves({"x": [{"a": 1}]}, tmp_path / "nothing.png"))


def test_plot_metric_grid(tmp_path: Path) -> None:
    recs = [{"env_steps": i, "loss/critic": [1.0 / (i + 1), 2.0], "alpha": 0.1 * i, "entropy": None} for i in range(10)]
    out = plot_metric_grid(recs, tmp_path / "grid.png", keys=["loss/critic", "alpha", "entropy", "missing"], ncols=2)
    img = _png(out)
    out1 = plot_metric_grid(recs, tmp_path / "grid1.png", keys=["alpha"])
    assert _png(out1).shape != img.shape


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda p: plot_learning_curves({}, p / "a.png"), "non-empty"),
        (lambda p: plot_learning_curves({"a": 3}, p / "a.png"), "a run must be"),
        (lambda p: plot_learning_curves({"a": []}, p / "a.png", band="std"), "band"),
        (lambda p: plot_learning_curves({"a": []}, p / "a.svg"), ".png"),
        (lambda p: plot_metric_grid([], p / "a.png", keys=[]), "keys"),
        (lambda p: plot_metric_grid([], p / "a.png", keys="alpha"), "keys"),
        (lambda p: plot_metric_grid([], p / "a.png", keys=["a"], ncols=0), "ncols"),
    ],
)
def test_plot_bad_input(tmp_path: Path, call: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call(tmp_path)
