"""The commands of README's first screen and of docs/usage.md's quick start, run as a user runs them: read from the
docs, in a subprocess whose environment holds only PATH, HOME (a fresh one) and LANG, none of the variables
tests/conftest.py sets (MUJOCO_GL, the test compile cache), from an empty working directory; checked for what the
docs promise: exit status 0, the files named, the lines printed, a video that plays in real time.

The pointmass commands run as written; the MJX hopper commands (`slow`) run with smaller sizes appended, since
their compilation dominates; the GPU command is only checked to come after the CPU ones.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ("python3 -m venv", ". .venv/bin/activate", "pip install")  # the install line: this test runs in one
HOPPER_SIZES = ["total_steps=1000", "learning_starts=256", "num_envs=4", "episode_length=20", "eval_episodes=2"]


def section_commands(doc: Path, heading: str) -> list[str]:
    """The shell commands of the ```bash blocks under `heading` (to the next heading of its level): comments
    dropped, `&&` chains split, the install commands left out."""
    text = doc.read_text(encoding="utf-8")
    level = heading.split(" ")[0]
    start = text.index(heading + "\n")
    end = text.find(f"\n{level} ", start + len(heading))
    body = text[start : end if end > 0 else None]
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", body, flags=re.S):
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            for command in (c.strip() for c in line.split("&&")):
                if command and not command.startswith(INSTALL):
                    commands.append(command)
    return commands


def readme_commands() -> list[str]:
    return section_commands(ROOT / "README.md", "## Install and run")


def user_env(home: Path) -> dict[str, str]:
    """What a user's shell has after activating the virtual environment: PATH (its bin first), HOME, LANG."""
    home.mkdir(parents=True, exist_ok=True)
    return {"PATH": f"{Path(sys.executable).parent}:/usr/local/bin:/usr/bin:/bin", "HOME": str(home), "LANG": "C.UTF-8"}


def shell(command: str, cwd: Path, timeout: float = 900) -> subprocess.CompletedProcess:
    """`command` as a user types it (python as the virtual environment's), in `cwd`, with `user_env`."""
    argv = shlex.split(command)
    assert argv[0] == "python", command
    env = user_env(cwd.parent / "home")
    assert not {"MUJOCO_GL", "JAX_COMPILATION_CACHE_DIR", "XLA_FLAGS"} & env.keys()
    return subprocess.run(
        [sys.executable, *argv[1:]], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


def run_dir_of(command: str) -> str:
    return next(a.split("=", 1)[1] for a in shlex.split(command) if a.startswith("run_dir="))


def check_train(proc: subprocess.CompletedProcess, cwd: Path, run_dir: str, mnse: bool) -> None:
    """Exit 0, the start lines and the done line, the files the README names, no lock left, no unreadable step."""
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"done: {run_dir}  final eval return " in proc.stdout, proc.stdout
    for line in ("building envs: ", "compiling 4 programs (init, prefill, chunk, evaluate) ... ", "training: "):
        assert line in proc.stdout, proc.stdout
    assert "Traceback" not in proc.stderr and "eval_ret" in proc.stderr
    files = {p.name for p in (cwd / run_dir).iterdir()}
    promised = {"config.yaml", "metrics.jsonl", "learning_curve.png", "checkpoints", "policy.msgpack"}
    assert promised | ({"map.png"} if mnse else set()) <= files, files
    assert "run.lock" not in files


def check_play(proc: subprocess.CompletedProcess, cwd: Path, run_dir: str, dt: float) -> None:
    """Exit 0, an MP4 whose duration is the episode's real time, a still frame and an HTML page."""
    import imageio_ffmpeg

    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "does not read" not in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert re.search(r"^episode 0 \(seed 0, deterministic\): return ", proc.stdout, flags=re.M), proc.stdout
    wrote = re.search(r"^wrote (\d+) frames at ([\d.]+) per second \(real time: every (\d+) of", proc.stdout, re.M)
    assert wrote, proc.stdout
    frames, every = int(wrote[1]), int(wrote[3])
    play = cwd / run_dir / "play"
    video = play / "seed0-deterministic.mp4"
    assert {video.name, "seed0-deterministic.png", "seed0-deterministic.html"} <= {p.name for p in play.iterdir()}
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    count = sum(1 for _ in reader)
    assert count == frames and meta["fps"] <= 60
    assert count / meta["fps"] == pytest.approx(frames * every * dt, rel=0.02)  # plays in real time


def test_the_cpu_command_comes_first_with_its_time() -> None:
    """README's first screen: the CPU commands in a code block before the GPU one, each training line timed."""
    commands = readme_commands()
    trains = [c for c in commands if c.startswith("python -m mnse_jax.train")]
    assert "preset=smoke" in trains[0] and "env=pointmass" in trains[0]
    assert "env=ant" in trains[-1] and "preset=smoke" not in trains[-1]
    first = (ROOT / "README.md").read_text().split("## Install and run")[1].split("```")
    assert "minute" in first[1]  # the first block's training line says its time
    assert "HOPPER_TIME" not in (ROOT / "README.md").read_text()


def test_the_quick_start_is_the_readme_first_commands() -> None:
    """docs/usage.md's quick start runs the README's CPU commands (so the test below covers both)."""
    quick = section_commands(ROOT / "docs" / "usage.md", "## Set up")
    assert quick and quick == readme_commands()[: len(quick)]


def test_the_readme_cpu_commands_run_as_written(tmp_path: Path) -> None:
    """The pointmass training, its play and `load_policy` on it, as README's first screen gives them."""
    cwd = tmp_path / "clone"
    cwd.mkdir()
    commands = [c for c in readme_commands() if "env=hopper" not in c and "runs/hopper" not in c]
    train, play = commands[0], commands[1]
    run_dir = run_dir_of(train)
    check_train(shell(train, cwd), cwd, run_dir, mnse=True)
    assert play == f"python -m mnse_jax.play {run_dir}"
    check_play(shell(play, cwd), cwd, run_dir, dt=0.1)
    snippet = (ROOT / "README.md").read_text().split("```python\n")[1].split("```")[0]
    load = next(line for line in snippet.splitlines() if "load_policy(" in line).split("#")[0].strip()
    code = f"import numpy as np\nfrom mnse_jax import load_policy\n{load}\nprint(np.asarray(policy(np.zeros(6))))"
    proc = shell(f"python -c {shlex.quote(code)}", cwd)
    assert proc.returncode == 0 and proc.stderr.strip() == "", proc.stderr  # no checkpoint warning, no fallback
    action = np.asarray(proc.stdout.strip().strip("[]").split(), dtype=float)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)


def test_mujoco_renders_headless_after_import_mnse_jax(tmp_path: Path) -> None:
    """Without MUJOCO_GL and without a display, `import mnse_jax` then MuJoCo's renderer draws a hopper frame
    (what play does for every MJX env)."""
    code = (
        "import mnse_jax, brax, mujoco, numpy as np\n"
        "from pathlib import Path\n"
        "from mnse_jax.policy.render import _mujoco_frames\n"
        "model = mujoco.MjModel.from_xml_path(str(Path(brax.__file__).parent / 'envs/assets/hopper.xml'))\n"
        "states = {'qpos': np.tile(model.qpos0, (2, 1, 1))}\n"
        "frames = list(_mujoco_frames(model, states, 0, 2, (64, 48)))\n"
        "print(len(frames), *frames[0].shape, round(float(frames[0].std()), 2))"
    )
    cwd = tmp_path / "clone"
    cwd.mkdir()
    proc = shell(f"python -c {shlex.quote(code)}", cwd, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    count, height, width, channels, std = proc.stdout.split()
    assert (count, height, width, channels) == ("2", "48", "64", "3") and float(std) > 5, proc.stdout


@pytest.mark.slow
@pytest.mark.long  # MJX hopper: ~5 minutes on an idle 2-core CPU, 12 beside other jobs
def test_the_readme_mjx_commands_run_at_the_smallest_sizes(tmp_path: Path) -> None:
    """The README's MJX hopper training (smaller sizes appended) and `python -m mnse_jax.play` on it, headless."""
    cwd = tmp_path / "clone"
    cwd.mkdir()
    commands = [c for c in readme_commands() if "env=hopper" in c or "runs/hopper" in c]
    train, play = commands
    run_dir = run_dir_of(train)
    check_train(shell(f"{train} {' '.join(HOPPER_SIZES)}", cwd, timeout=1500), cwd, run_dir, mnse=True)
    assert play == f"python -m mnse_jax.play {run_dir}"
    check_play(shell(play, cwd), cwd, run_dir, dt=0.008)  # brax hopper: 4 physics steps of 2 ms
    assert os.path.getsize(cwd / run_dir / "play" / "seed0-deterministic.png") > 1000
