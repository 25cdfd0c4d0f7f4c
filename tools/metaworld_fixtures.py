"""Record Meta-World reference fixtures for the JAX re-implementation of four Meta-World v3 tasks.

Run with a Python that has Meta-World installed (the fixtures are consumed by tests that do NOT need it)::

    /work/scratch/mwvenv/bin/python tools/metaworld_fixtures.py --out tests/data/metaworld \
        [--tasks pick-place-v3 hammer-v3 door-open-v3 assembly-v3] [--episodes 4 --steps 60 --expert-episodes 40]

It writes ``<out>/<task>.npz`` (``np.savez_compressed``, float64 unless noted, no pickles: load with
``np.load(path)``) and prints a table of expert success, mean return and wall time per task.

How Meta-World is driven (deterministically, without the MT1 task pickle): the env class is built directly from
``metaworld.env_dict.ENV_CLS_MAP``, made goal-observable (``_partially_observable = False`` and the cached
``sawyer_observation_space`` dropped, so the obs clip box has the goal-space bounds instead of zeros), and each
episode's task is set by ``_set_task_called = True; _freeze_rand_vec = True; _last_rand_vec = rand_vec`` before
``env.reset()``. ``rand_vec`` is drawn with ``np.random.default_rng(seed)`` uniformly in ``env._random_reset_space``
and redrawn while it breaks the task's reset rule (with a frozen rand_vec ``reset_model`` would loop forever):

* pick-place-v3: reject if ``||rand[0:2] - rand[3:5]|| < 0.15`` (object xy vs goal xy);
* hammer-v3: no rule (rand_vec is the hammer position, 3 values);
* door-open-v3: no rule (rand_vec is the door body position, 3 values);
* assembly-v3: reject if ``||rand[0:2] - rand[3:5]|| < 0.1``; it never fires (object fixed at (0, 0.6), goal y>=0.75).

The same rng then draws the random actions (uniform in [-1, 1]^4, float64). Random-action episodes use seeds
``seed + i``; expert episodes use ``seed + 100000 + i``.

Things a re-implementation must know (all checked/recorded here): ``reset()`` runs ``reset_model`` twice (once
directly, once inside gymnasium's ``MujocoEnv.reset`` after ``mj_resetData``), so only the second call's state
matters; ``_reset_hand`` runs 50 x ``frame_skip`` physics steps with ctrl (-1, 1) and the mocap held at
``hand_init_pos`` (float32 values for assembly-v3); ``init_left_pad``/``init_right_pad`` are live views of
``data.xpos`` (``get_body_com`` returns a view), so the pick-place reward really uses the *current* pad positions
for them; ``step`` clips the observation to ``sawyer_observation_space`` but ``reset`` does not; Meta-World's
``__init__`` overwrites the weld ``eq_data`` (``meta_weld_eq_data`` vs ``meta_weld_eq_data_xml``).

Keys (E = --episodes, T = --steps, N = --expert-episodes, F = 2 full expert episodes of 500 steps):

* ``meta_*``: versions, date, command, task class/policy, ``rand_vec_rule``, ``frame_skip``, ``timestep``,
  ``action_scale``, ``mocap_low/high``, ``hand_init_pos``, ``hand_space_low/high`` (``_HAND_SPACE``),
  ``obs_low/high`` (the clip box used by ``step``), ``random_reset_low/high``, ``goal_space_low/high``,
  ``max_path_length``, ``ctrlrange``, weld eq_data, the names of the reset-modified model fields with their
  XML defaults and parent bodies, and checks (``reset_reproducible``, ``init_pad_is_live_view``,
  ``obs_clip_count``).
* ``ep_*`` (random-action episodes, first axis E): ``seed``, ``rand_vec``, ``rand_vec_draws``; state after reset
  ``qpos``, ``qvel``, ``mocap_pos``, ``mocap_quat``, ``obs``; ``model_body_pos`` / ``model_site_pos``
  (E, n, 3) = ``model.body(name).pos`` / ``model.site(name).pos`` after reset for the names in
  ``meta_reset_body_names`` / ``meta_reset_site_names``; ``attr_<name>`` = ``env.<name>`` after reset (reward
  constants, names in ``meta_attr_names``, e.g. ``ep_attr__target_pos``; ``attr_init_{left,right}_pad`` are
  snapshots at reset, whereas the pick-place reward reads the live view, i.e. the step's leftpad/rightpad xpos);
  ``reset_<x>`` = the per-step extras below at reset; ``sim_warnings`` (summed ``data.warning.number`` at episode end).
* ``step_*`` (E, T, ...): ``action``, ``obs``, ``reward``, ``info_<field>`` for every info field, ``qpos``,
  ``qvel``, ``mocap_pos``, ``tcp_center``, ``body_xpos`` / ``site_xpos`` / ``geom_xpos`` (E, T, n, 3) and
  ``joint_qpos`` (E, T, n) for ``meta_step_{body,site,geom,joint}_names`` (leftpad/rightpad ``xpos`` is what
  ``get_body_com`` returns), and for pick-place ``touching_main_object``.
* ``expert_*``: ``seed``, ``rand_vec`` (N, k), ``reset_obs`` (N, 39), ``success`` (N, bool: info success ever 1),
  ``first_success_step`` (N, int, 0-based step index, -1 if never), ``return`` (N), ``sim_warnings`` (N);
  ``full_*`` for the first F episodes: ``reset_qpos``, ``reset_qvel``, ``action`` (F, 500, 4; the policy's float32
  output, unclipped), ``obs``, ``reward``, ``success``, ``qpos``, ``qvel``, ``mocap_pos``.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np

TASKS = ("pick-place-v3", "hammer-v3", "door-open-v3", "assembly-v3")
INFO_FIELDS = (
    "success",
    "near_object",
    "grasp_success",
    "grasp_reward",
    "in_place_reward",
    "obj_to_target",
    "unscaled_reward",
)
COMMON_BODIES = ("hand", "leftpad", "rightpad", "leftclaw", "rightclaw")
COMMON_SITES = ("leftEndEffector", "rightEndEffector")
EXPERT_STEPS = 500
FULL_EXPERT_EPISODES = 2
EXPERT_SEED_OFFSET = 100_000


def _xy_rule(threshold: float) -> Callable[[np.ndarray], bool]:
    """Reject rand_vecs whose object xy (rand[0:2]) and goal xy (rand[3:5]) are closer than ``threshold``."""
    return lambda rv: bool(np.linalg.norm(rv[0:2] - rv[3:5]) < threshold)


@dataclass(frozen=True)
class TaskSpec:
    """What to record for one task, read off its ``reset_model``/``compute_reward``/``evaluate_state``."""

    rule: str
    reject: Callable[[np.ndarray], bool]
    reset_bodies: tuple[str, ...]  # model.body(name).pos assigned in reset_model
    reset_sites: tuple[str, ...]  # model.site(name).pos assigned in reset_model
    attrs: tuple[str, ...]  # env.<attr> set at reset and read by reward/success
    bodies: tuple[str, ...]  # data.body(name).xpos per step (besides COMMON_BODIES)
    sites: tuple[str, ...]  # data.site(name).xpos per step (besides COMMON_SITES)
    geoms: tuple[str, ...]  # data.geom(name).xpos per step
    joints: tuple[str, ...]  # data.joint(name).qpos[0] per step
    contact: bool = False  # record env.touching_main_object (pick-place grasp_success)


SPECS: dict[str, TaskSpec] = {
    "pick-place-v3": TaskSpec(
        rule="reject while ||rand[0:2] - rand[3:5]|| < 0.15 (obj xy vs goal xy); "
        "obj_init_pos=rand[0:3], _target_pos=rand[3:6]",
        reject=_xy_rule(0.15),
        reset_bodies=(),
        reset_sites=("goal",),
        attrs=(
            "obj_init_pos",
            "_target_pos",
            "init_tcp",
            "init_left_pad",
            "init_right_pad",
            "obj_init_angle",
            "objHeight",
            "heightTarget",
            "maxPlacingDist",
            "maxPushDist",
        ),
        bodies=("obj",),
        sites=("goal",),
        geoms=("objGeom",),
        joints=(),
        contact=True,
    ),
    "hammer-v3": TaskSpec(
        rule="none (rand_vec = hammer position, obj_init_pos = hammer_init_pos = rand[0:3])",
        reject=lambda rv: False,
        reset_bodies=("box",),
        reset_sites=(),
        attrs=(
            "obj_init_pos",
            "_target_pos",
            "init_tcp",
            "hammer_init_pos",
            "nail_init_pos",
            "liftThresh",
            "hammerHeight",
            "heightTarget",
            "maxHammerDist",
        ),
        bodies=("hammer", "nail_link", "box"),
        sites=("goal", "nailHead"),
        geoms=("HammerHead", "HammerHandle"),
        joints=("NailSlideJoint",),
    ),
    "door-open-v3": TaskSpec(
        rule="none (rand_vec = door body position = obj_init_pos; _target_pos = rand + (-0.3, -0.45, 0))",
        reject=lambda rv: False,
        reset_bodies=("door",),
        reset_sites=("goal",),
        attrs=("obj_init_pos", "_target_pos", "init_tcp", "objHeight", "maxPullDist", "target_reward"),
        bodies=("door",),
        sites=("goal",),
        geoms=("handle",),
        joints=("doorjoint",),
    ),
    "assembly-v3": TaskSpec(
        rule="reject while ||rand[0:2] - rand[3:5]|| < 0.1 (never fires: obj fixed at (0, 0.6), goal y >= 0.75); "
        "obj_init_pos=rand[0:3], _target_pos=rand[3:6], peg body pos = _target_pos - (0, 0, 0.05)",
        reject=_xy_rule(0.1),
        reset_bodies=("peg",),
        reset_sites=("pegTop",),
        attrs=("obj_init_pos", "_target_pos", "init_tcp"),
        bodies=("RoundNut", "peg"),
        sites=("RoundNut", "RoundNut-8", "pegTop"),
        geoms=("WrenchHandle",),
        joints=(),
    ),
}


def make_env(task: str) -> Any:
    """Build the task's env class directly, goal-observable, with the matching observation clip box."""
    from metaworld.env_dict import ENV_CLS_MAP

    env = ENV_CLS_MAP[task]()
    env._partially_observable = False
    # sawyer_observation_space is a cached_property computed in __init__ while partially observable (goal bounds
    # zero); drop it so step() clips the goal to goal_space, as set_task does when observability changes.
    del env.sawyer_observation_space
    env.observation_space = env.sawyer_observation_space
    obs_low = env.sawyer_observation_space.low
    assert np.allclose(obs_low[36:39], env.goal_space.low), "goal bounds not refreshed"
    return env


def draw_rand_vec(env: Any, spec: TaskSpec, rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """Draw uniformly in ``_random_reset_space`` until the task's reset rule accepts; return (rand_vec, draws)."""
    low, high = env._random_reset_space.low, env._random_reset_space.high
    for draws in range(1, 10_000):
        rv = rng.uniform(low, high).astype(np.float64)
        if not spec.reject(rv):
            return rv, draws
    raise RuntimeError("rand_vec rule never satisfied")


def reset_to(env: Any, rand_vec: np.ndarray) -> np.ndarray:
    """Set the task from ``rand_vec`` (no MT1 pickle) and reset; return the reset observation."""
    env._set_task_called = True
    env._freeze_rand_vec = True
    env._last_rand_vec = rand_vec.copy()
    obs, _ = env.reset()
    assert env.curr_path_length == 0
    assert np.allclose(obs[36:39], env._target_pos), "obs[36:39] is not the goal"
    return np.asarray(obs, dtype=np.float64)


def extras(env: Any, spec: TaskSpec) -> dict[str, np.ndarray]:
    """Quantities the reward/success read that are not (or not exactly) in the observation."""
    d = env.data
    out = {
        "tcp_center": np.array(env.tcp_center, dtype=np.float64),
        "body_xpos": np.array([d.body(n).xpos for n in COMMON_BODIES + spec.bodies], dtype=np.float64),
        "site_xpos": np.array([d.site(n).xpos for n in COMMON_SITES + spec.sites], dtype=np.float64),
        "geom_xpos": np.array([d.geom(n).xpos for n in spec.geoms], dtype=np.float64).reshape(-1, 3),
        "joint_qpos": np.array([d.joint(n).qpos[0] for n in spec.joints], dtype=np.float64),
    }
    if spec.contact:
        out["touching_main_object"] = np.array(bool(env.touching_main_object))
    return out


def sim_warnings(env: Any) -> int:
    """Total MuJoCo warning count since the last mj_resetData."""
    return int(sum(w.number for w in env.data.warning))


class ClipCounter:
    """Counts observation entries that step() actually clipped (compares against the unclipped frame stack)."""

    def __init__(self) -> None:
        self.count = 0
        self._prev: np.ndarray | None = None

    def reset(self, env: Any) -> None:
        """Remember the current frame after reset."""
        self._prev = np.array(env._prev_obs, dtype=np.float64)

    def step(self, env: Any, obs: np.ndarray) -> None:
        """Rebuild the unclipped step observation from ``_prev_obs`` and count differences."""
        assert self._prev is not None
        cur = np.array(env._prev_obs, dtype=np.float64)
        raw = np.hstack((cur, self._prev, env._target_pos))
        self.count += int(np.sum(raw != obs))
        self._prev = cur


def stack(rows: list[dict[str, np.ndarray]], prefix: str) -> dict[str, np.ndarray]:
    """Stack a list of same-keyed dicts into arrays with ``prefix`` on the key."""
    return {prefix + k: np.stack([r[k] for r in rows]) for k in rows[0]}


def random_episodes(env: Any, spec: TaskSpec, seeds: list[int], steps: int, clip: ClipCounter) -> dict[str, Any]:
    """Random-action rollouts from seeded rand_vecs; returns ``ep_*`` and ``step_*`` arrays."""
    eps: list[dict[str, np.ndarray]] = []
    all_steps: list[dict[str, np.ndarray]] = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        rv, draws = draw_rand_vec(env, spec, rng)
        obs = reset_to(env, rv)
        clip.reset(env)
        ep: dict[str, np.ndarray] = {
            "seed": np.array(seed),
            "rand_vec": rv,
            "rand_vec_draws": np.array(draws),
            "qpos": env.data.qpos.copy(),
            "qvel": env.data.qvel.copy(),
            "mocap_pos": env.data.mocap_pos.copy(),
            "mocap_quat": env.data.mocap_quat.copy(),
            "obs": obs,
            "model_body_pos": np.array([env.model.body(n).pos for n in spec.reset_bodies]).reshape(-1, 3),
            "model_site_pos": np.array([env.model.site(n).pos for n in spec.reset_sites]).reshape(-1, 3),
        }
        for a in spec.attrs:
            ep["attr_" + a] = np.array(getattr(env, a), dtype=np.float64)  # copies (init_*_pad are live views)
        ep.update({"reset_" + k: v for k, v in extras(env, spec).items()})
        rows = []
        for _ in range(steps):
            action = rng.uniform(-1.0, 1.0, size=4)
            obs, reward, terminated, truncated, info = env.step(action)
            clip.step(env, obs)
            assert not terminated and not truncated
            row = {
                "action": action,
                "obs": np.asarray(obs, dtype=np.float64),
                "reward": np.array(float(reward)),
                "qpos": env.data.qpos.copy(),
                "qvel": env.data.qvel.copy(),
                "mocap_pos": env.data.mocap_pos.copy(),
            }
            row.update({"info_" + f: np.array(float(info[f])) for f in INFO_FIELDS})
            row.update(extras(env, spec))
            rows.append(row)
        ep["sim_warnings"] = np.array(sim_warnings(env))
        eps.append(ep)
        all_steps.append({k: np.stack([r[k] for r in rows]) for k in rows[0]})
    return {**stack(eps, "ep_"), **stack(all_steps, "step_")}


def expert_episodes(env: Any, task: str, spec: TaskSpec, seeds: list[int], clip: ClipCounter) -> dict[str, Any]:
    """Closed-loop rollouts of Meta-World's scripted policy for ``task``; returns ``expert_*`` arrays."""
    from metaworld.policies import ENV_POLICY_MAP

    policy = ENV_POLICY_MAP[task]()
    summary: list[dict[str, np.ndarray]] = []
    full: list[dict[str, np.ndarray]] = []
    for i, seed in enumerate(seeds):
        rv, _ = draw_rand_vec(env, spec, np.random.default_rng(seed))
        obs = reset_obs = reset_to(env, rv)
        clip.reset(env)
        keep = i < FULL_EXPERT_EPISODES
        rec: dict[str, list[np.ndarray]] = {k: [] for k in ("action", "obs", "reward", "success", "qpos", "qvel")}
        rec["mocap_pos"] = []
        reset_qpos, reset_qvel = env.data.qpos.copy(), env.data.qvel.copy()
        ret, first = 0.0, -1
        for t in range(EXPERT_STEPS):
            action = policy.get_action(obs.copy())  # door-open's policy edits its argument in place
            nobs, reward, terminated, truncated, info = env.step(action)
            clip.step(env, nobs)
            assert not terminated and truncated == (t == EXPERT_STEPS - 1)
            ret += float(reward)
            if first < 0 and float(info["success"]) > 0.5:
                first = t
            if keep:
                for k, v in (
                    ("action", np.asarray(action, dtype=np.float64)),
                    ("obs", np.asarray(nobs, dtype=np.float64)),
                    ("reward", np.array(float(reward))),
                    ("success", np.array(float(info["success"]) > 0.5)),
                    ("qpos", env.data.qpos.copy()),
                    ("qvel", env.data.qvel.copy()),
                    ("mocap_pos", env.data.mocap_pos.copy()),
                ):
                    rec[k].append(v)
            obs = nobs
        summary.append(
            {
                "seed": np.array(seed),
                "rand_vec": rv,
                "reset_obs": reset_obs,
                "success": np.array(first >= 0),
                "first_success_step": np.array(first),
                "return": np.array(ret),
                "sim_warnings": np.array(sim_warnings(env)),
            }
        )
        if keep:
            full.append(
                {"reset_qpos": reset_qpos, "reset_qvel": reset_qvel, **{k: np.stack(v) for k, v in rec.items()}}
            )
    out = stack(summary, "expert_")
    if full:
        out.update(stack(full, "expert_full_"))
    return out


def metadata(env: Any, task: str, spec: TaskSpec, argv: list[str]) -> dict[str, Any]:
    """Versions, constants and bounds used for ``task``; XML defaults of the fields reset_model overwrites."""
    import mujoco

    xml = mujoco.MjModel.from_xml_path(env.model_name)
    weld = [i for i in range(env.model.neq) if env.model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD]
    m = env.model
    from metaworld.policies import ENV_POLICY_MAP

    return {
        "meta_task": np.array(task),
        "meta_env_class": np.array(type(env).__name__),
        "meta_policy_class": np.array(ENV_POLICY_MAP[task].__name__),
        "meta_metaworld_version": np.array(version("metaworld")),
        "meta_mujoco_version": np.array(mujoco.__version__),
        "meta_gymnasium_version": np.array(version("gymnasium")),
        "meta_numpy_version": np.array(np.__version__),
        "meta_date": np.array(datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")),
        "meta_command": np.array(" ".join([sys.executable, *argv])),
        "meta_rand_vec_rule": np.array(spec.rule),
        "meta_reward_function_version": np.array(env.reward_function_version),
        "meta_frame_skip": np.array(env.frame_skip),
        "meta_timestep": np.array(m.opt.timestep),
        "meta_action_scale": np.array(env.action_scale),
        "meta_mocap_low": np.asarray(env.mocap_low, dtype=np.float64),
        "meta_mocap_high": np.asarray(env.mocap_high, dtype=np.float64),
        "meta_hand_init_pos": np.asarray(env.hand_init_pos, dtype=np.float64),
        "meta_hand_init_pos_dtype": np.array(str(np.asarray(env.hand_init_pos).dtype)),
        "meta_hand_space_low": env._HAND_SPACE.low.astype(np.float64),
        "meta_hand_space_high": env._HAND_SPACE.high.astype(np.float64),
        "meta_obs_low": env.sawyer_observation_space.low.astype(np.float64),
        "meta_obs_high": env.sawyer_observation_space.high.astype(np.float64),
        "meta_random_reset_low": env._random_reset_space.low.astype(np.float64),
        "meta_random_reset_high": env._random_reset_space.high.astype(np.float64),
        "meta_goal_space_low": env.goal_space.low.astype(np.float64),
        "meta_goal_space_high": env.goal_space.high.astype(np.float64),
        "meta_max_path_length": np.array(env.max_path_length),
        "meta_nq": np.array(m.nq),
        "meta_nv": np.array(m.nv),
        "meta_ctrlrange": m.actuator_ctrlrange.astype(np.float64),
        "meta_weld_eq_data": m.eq_data[weld].astype(np.float64),
        "meta_weld_eq_data_xml": xml.eq_data[weld].astype(np.float64),
        "meta_reset_body_names": np.array(spec.reset_bodies, dtype=str),
        "meta_reset_body_pos_xml": np.array([xml.body(n).pos for n in spec.reset_bodies]).reshape(-1, 3),
        "meta_reset_body_parents": np.array(
            [xml.body(int(xml.body(n).parentid[0])).name for n in spec.reset_bodies], dtype=str
        ),
        "meta_reset_site_names": np.array(spec.reset_sites, dtype=str),
        "meta_reset_site_pos_xml": np.array([xml.site(n).pos for n in spec.reset_sites]).reshape(-1, 3),
        "meta_reset_site_parents": np.array(
            [xml.body(int(xml.site(n).bodyid[0])).name for n in spec.reset_sites], dtype=str
        ),
        "meta_attr_names": np.array(spec.attrs, dtype=str),
        "meta_step_body_names": np.array(COMMON_BODIES + spec.bodies, dtype=str),
        "meta_step_site_names": np.array(COMMON_SITES + spec.sites, dtype=str),
        "meta_step_geom_names": np.array(spec.geoms, dtype=str),
        "meta_step_joint_names": np.array(spec.joints, dtype=str),
        "meta_info_fields": np.array(INFO_FIELDS, dtype=str),
        "meta_expert_steps": np.array(EXPERT_STEPS),
    }


def check_reset(task: str, spec: TaskSpec, env: Any, data: dict[str, Any]) -> bool:
    """Episode 0's reset state must be reproduced after other episodes and in a fresh env (bitwise)."""
    rv = data["ep_rand_vec"][0]
    ok = True
    for e in (env, make_env(task)):
        obs = reset_to(e, rv)
        ok &= bool(np.array_equal(obs, data["ep_obs"][0]) and np.array_equal(e.data.qpos, data["ep_qpos"][0]))
        ok &= bool(np.array_equal(e.data.qvel, data["ep_qvel"][0]))
    return ok


def run_task(task: str, args: argparse.Namespace, argv: list[str]) -> dict[str, Any]:
    """Record one task's fixture file; return a summary row for the table."""
    t0 = time.perf_counter()
    spec = SPECS[task]
    env = make_env(task)
    clip = ClipCounter()
    data = random_episodes(env, spec, [args.seed + i for i in range(args.episodes)], args.steps, clip)
    data["meta_reset_reproducible"] = np.array(check_reset(task, spec, env, data))
    data["meta_init_pad_is_live_view"] = np.array(bool(np.shares_memory(env.init_left_pad, env.data.xpos)))
    t1 = time.perf_counter()
    seeds = [args.seed + EXPERT_SEED_OFFSET + i for i in range(args.expert_episodes)]
    data.update(expert_episodes(env, task, spec, seeds, clip))
    data.update(metadata(env, task, spec, argv))
    data["meta_obs_clip_count"] = np.array(clip.count)
    out = Path(args.out) / f"{task}.npz"
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **data)
    t2 = time.perf_counter()
    return {
        "task": task,
        "succ": int(data["expert_success"].sum()),
        "n": len(seeds),
        "ret": float(data["expert_return"].mean()) if seeds else float("nan"),
        "wall": t2 - t0,
        "expert_wall": t2 - t1,
        "bytes": out.stat().st_size,
        "repro": bool(data["meta_reset_reproducible"]),
        "clip": clip.count,
    }


def main(argv: list[str] | None = None) -> None:
    """CLI entry point."""
    argv = sys.argv if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="tests/data/metaworld")
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--expert-episodes", type=int, default=40)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv[1:])
    if not 1 <= args.steps < 500:
        p.error("--steps must be in [1, 500) (max_path_length is 500)")
    warnings.filterwarnings("ignore", message="Constant\\(s\\) may be too high")
    rows = [run_task(t, args, argv) for t in args.tasks]
    print(
        f"{'task':<16}{'expert succ':>13}{'mean return':>13}{'wall s':>9}{'expert s':>10}{'KiB':>8}"
        f"{'reset ok':>10}{'clipped':>9}"
    )
    for r in rows:
        print(
            f"{r['task']:<16}{r['succ']:>7d}/{r['n']:<5d}{r['ret']:>13.2f}{r['wall']:>9.1f}{r['expert_wall']:>10.1f}"
            f"{r['bytes'] / 1024:>8.0f}{r['repro']!s:>10}{r['clip']:>9d}"
        )


if __name__ == "__main__":
    main()
