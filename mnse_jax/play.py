"""Watch a trained policy: `python -m mnse_jax.play RUN_DIR [seed=K] [episodes=N] [stochastic] [key=value ...]`.

Loads the policy of the run's newest checkpoint that restores (parameters only: `mnse_jax.policy`), runs it on the
run's own evaluation environment (actuator, EAP, time limit) from the reset keys of the run's last evaluation, and
writes into `out` (default RUN_DIR/play): a video (MP4, or GIF without an encoder) rendered offscreen by MuJoCo (a
2-D drawing for pointmass and onestep) with the step, the return so far and the actuator's saturated share beside
it, a still frame (PNG), and an interactive HTML page. Exit statuses as the trainer's: 0 done, 2 bad input (an
argument out of `BOUNDS`, an output folder that cannot be written), 4 a write that failed midway (disk full), 128 +
the signal's number for SIGINT / SIGTERM / SIGHUP; each with one line on stderr, and the files of that play
removed (the run directory is only read).
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

# MuJoCo's OpenGL backend (offscreen EGL on Linux unless MUJOCO_GL says otherwise) is chosen by `import mnse_jax`,
# before anything imports mujoco: mnse_jax/host/gl_backend.py.
from mnse_jax.config import ConfigError

USAGE = """usage: python -m mnse_jax.play RUN_DIR [key=value ...] [stochastic]

  seed=K         the run of a multi-seed directory with seed K (default: the first)
  episodes=N     episodes to play, 1..eval_episodes (default 1): those of the run's last evaluation
  stochastic     sample the stochastic policy (default: the deterministic one that evaluation runs)
  steps=T        cut every episode after T steps (default: the run's episode length)
  every=K        draw every K-th step (default: 1, or the fewest that keep the video at <= 60 frames per second);
                 the video plays in real time either way
  width=W height=H   frame size in pixels (default 320 x 240)
  step=S         the checkpoint step to load (default: the newest that restores)
  out=DIR        output folder (default RUN_DIR/play)
  shadows=true   MuJoCo's shadows and reflections (off by default: much slower on a CPU's software renderer)
  html=false     no HTML page; libs=DIR inlines the page's scripts from local copies (docs/play.md)"""


@dataclass(frozen=True)
class PlayArgs:
    run_dir: Path
    seed: int | None = None
    episodes: int = 1
    stochastic: bool = False
    steps: int | None = None
    every: int | None = None
    width: int = 320
    height: int = 240
    step: int | None = None
    out: Path | None = None
    html: bool = True
    shadows: bool = False
    libs: Path | None = None


_INTS = ("seed", "episodes", "steps", "every", "width", "height", "step")
FRAME_BYTES_MAX = 4 * 2**30  # the frames of a video are held in memory (RGB, one byte a channel)
BOUNDS = {"seed": 2**32 - 1, "episodes": 4096, "steps": 2**31 - 1, "every": 2**31 - 1, "width": 4096, "height": 4096}
BOUNDS["step"] = 2**31 - 1
"""Upper bounds of the number arguments before the run is read; then `episodes` <= eval_episodes, `steps` <= the
run's episode length and the frames within FRAME_BYTES_MAX (`check_run`)."""


def parse(argv: list[str]) -> PlayArgs:
    """The command line as `PlayArgs`; ConfigError (one line) for anything else."""
    if not argv or argv[0].startswith("-") or "=" in argv[0]:
        raise ConfigError("the first argument must be a run directory; see --help")
    values: dict[str, object] = {"run_dir": Path(argv[0])}
    for arg in argv[1:]:
        key, sep, value = arg.partition("=")
        if key == "stochastic":
            if value not in ("", "true", "false"):
                raise ConfigError(f"stochastic={value!r} is not allowed; allowed: stochastic, stochastic=true, false")
            values["stochastic"] = value != "false"
        elif not sep or key not in PlayArgs.__dataclass_fields__ or key == "run_dir":
            raise ConfigError(f"argument {arg!r} is not allowed; see --help for the keys")
        elif key in _INTS:
            low = 0 if key in ("seed", "step") else 1
            if not value.lstrip("-").isdigit() or not low <= int(value) <= BOUNDS[key]:
                raise ConfigError(f"{key}={value!r} is not allowed; allowed: a whole number in {low}..{BOUNDS[key]}")
            values[key] = int(value)
        elif key in ("html", "shadows"):
            if value not in ("true", "false"):
                raise ConfigError(f"{key}={value!r} is not allowed; allowed: true, false")
            values[key] = value == "true"
        else:
            values[key] = Path(value)
    return PlayArgs(**values)  # type: ignore[arg-type]


MAX_FPS = 60.0  # what video players show without dropping frames


def default_every(dt: float) -> int:
    """The smallest K for which a frame every K steps of `dt` seconds plays in real time at <= MAX_FPS."""
    return max(1, math.ceil(round(1.0 / (dt * MAX_FPS), 9)))


def check_folders(out: Path, libs: Path | None) -> None:
    """Create `out` (ConfigError naming it where it cannot be a folder); ConfigError unless `libs` holds the
    viewer's scripts."""
    from mnse_jax.policy.viewer import LIB_FILES

    if libs is not None:
        missing = [f for f in LIB_FILES if not (libs / f).is_file()]
        if missing:
            raise ConfigError(
                f"libs={str(libs)!r} lacks {', '.join(missing)}; allowed: a folder with {', '.join(LIB_FILES)} "
                "(tools/viewer_libs.sh)"
            )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(
            f"out={str(out)!r} cannot be created as a folder ({err.strerror or err}); allowed: a writable folder"
        ) from err


def play(args: PlayArgs) -> dict[str, Path]:
    """Roll out, render and write; the paths written, by kind ("video", "still", "html")."""
    import jax
    from PIL import Image

    from mnse_jax.envs import traced
    from mnse_jax.policy.files import load_policy
    from mnse_jax.policy.render import frames, write_video
    from mnse_jax.policy.rollout import rollout
    from mnse_jax.policy.viewer import brax_page, toy_page

    out = args.out or args.run_dir / "play"
    check_folders(out, args.libs if args.html else None)  # before the rollout: a bad folder is known at once
    policy = load_policy(args.run_dir, seed=args.seed, step=args.step)
    config = policy.config
    if not 1 <= args.episodes <= config.eval_episodes:
        raise ConfigError(f"episodes={args.episodes} is not allowed; allowed: 1..{config.eval_episodes}")
    key = jax.random.PRNGKey(policy.seed) if args.stochastic else None
    episodes = rollout(policy, args.episodes, key=key, steps=args.steps)
    kind = "stochastic" if args.stochastic else "deterministic"
    title = f"{config.env} {config.algo} eap {config.eap:g}"
    for i in range(args.episodes):
        print(
            f"episode {i} (seed {policy.seed}, {kind}): return {episodes.returns[i]:.2f} in {episodes.lengths[i]} "
            f"steps, saturated share {100 * episodes.redundant_share(i):.1f}%"
        )
    stem = out / f"seed{policy.seed}-{kind}"
    dt = float(getattr(traced(episodes.env).env, "dt", 0.1))  # the env's control step, seconds
    every = args.every or default_every(dt)
    images = list(frames(episodes, title, size=(args.width, args.height), every=every, shadows=args.shadows))
    written = {"video": write_video(images, stem, fps=1.0 / (dt * every))}
    written["still"] = stem.with_suffix(".png")
    Image.fromarray(images[min(len(images) - 1, int(episodes.lengths[0]) // every // 2)]).save(written["still"])
    if args.html:
        page = brax_page(episodes.env, episodes, args.libs) if "qpos" in episodes.states else toy_page(episodes, title)
        if page is None:
            print(f"note: no HTML page for env={config.env} (not a Brax system)")
        else:
            written["html"] = stem.with_suffix(".html")
            written["html"].write_text(page, encoding="utf-8")
    print(
        f"wrote {len(images)} frames at {1.0 / (dt * every):.4g} per second (real time: every {every} of the env's "
        f"{dt:g} s steps): " + ", ".join(str(p) for p in written.values())
    )
    if args.html and "x_pos" in episodes.states and args.libs is None:
        print("note: the HTML page loads its viewer scripts from the web (libs=DIR inlines local copies)")
    return written


def check_run(args: PlayArgs) -> None:
    """ConfigError (one line) for arguments the run does not allow, before anything is loaded or rendered:
    `episodes` beyond its evaluation's, `steps` beyond its episode length, frames beyond FRAME_BYTES_MAX."""
    from mnse_jax.config.files import load_saved_config
    from mnse_jax.policy.files import read_policy_file

    if args.run_dir.is_file():
        config = read_policy_file(args.run_dir)[0]
    elif args.run_dir.is_dir():
        try:
            config = load_saved_config(args.run_dir)
        except FileNotFoundError as err:
            raise ConfigError(f"{str(args.run_dir)!r} is not a run directory ({err.strerror}: config.yaml)") from None
    else:
        raise ConfigError(f"{str(args.run_dir)!r} is not a run directory or a policy.msgpack file")
    if args.episodes > config.eval_episodes:
        raise ConfigError(f"episodes={args.episodes} is not allowed; allowed: 1..{config.eval_episodes}")
    length = config.episode_length or 1
    if args.steps is not None and args.steps > length:
        raise ConfigError(f"steps={args.steps} is not allowed; allowed: 1..{length} (the run's episode length)")
    frames = ((args.steps or length) // (args.every or 1) + 2) * args.episodes  # the default stride draws fewer
    need = frames * (args.width + 200) * args.height * 3  # 200: the text panel beside each frame
    if need > FRAME_BYTES_MAX:
        raise ConfigError(
            f"width={args.width} height={args.height} with {frames} frames needs {need / 2**30:.1f} GiB; allowed: "
            f"<= {FRAME_BYTES_MAX / 2**30:.0f} GiB of frames (smaller frames, fewer steps or a larger every)"
        )


def out_dir(args: PlayArgs) -> tuple[Path, bool]:
    """The output folder, created and tried with a write, and whether this call made it; ConfigError (one line)
    naming it if it cannot be."""
    out = args.out or args.run_dir / "play"
    if args.run_dir.is_file() and args.out is None:
        out = args.run_dir.parent / "play"
    made = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".play-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise ConfigError(
            f"out={str(out)!r} cannot be written: {err.strerror or err}; allowed: a writable folder"
        ) from None
    return out, made


def _files(folder: Path) -> dict[str, int]:
    """{name: mtime in ns} of the files in `folder` (empty if it cannot be read)."""
    try:
        return {p.name: p.stat().st_mtime_ns for p in folder.iterdir() if p.is_file()}
    except OSError:
        return {}


def remove_new(folder: Path, before: dict[str, int], made: bool = False) -> None:
    """Remove the files of `folder` that are new or changed since `before` (what a failed play wrote), and the
    folder itself if play `made` it and it is empty now."""
    for name, mtime in _files(folder).items():
        if before.get(name) != mtime:
            with contextlib.suppress(OSError):
                (folder / name).unlink()
    if made:
        with contextlib.suppress(OSError):
            folder.rmdir()


def _quiet() -> None:
    """Mute the warning that Python 3.12+ / JAX print when the video encoder starts its process (fork after
    threads: the encoder runs no Python, so it cannot deadlock)."""
    warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
    warnings.filterwarnings("ignore", message=r"This process .* is multi-threaded, use of fork\(\)")


def main(argv: list[str] | None = None) -> int:
    """Parse, play, report; bad input is one line on stderr and exit status 2 (see the module doc)."""
    from mnse_jax.runner.failures import EXIT_FILE_SYSTEM, mute_damaged_reads, os_cause
    from mnse_jax.runner.hard_exit import cleanup_on_hard_exit
    from mnse_jax.runner.interrupt import exit_on_signals

    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help", "help") for a in argv):
        print(USAGE)
        return 0
    mute_damaged_reads()  # a damaged checkpoint is one line of load_policy's own
    try:
        args = parse(argv)
        check_run(args)
        out, made = out_dir(args)
    except (ConfigError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    before = _files(out)
    previous = exit_on_signals(
        lambda signum: f"interrupted: exiting now; the files this play wrote in {out} are removed"
    )
    _quiet()
    try:
        with cleanup_on_hard_exit(lambda: remove_new(out, before, made)), warnings.catch_warnings():
            warnings.filterwarnings("ignore", "Brax System, piplines", UserWarning)  # brax's notice, every env
            play(args if args.out else replace(args, out=out))
    except (ConfigError, FileNotFoundError) as err:
        remove_new(out, before, made)
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        remove_new(out, before, made)
        cause = os_cause(err) or (str(err), None)
        where = f" ({cause[1]})" if cause[1] else ""
        print(
            f"error: writing out={str(out)!r} failed: {cause[0]}{where}; the files of this play are removed",
            file=sys.stderr,
        )
        return EXIT_FILE_SYSTEM
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler if handler is not None else signal.SIG_DFL)
    return 0


if __name__ == "__main__":
    status = main()
    from mnse_jax.runner.interrupt import exit_on_signals

    exit_on_signals(lambda signum: "interrupted after playing: exiting now; every file is written")
    sys.exit(status)
