"""tools/device_jobs.sh: `job NAME SECONDS 'COMMAND'` packs the job's folder (less checkpoints) into $OUT."""

from __future__ import annotations

import os
import shutil
import subprocess
import tarfile
import time
import uuid
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "tools" / "device_jobs.sh"
JOBS_ROOT = Path("/tmp/jobs")  # where the script puts every job's folder

pytestmark = pytest.mark.skipif(
    not all(shutil.which(tool) for tool in ("bash", "tar", "timeout")), reason="needs bash, tar and timeout"
)


@pytest.fixture
def name():
    """A job name no other test (or run) uses; its folder under /tmp/jobs is removed afterwards."""
    job = f"pytest-{uuid.uuid4().hex[:12]}"
    yield job
    shutil.rmtree(JOBS_ROOT / job, ignore_errors=True)


def job(out: Path, name: str, seconds: int, command: str) -> subprocess.CompletedProcess:
    """`source device_jobs.sh; job NAME SECONDS COMMAND` under bash with OUT=out; its return code is job's."""
    out.mkdir(parents=True, exist_ok=True)
    return subprocess.run(
        ["bash", "-c", 'source "$0" && job "$1" "$2" "$3"', str(SCRIPT), name, str(seconds), command],
        env={**os.environ, "OUT": str(out)},
        capture_output=True,
        text=True,
        timeout=60,
    )


def members(archive: Path) -> dict[str, bytes | None]:
    """Path -> content of each file in the archive (None for folders)."""
    with tarfile.open(archive, "r:gz") as tar:
        return {m.name.removeprefix("./"): tar.extractfile(m).read() if m.isfile() else None for m in tar.getmembers()}


def test_job_packs_its_folder_and_log_without_checkpoints(tmp_path, name):
    out = tmp_path / "out"
    command = (
        "echo hello from the job; echo 42 > $JOB/result.txt; "
        "mkdir -p $JOB/checkpoints/7 && echo weights > $JOB/checkpoints/x && echo more > $JOB/checkpoints/7/y"
    )
    proc = job(out, name, 30, command)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"== {name} rc=0" in proc.stdout and "hello from the job" in proc.stdout  # the log's tail is echoed
    files = members(out / f"{name}.tgz")
    assert files[f"{name}/result.txt"] == b"42\n"
    assert b"hello from the job" in files[f"{name}/log.txt"]
    assert not [path for path in files if "checkpoints" in path], sorted(files)
    assert all(path == name or path.startswith(f"{name}/") for path in files), sorted(files)
    assert (JOBS_ROOT / name / "checkpoints" / "x").exists()  # only left out of the archive


def test_job_past_its_limit_returns_124_and_still_packs_what_it_wrote(tmp_path, name):
    out = tmp_path / "out"
    command = "echo before > $JOB/before.txt; echo started; sleep 30; echo after > $JOB/after.txt"
    start = time.perf_counter()
    proc = job(out, name, 1, command)
    elapsed = time.perf_counter() - start
    assert proc.returncode == 124, proc.stdout + proc.stderr
    assert elapsed < 15, elapsed  # stopped at the limit, not after the sleep
    assert f"== {name} rc=124" in proc.stdout
    files = members(out / f"{name}.tgz")
    assert files[f"{name}/before.txt"] == b"before\n"
    assert b"started" in files[f"{name}/log.txt"]
    assert f"{name}/after.txt" not in files


def test_job_returns_the_command_status(tmp_path, name):
    proc = job(tmp_path / "out", name, 30, "echo partial > $JOB/partial.txt; exit 3")
    assert proc.returncode == 3 and f"== {name} rc=3" in proc.stdout
    assert f"{name}/partial.txt" in members(tmp_path / "out" / f"{name}.tgz")


LANES = Path(__file__).resolve().parents[1] / "experiments" / "objective_gpu.sh"


def test_objective_gpu_runs_each_lane_in_order_and_packs_it(tmp_path):
    """experiments/objective_gpu.sh: one job per lane, its configurations one after another (a failing one is
    reported and the lane goes on), each lane packed as $OUT/<prefix>I.tgz; a wrong number of lanes is refused."""
    fake = tmp_path / "python"  # stands in for the interpreter: records its arguments where the run would write
    fake.write_text(
        '#!/usr/bin/env bash\nout=$4 config=$6\n[ "$config" = bad ] && { echo broken >&2; exit 1; }\n'
        'mkdir -p "$out/$config" && echo "$@" > "$out/$config/args.txt"\n'
    )
    fake.chmod(0o755)
    out, prefix = tmp_path / "out", f"pytest-{uuid.uuid4().hex[:8]}-"
    out.mkdir()
    env = {**os.environ, "OUT": str(out), "PYTHON": str(fake), "LANE_PREFIX": prefix}
    cmd = ["bash", str(LANES), "1000", "2", "30", "a bad b", "c"]
    try:
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60, cwd=LANES.parents[1])
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "== bad failed" in proc.stdout
        first, second = members(out / f"{prefix}1.tgz"), members(out / f"{prefix}2.tgz")
        assert sorted(k for k in first if k.endswith("args.txt")) == [f"{prefix}1/a/args.txt", f"{prefix}1/b/args.txt"]
        assert first[f"{prefix}1/a/args.txt"].split()[-4:] == [b"--seeds", b"2", b"--steps", b"1000"]
        assert f"{prefix}2/c/args.txt" in second and not any("/a/" in k for k in second)
    finally:
        for i in (1, 2):
            shutil.rmtree(JOBS_ROOT / f"{prefix}{i}", ignore_errors=True)
    for lanes in ([], ["x"] * 9):
        proc = subprocess.run(["bash", str(LANES), "1000", "2", "30", *lanes], env=env, capture_output=True, text=True)
        assert proc.returncode == 2 and "give 1 to 8 lanes" in proc.stderr and proc.stderr.count("\n") == 1
