"""Runs sharded over fake CPU devices (in a subprocess: the device count is fixed when jax starts), and `devices`.

Bitwise equality holds for what does not depend on how many runs a device vmaps: `init`, `prefill`, the padding
runs (copies of the last run) and a resumed sharded run. The chunk's floats do depend on it already on one device
(on main, run 3 of `seeds=4` and `seed=3 seeds=1` differ in the last bits after one chunk: XLA's CPU kernels for a
vmapped batch of 4 and of 1 sum in different orders),
so sharded chunk metrics are compared with one-device ones to float32 rounding (rtol 1e-3 over two chunks: an
evaluation return amplifies a last-bit difference); `devices=1` runs today's program unchanged.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.config.cli import parse_args

ROOT = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT), "XLA_FLAGS": ""}


@pytest.fixture(scope="module")
def sharded(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("sharded")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "tests/data/sharded_runs.py"), str(out)],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=600,
        cwd=ROOT,
    )
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line, proc.stderr[-3000:]
    return json.loads(line[len("RESULT ") :])


def _close(a: list[dict], b: list[dict], n: int) -> None:
    assert [r["chunk"] for r in a] == [r["chunk"] for r in b]
    for ra, rb in zip(a, b, strict=True):
        assert ra.keys() == rb.keys()
        for k, v in ra.items():
            x, y = np.asarray(v, dtype=float), np.asarray(rb[k], dtype=float)
            assert x.shape == y.shape == ((n,) if k != "chunk" and k != "env_steps" else ())
            np.testing.assert_allclose(x, y, rtol=1e-3, atol=1e-5, err_msg=k)


def test_sharded_state_and_program(sharded):
    assert sharded["devices"] == 4
    assert sharded["prefill_bitwise"] and sharded["padding_is_last_run"]
    assert sharded["collectives"] == []  # every device trains its runs alone
    assert sharded["sharding"] == "P('runs',)"


def test_sharded_metrics_match_one_device(sharded):
    _close(sharded["two"], sharded["one"], 3)  # 3 runs on 2 devices (one padding run, not in the rows)
    _close(sharded["four4"], sharded["one4"], 4)  # 4 runs on 4 devices
    assert sharded["layout"] == {
        "processes": 1,
        "devices": 2,
        "platform": "cpu",
        "runs": 3,
        "padded_runs": 4,
        "padding": 1,
        "runs_per_device": 2,
    }


def test_resume_of_a_sharded_run(sharded):
    assert sharded["split"] == sharded["two"]  # bitwise: the same sharded executables
    refusal = sharded["refusal"]
    assert refusal and "\n" not in refusal and "laid out over 1 process(es) x 2 device(s)" in refusal
    assert "devices=2" in refusal


@pytest.mark.parametrize("value", [0, -1, True, 1.5])
def test_bad_devices_are_refused(value):
    with pytest.raises(ConfigError, match="devices="):
        TrainConfig(devices=value)


def test_devices_key_on_the_command_line():
    assert parse_args(["devices=2"]).devices == 2 and parse_args([]).devices is None
    with pytest.raises(ConfigError):
        parse_args(["devices=many"])
    with pytest.raises(ConfigError, match="distributed="):
        parse_args(["distributed=maybe"])
    proc = subprocess.run(
        [sys.executable, "-m", "mnse_jax.train", "devices=0"], capture_output=True, text=True, env=_env(), cwd=ROOT
    )
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1


def test_more_devices_than_there_are(tmp_path):
    from mnse_jax.runner.sharding import select_devices

    with pytest.raises(ConfigError, match=r"devices=64 is more than the \d+ local"):
        select_devices(TrainConfig(devices=64))


def test_cluster_detection():
    from mnse_jax.runner.distributed import cluster_in_environment

    assert not cluster_in_environment({})
    assert cluster_in_environment({"JAX_COORDINATOR_ADDRESS": "h:1234"})
    assert cluster_in_environment({"SLURM_JOB_ID": "7", "SLURM_NTASKS": "2"})
    assert not cluster_in_environment({"SLURM_JOB_ID": "7", "SLURM_NTASKS": "1"})


def test_two_processes_through_jax_distributed(sharded, tmp_path):
    """Two processes of 2 fake CPU devices each (a localhost coordinator; gloo does the CPU's cross-process
    collectives): one run over 4 devices, process 0 writing the rows, orbax writing both processes' shards."""
    import socket

    with socket.socket() as s:
        s.bind(("localhost", 0))
        port = s.getsockname()[1]
    keys = "preset=smoke algo=sac env=pointmass num_envs=8 hidden=[32,32] total_steps=1200 learning_starts=400"
    keys += " log_every=400 eval_every=800 checkpoint_every=400 progress=false seeds=3 distributed=auto"
    procs = []
    for i in range(2):
        env = {**_env(), "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
        env.update(JAX_COORDINATOR_ADDRESS=f"localhost:{port}", JAX_NUM_PROCESSES="2", JAX_PROCESS_ID=str(i))
        cmd = [sys.executable, "-m", "mnse_jax.train", *keys.split(), f"run_dir={tmp_path / 'run'}"]
        procs.append(
            subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        )
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs[0][1][-2000:] + outs[1][1][-2000:]
    from mnse_jax.runner.metrics import read_metrics

    rows = [
        {k: v for k, v in r.items() if k not in ("env_steps_per_s", "time_s")}
        for r in read_metrics(tmp_path / "run/metrics.jsonl")
    ]
    _close(rows, sharded["one"], 3)
    layout = json.loads((tmp_path / "run/layout.json").read_text())
    assert (layout["processes"], layout["devices"], layout["padding"]) == (2, 4, 1)
    assert sorted(p.name for p in (tmp_path / "run/checkpoints").iterdir()) == ["1", "2"]
