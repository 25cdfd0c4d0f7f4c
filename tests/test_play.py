"""The policy outside training: `load_policy`, the exported `policy.msgpack`, `python -m mnse_jax.play`'s video and
bad input, and `logger=tensorboard`. One tiny pointmass MNSE run (two seeds, a dead-zone actuator) serves them all."""

from __future__ import annotations

import os
import shutil
import struct
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mnse_jax.agents.mnse import action_map
from mnse_jax.config import TrainConfig
from mnse_jax.runner.loop import run
from mnse_jax.runner.metrics import read_metrics

TINY = dict(
    algo="mnse",
    env="pointmass",
    eap=0.5,
    seeds=2,
    num_envs=8,
    hidden=(32, 32),
    total_steps=1_200,
    learning_starts=400,
    log_every=400,
    eval_every=800,
    eval_episodes=4,
    checkpoint_every=800,
    nse_samples=16,
    progress=False,
    logger="tensorboard",
    mnse={"inverse_hidden": (32, 32), "mapping_bins": 5},
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny run, trained once per test session: pytest-xdist's workers share it (the first trains it under a
    lock, the others wait for it), as their temporary folders share a parent."""
    import fcntl

    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base  # the session's folder either way
    directory = shared / "play_run"
    with open(shared / "play_run.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (directory / "policy.msgpack").is_file():
            shutil.rmtree(directory, ignore_errors=True)
            run(TrainConfig.from_preset("smoke", **TINY), run_dir=directory)
    return directory


@pytest.fixture(scope="module")
def policies(run_dir: Path) -> dict[int, object]:
    """The run's policies by seed, loaded from its checkpoint once for the module."""
    from mnse_jax import load_policy

    return {seed: load_policy(run_dir, seed=seed) for seed in (0, 1)}


def test_load_policy_reproduces_the_logged_evaluation(run_dir: Path, policies: dict) -> None:
    """The deterministic policy on the last evaluation's episodes gives the return the run logged, bit for bit."""
    from mnse_jax.policy.rollout import rollout

    last = [r for r in read_metrics(run_dir / "metrics.jsonl") if "eval/episode_return" in r][-1]
    for i, seed in enumerate(last["run_seed"]):
        policy = policies[seed]
        episodes = rollout(policy, policy.config.eval_episodes)
        assert float(jnp.mean(jnp.asarray(episodes.returns))) == last["eval/episode_return"][i]
        assert float(np.mean(episodes.lengths)) == last["eval/episode_length"][i]


def test_the_policy_acts_through_the_learned_map(policies: dict) -> None:
    """MNSE's action is f_theta(tanh(loc)), what the env receives; a key samples the stochastic policy."""
    from mnse_jax.core.networks import GaussianPolicy

    policy = policies[1]
    theta = policy.leaves["agent/theta"]
    assert np.abs(theta).max() > 0  # the map has moved away from the identity
    obs = jax.random.normal(jax.random.PRNGKey(3), (5, policy.obs_size))
    params = {"params": {"MLP_0": {}}}
    for name, value in policy.leaves.items():
        if name.startswith("agent/sac/policy/params/MLP_0/"):
            layer, leaf = name.split("/")[-2:]
            params["params"]["MLP_0"].setdefault(layer, {})[leaf] = value
    stats = [policy.leaves[f"obs_stats/{k}"] for k in ("count", "mean", "m2")]
    normed = (obs - stats[1]) / (jnp.sqrt(stats[2] / stats[0]) + 1e-6)
    loc, _ = GaussianPolicy(policy.act_size, (32, 32), policy.config.activation).apply(params, normed)
    expected = action_map.forward(jnp.asarray(theta), jnp.tanh(loc), policy.config.mnse.slope_floor)
    np.testing.assert_allclose(policy(obs), expected, rtol=1e-6, atol=1e-6)
    assert policy(obs[0]).shape == (policy.act_size,)
    sampled = policy(obs, jax.random.PRNGKey(0))
    assert sampled.shape == (obs.shape[0], policy.act_size) and not np.allclose(sampled, policy(obs))


def test_the_exported_file_round_trips_bitwise(run_dir: Path, policies: dict) -> None:
    """policy.msgpack re-serializes to the same bytes, holds the checkpoint's leaves exactly, and acts the same."""
    from mnse_jax import load_policy
    from mnse_jax.policy.files import checkpoint_steps, read_step
    from mnse_jax.policy.network import export_bytes, read_export

    path = run_dir / "policy.msgpack"
    text, obs_size, act_size, leaves = read_export(path)
    assert export_bytes(text, obs_size, act_size, leaves) == path.read_bytes()
    saved = read_step(run_dir, checkpoint_steps(run_dir)[-1], sorted(leaves))
    for name, value in leaves.items():
        assert value.dtype == saved[name].dtype and value.tobytes() == saved[name].tobytes(), name
    assert "agent/theta" in leaves and not any("buffer" in n or "/q/" in n for n in leaves)
    obs = jax.random.normal(jax.random.PRNGKey(1), (7, obs_size))
    from_file, from_checkpoint = load_policy(path, seed=1), policies[1]
    assert np.asarray(from_file(obs)).tobytes() == np.asarray(from_checkpoint(obs)).tobytes()


def _event_scalars(folder: Path) -> dict[tuple[str, int], float]:
    """(tag, step) -> value of every scalar in a folder's TensorBoard event files (TFRecord framing, read here)."""
    from tensorboardX.proto import event_pb2

    out = {}
    for path in sorted(folder.glob("events.out.tfevents.*")):
        data, at = path.read_bytes(), 0
        while at < len(data):
            (length,) = struct.unpack("<Q", data[at : at + 8])
            event = event_pb2.Event.FromString(data[at + 12 : at + 12 + length])
            at += 12 + length + 4
            for value in event.summary.value:
                out[(value.tag, event.step)] = value.simple_value
    return out


def test_tensorboard_holds_the_metrics_scalars(run_dir: Path) -> None:
    """Every numeric value of every metrics.jsonl row is in its seed's event file, at the row's env_steps."""
    rows = read_metrics(run_dir / "metrics.jsonl")
    for i, seed in enumerate(rows[0]["run_seed"]):
        scalars = _event_scalars(run_dir / "tensorboard" / f"seed{seed}")
        expected = {}
        for row in rows:
            for key, value in row.items():
                if key in ("chunk", "env_steps") or key.startswith("run_"):
                    continue
                v = value[i] if isinstance(value, list) else value
                if isinstance(v, int | float) and not isinstance(v, bool):
                    expected[(key, row["env_steps"])] = np.float32(v)
        assert expected and "eval/episode_return" in {k for k, _ in expected}
        assert {k: np.float32(scalars[k]) for k in expected} == expected


def test_play_writes_a_video_that_moves(run_dir: Path, policies: dict, tmp_path: Path) -> None:
    """The video has a frame per state (the reset state and one per step) and is neither blank nor still."""
    import imageio.v3 as iio

    from mnse_jax.play import main
    from mnse_jax.policy.rollout import rollout

    assert main([str(run_dir), "seed=1", "steps=30", "episodes=2", f"out={tmp_path}"]) == 0
    lengths = rollout(policies[1], 2, steps=30).lengths
    video = np.stack(list(iio.imiter(tmp_path / "seed1-deterministic.mp4")))
    assert video.shape[0] == int(np.sum(lengths + 1))
    assert video.std() > 10  # not one colour
    assert np.abs(np.diff(video[: lengths[0] + 1].astype(int), axis=0)).max(axis=(1, 2, 3)).min() > 0  # it moves
    assert (tmp_path / "seed1-deterministic.png").is_file()
    assert "pointmass" in (tmp_path / "seed1-deterministic.html").read_text()


def test_play_stochastic_samples_other_episodes(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """`stochastic` samples the policy: other returns than the deterministic policy on the same episode."""
    from mnse_jax.play import main

    common = [str(run_dir), "steps=20", "html=false", f"out={tmp_path}"]
    assert main([*common, "stochastic"]) == 0 and main(common) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("episode 0")]
    assert len(lines) == 2 and "stochastic" in lines[0] and "deterministic" in lines[1]
    assert lines[0].split("return")[1] != lines[1].split("return")[1]
    assert (tmp_path / "seed0-stochastic.mp4").is_file() and not (tmp_path / "seed0-stochastic.html").exists()


@pytest.mark.parametrize(
    "case",
    [
        "missing dir",
        "no checkpoint",
        "unknown seed",
        "another version",
        "another configuration",
        "bad key",
        "bad number",
        "bad stochastic",
        "out is a file",
        "libs missing",
    ],
)
def test_bad_input_is_one_line_and_status_2(
    case: str, run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from mnse_jax.play import main

    target = tmp_path / "copy"
    argv = [str(target)]
    if case == "no checkpoint":
        target.mkdir()
        (target / "config.yaml").write_text((run_dir / "config.yaml").read_text())
    elif case == "unknown seed":
        argv = [str(run_dir), "seed=7"]
    elif case == "another version":
        data = (run_dir / "policy.msgpack").read_bytes()
        target.write_bytes(data.replace(b"mnse_jax.policy/1", b"mnse_jax.policy/0"))
    elif case == "another configuration":  # the checkpoint of one network, a config.yaml of another
        shutil.copytree(run_dir / "checkpoints", target / "checkpoints")
        (target / "config.yaml").write_text((run_dir / "config.yaml").read_text().replace("- 32\n", "- 16\n"))
    elif case == "bad key":
        argv = [str(run_dir), "colour=red"]
    elif case == "bad number":
        argv = [str(run_dir), "episodes=many"]
    elif case == "bad stochastic":
        argv = [str(run_dir), "stochastic=maybe"]
    elif case == "out is a file":
        target.write_text("")
        argv = [str(run_dir), f"out={target}"]
    elif case == "libs missing":
        argv = [str(run_dir), f"libs={tmp_path / 'nowhere'}"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err, err


def test_mujoco_renders_ant_frames_into_a_video(tmp_path: Path) -> None:
    """MuJoCo's offscreen renderer (EGL) draws ant states (stepped on the host, no MJX) into a video that moves."""
    import brax
    import imageio.v3 as iio
    import mujoco

    from mnse_jax.policy.render import _mujoco_frames, _panel, write_video

    model = mujoco.MjModel.from_xml_path(str(Path(brax.__file__).parent / "envs" / "assets" / "ant.xml"))
    data = mujoco.MjData(model)
    data.ctrl[:] = 1.0
    qpos = []
    for _ in range(24):
        for _ in range(5):
            mujoco.mj_step(model, data)
        qpos.append(data.qpos.copy())
    states = {"qpos": np.stack(qpos)[:, None]}
    images = [_panel(f, ["ant", f"step {t}"]) for t, f in enumerate(_mujoco_frames(model, states, 0, 24, (160, 120)))]
    video = np.stack(list(iio.imiter(write_video(images, tmp_path / "ant", fps=20))))
    assert video.shape[0] == 24 and video.std() > 10
    assert np.abs(np.diff(video[:, :120, :160].astype(int), axis=0)).max(axis=(1, 2, 3)).min() > 0


def _screenshot(page: Path, tmp_path: Path) -> np.ndarray:
    """Headless Chromium's screenshot of `page` (WebGL on SwiftShader, its CPU renderer), as an RGB array."""
    import shutil
    import subprocess

    from PIL import Image

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("headless Chromium is not installed (Debian package chromium; .ci/run installs it)")
    shot = tmp_path / "shot.png"
    flags = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"]
    subprocess.run(
        [browser, *flags, f"--screenshot={shot}", "--window-size=640,480", "--virtual-time-budget=5000", page.as_uri()],
        capture_output=True,
        timeout=120,
        check=True,
    )
    return np.asarray(Image.open(shot).convert("RGB"))


def _shows_a_scene(image: np.ndarray) -> bool:
    """Not an empty page: many colours, spread over the picture."""
    colours = len(np.unique(image.reshape(-1, 3), axis=0))
    return colours > 50 and image.std() > 10


def test_the_toy_page_plays_in_chromium(policies: dict, tmp_path: Path) -> None:
    """The 2-D page needs no network: its canvas shows the arena, the goal and the mass."""
    from mnse_jax.policy.rollout import rollout
    from mnse_jax.policy.viewer import toy_page

    page = tmp_path / "toy.html"
    page.write_text(toy_page(rollout(policies[0], 1, steps=20), "pointmass"))
    assert _shows_a_scene(_screenshot(page, tmp_path))


def test_the_brax_page_shows_the_ant_in_chromium(tmp_path: Path) -> None:
    """Brax's viewer page of a few ant states (MuJoCo stepped on the host, no MJX), its scripts inlined offline."""
    import brax
    import mujoco
    from brax.io import mjcf

    from mnse_jax.policy.viewer import LIB_FILES, brax_html

    libs = Path(os.environ.get("MNSE_VIEWER_LIBS", "/nonexistent"))
    if not all((libs / f).is_file() for f in LIB_FILES):
        pytest.skip(
            "the Brax page loads three.js, lil-gui and pako from the web, which this machine cannot reach, and "
            "MNSE_VIEWER_LIBS names no local copies (.ci/run fetches them with tools/viewer_libs.sh)"
        )
    xml = Path(brax.__file__).parent / "envs" / "assets" / "ant.xml"
    model = mujoco.MjModel.from_xml_path(str(xml))
    data = mujoco.MjData(model)
    frames = []
    for _ in range(10):
        mujoco.mj_step(model, data)
        frames.append((data.xpos[1:].copy(), data.xquat[1:].copy()))
    page = tmp_path / "ant.html"
    page.write_text(brax_html(mjcf.load_model(model), frames, libs))
    image = _screenshot(page, tmp_path)
    assert _shows_a_scene(image)


def _no_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make reading `policy.msgpack` fail: what loads from here on loads from the checkpoint."""
    import mnse_jax.policy.files as files

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("the policy.msgpack fallback was taken on an intact checkpoint")

    monkeypatch.setattr(files, "read_export", refuse)


@pytest.mark.parametrize("form", ["relative", "absolute", "relative with step"])
def test_an_intact_checkpoint_reads_from_a_relative_or_absolute_run_dir(
    form: str, run_dir: Path, policies: dict, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    """The way users type it (`runs/NAME`) and absolute: the checkpoint itself is read (no warning, no fallback),
    and the policy equals the one the export holds."""
    from mnse_jax import load_policy
    from mnse_jax.policy.files import checkpoint_steps

    monkeypatch.chdir(run_dir.parent)
    _no_fallback(monkeypatch)
    path = run_dir if form == "absolute" else Path(run_dir.name)
    step = checkpoint_steps(run_dir)[-1] if "step" in form else None
    policy = load_policy(path, seed=1, step=step)
    assert capsys.readouterr().err == ""
    expected = policies[1].leaves
    assert policy.leaves.keys() == expected.keys()
    for name, leaf in policy.leaves.items():
        np.testing.assert_array_equal(leaf, expected[name], err_msg=name)


def test_play_from_a_relative_run_dir_and_a_damaged_step_is_one_line(
    run_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    from mnse_jax.play import main
    from mnse_jax.policy.files import checkpoint_steps

    copy = tmp_path / "runs" / "copy"
    shutil.copytree(run_dir, copy, ignore=shutil.ignore_patterns("play", "tensorboard"))
    monkeypatch.chdir(tmp_path)
    _no_fallback(monkeypatch)
    steps = checkpoint_steps(copy)
    assert main(["runs/copy", "steps=5", "html=false", f"step={steps[0]}"]) == 0
    assert "warning" not in capsys.readouterr().err
    (copy / "checkpoints" / str(steps[0]) / "default" / "_METADATA").write_text("{")  # damaged
    assert main(["runs/copy", "steps=5", "html=false", f"step={steps[0]}"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: step={steps[0]}: checkpoint {steps[0]} in ") and "\n" not in err, err


def test_the_default_stride_keeps_videos_real_time_at_60_fps_at_most() -> None:
    from mnse_jax.play import default_every

    for dt, every in [(0.1, 1), (1 / 60, 1), (0.01, 2), (0.008, 3), (0.002, 9), (1 / 120, 2)]:
        assert default_every(dt) == every, dt
        assert 1 / (dt * every) <= 60 + 1e-9 and (every == 1 or 1 / (dt * (every - 1)) > 60)
