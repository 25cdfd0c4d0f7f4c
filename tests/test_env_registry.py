"""Tests for the environment registry (``mnse_jax.envs.registry``) and the quiet import of ``mujoco.mjx``."""

from __future__ import annotations

import dataclasses
import inspect
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest

from mnse_jax.envs import (
    ENV_NAMES,
    ENVS,
    PHYSICS_ENVS,
    EnvSpec,
    OneStep,
    PointMass,
    make,
    registry,
    resolve_actuator,
    spec,
)
from mnse_jax.envs.warp_messages import drop_warp_lines, warp_lines_dropped

ROOT = Path(__file__).resolve().parents[1]
# Paper appendix E, table 2 (nonlinear actuator kind and EAP per MuJoCo env), written out independently.
TABLE_2 = {
    "ant": ("saturation", 0.4),
    "halfcheetah": ("saturation", 0.4),
    "hopper": ("deadzone", 0.2),
    "walker2d": ("deadzone", 0.2),
    "humanoid": ("deadzone", 0.2),
}
WARP_LINES = (
    "Failed to import warp: No module named 'warp'\n",
    "Failed to import mujoco_warp: No module named 'warp'\n",
)


def test_table_2_actuators_and_eap() -> None:
    for name, (actuator, eap) in TABLE_2.items():
        assert (ENVS[name].actuator, ENVS[name].paper_eap) == (actuator, eap), name
    assert (ENVS["pointmass"].actuator, ENVS["pointmass"].paper_eap) == ("deadzone", None)
    assert (ENVS["onestep"].actuator, ENVS["onestep"].paper_eap) == ("none", None)
    assert set(PHYSICS_ENVS) == set(TABLE_2)


def test_names_unique_and_views_follow_the_entries() -> None:
    names = ("ant", "halfcheetah", "hopper", "walker2d", "humanoid", "pointmass", "onestep")
    names = (*names, "pick-place", "hammer", "door-open", "assembly")
    assert names == ENV_NAMES
    assert all(name == entry.name for name, entry in ENVS.items())
    fresh = {**dict.fromkeys(TABLE_2, False), "pointmass": True, "onestep": False}
    assert {n: e.fresh_reset for n, e in ENVS.items()} == {**fresh, **dict.fromkeys(registry.METAWORLD_ENVS, True)}
    assert all(resolve_actuator(n, "default") == e.actuator for n, e in ENVS.items())
    with pytest.raises(dataclasses.FrozenInstanceError):
        ENVS["ant"].actuator = "none"  # type: ignore[misc]
    assert not hasattr(registry, "DEFAULT_ACTUATOR") and not hasattr(registry, "DEFAULT_FRESH_RESET")
    a = ENVS["onestep"]
    with pytest.raises(ValueError, match=r"given twice: onestep$"):
        registry.register(ENVS["ant"], a, dataclasses.replace(a, fresh_reset=True))


def test_entry_defaults_match_make_and_today() -> None:
    """make's episode_length=None takes the entry's: 1000 steps, 500 for Meta-World (its max_path_length); Brax's
    solver settings only on the Brax envs; Meta-World's table-2 actuators at EAP 0.4."""
    assert inspect.signature(make).parameters["episode_length"].default is None
    lengths = {n: e.episode_length for n, e in ENVS.items()}
    assert lengths == {n: 500 if n in registry.METAWORLD_ENVS else 1000 for n in ENVS}
    assert make("pointmass").episode_length == 1000 and make("pointmass", episode_length=7).episode_length == 7
    assert {n: e.solver for n, e in ENVS.items() if not e.physics} == {
        **{"pointmass": None, "onestep": None},
        **dict.fromkeys(registry.METAWORLD_ENVS),
    }
    meta = {n: (e.actuator, e.paper_eap) for n, e in ENVS.items() if e.extra == "metaworld"}
    assert meta == {
        "pick-place": ("saturation", 0.4),
        "hammer": ("saturation", 0.4),
        "door-open": ("deadzone", 0.4),
        "assembly": ("deadzone", 0.4),
    }


@pytest.mark.parametrize("name", ["pointmass", "onestep"])
def test_toy_entries_build_and_step_jitted(name: str) -> None:
    entry = ENVS[name]
    assert isinstance(entry.factory("mjx"), {"pointmass": PointMass, "onestep": OneStep}[name])
    env = make(name)
    obs_size, act_size = spec(env)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    state = jax.jit(env.step)(state, jnp.full((act_size,), 0.3))
    assert state.obs.shape == (obs_size,) and bool(jnp.all(jnp.isfinite(state.obs)))
    assert env.fresh_reset is entry.fresh_reset  # the AutoResetWrapper took the entry's default


@pytest.mark.parametrize("name", sorted(TABLE_2))
def test_physics_entry_solver_is_brax_default(name: str) -> None:
    """The bare Brax env (model only: nothing is traced or compiled) runs the solver setting the entry records."""
    entry = ENVS[name]
    assert entry.physics and not entry.fresh_reset
    opt = entry.factory("mjx").sys.opt
    assert (int(opt.iterations), int(opt.ls_iterations)) == entry.solver


def test_unknown_env_is_one_line_naming_the_allowed() -> None:
    for call in (
        lambda: registry.get("cartpole"),
        lambda: make("cartpole"),
        lambda: resolve_actuator("cartpole", "none"),
    ):
        with pytest.raises(ValueError) as err:
            call()
        message = str(err.value)
        assert "\n" not in message and "'cartpole'" in message
        assert all(name in message for name in ENV_NAMES)


def test_resolve_actuator() -> None:
    assert [resolve_actuator(n, "default") for n in TABLE_2] == [kind for kind, _ in TABLE_2.values()]
    assert resolve_actuator("onestep", "default") == "none"
    assert resolve_actuator("ant", "deadzone") == "deadzone"
    with pytest.raises(ValueError, match=r"actuator='dead' is not allowed; allowed: default, none, saturation"):
        resolve_actuator("ant", "dead")


@pytest.mark.parametrize(
    "bad",
    [dict(actuator="dead"), dict(paper_eap=0.0), dict(paper_eap=1.5), dict(solver=(0, 4)), dict(episode_length=0)],
)
def test_env_spec_rejects_bad_data(bad: dict) -> None:
    fields = dict(
        name="toy", factory=lambda backend, worlds=None: OneStep(), actuator="none", paper_eap=None, solver=None
    )
    with pytest.raises(ValueError):
        EnvSpec(**{**fields, **bad})
    with pytest.raises(dataclasses.FrozenInstanceError):
        ENVS["ant"].actuator = "none"  # type: ignore[misc]


def test_drop_warp_lines_keeps_everything_else() -> None:
    other = "Failed to import warp: No module named 'warp.context'\n"  # warp installed but broken: still shown
    text = f"before\n{WARP_LINES[0]}{other}{WARP_LINES[1]}Failed to import mujoco_warp: CUDA driver too old\nafter"
    assert drop_warp_lines(text) == f"before\n{other}Failed to import mujoco_warp: CUDA driver too old\nafter"
    assert drop_warp_lines("".join(WARP_LINES)) == ""
    assert drop_warp_lines("x " + WARP_LINES[0]) == "x " + WARP_LINES[0]  # whole lines only


def test_warp_lines_dropped_passes_other_output_and_errors(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ImportError, match="real"), warp_lines_dropped():
        print(WARP_LINES[0], end="")
        print("kept on stdout")
        print(WARP_LINES[1] + "kept on stderr", file=sys.stderr)
        raise ImportError("real")
    out, err = capsys.readouterr()
    assert (out, err) == ("kept on stdout\n", "kept on stderr\n")


def _python(*args: str, pythonpath: str | None = None) -> subprocess.CompletedProcess[str]:
    env = None if pythonpath is None else {**os.environ, "PYTHONPATH": pythonpath}
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)


@pytest.mark.parametrize(
    "args",
    [
        ("-c", "from mnse_jax.envs import make; from mnse_jax.envs.wrappers import TracedOnce"),
        ("-m", "mnse_jax.train", "--help"),
        ("-c", "from mnse_jax.config.cli import parse_args; parse_args(['preset=smoke', 'env=pointmass'])"),
        ("-c", "from mnse_jax import make_trainer; import mnse_jax.runner.loop"),
    ],
    ids=["import", "help", "parse", "trainer"],
)
def test_no_warp_lines_on_start(args: tuple[str, ...]) -> None:
    proc = _python(*args)
    assert proc.returncode == 0, proc.stderr
    assert "Failed to import" not in proc.stdout + proc.stderr


def test_other_warp_failures_still_show(tmp_path: Path) -> None:
    """A ``warp`` that is installed but fails to import is a real problem: its message and its error come through."""
    (tmp_path / "warp").mkdir()
    init = tmp_path / "warp" / "__init__.py"
    init.write_text("raise ImportError('warp needs a newer driver')\n")
    proc = _python("-c", "from mnse_jax.envs import make", pythonpath=f"{tmp_path}:{ROOT}")
    assert proc.returncode == 0, proc.stderr
    assert "Failed to import warp: warp needs a newer driver\n" in proc.stdout
    init.write_text("raise RuntimeError('warp is broken')\n")  # mujoco.mjx lets this one escape
    proc = _python("-c", "from mnse_jax.envs import make", pythonpath=f"{tmp_path}:{ROOT}")
    assert proc.returncode == 1 and "RuntimeError: warp is broken" in proc.stderr
