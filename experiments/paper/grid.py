"""The grids of the paper's Figures 3, 4 and 5: which programs (jobs) to run, their configurations, their estimated
device time, and how they pack into device calls of at most `call_s` seconds.

One job is one program: one algorithm on one environment with its EAP values and seeds vmapped (`eaps=[...]
seeds=K`), or one map size N (`mnse.mapping_bins`, a shape: a program of its own). A job whose estimate exceeds a
call is split over its EAP values, then over its seeds, so that every job fits one call (the GPU host keeps nothing
between calls; a job re-run on the same host resumes from its checkpoint).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from mnse_jax.agents.mnse.config import ALGORITHM_1_KEYS
from mnse_jax.envs.registry import ENVS

FIG4_EAPS = (1.0, 0.6, 0.4, 0.2, 0.1)
FIG5_NS = (2, 5, 10, 20, 40)
COEF_GRID = (5e-3, 1.5e-2, 5e-2, 1.5e-1, 5e-1)  # the paper's search range for NovelD / MinRed
SELECT_SEED = 100  # coefficients are chosen on seeds 100, 101, ...: never the reported ones (0 .. seeds-1)
# Every run of a figure uses this preset per algorithm (recorded in its config.yaml).
PRESET = {"sac": "fast", "mnse": "fast", "td3": "fast", "noveld": "fast", "minred": "fast", "ppo": "ppo_mjx"}
# The figures measure the paper's method: MNSE with Algorithm 1's objective, not this package's default (the joint
# objective; docs/mnse.md, section 7).
ALGO_KEYS = {"mnse": ALGORITHM_1_KEYS}
PPO_OWN_STEPS = 20_000_000  # Figure 4's PPO at its own budget, reported separately (name "ppo_own")

# Device-time model (one H200; docs/performance.md, results.md, ppo.md: ant, fast / ppo_mjx presets): env steps/s
# of one run and the aggregate that many vmapped runs saturate at; other envs scale by ENV_SPEED (a guess until
# measured); EVAL_S per evaluation of all runs. Rough: the lead's first calls calibrate it.
SPS = {"sac": (19_600, 146_000), "td3": (19_600, 146_000), "mnse": (13_600, 103_000)}
SPS |= {"noveld": (12_000, 45_000), "minred": (12_000, 45_000), "ppo": (400_000, 1_500_000)}
ENV_SPEED = {"ant": 1.0, "halfcheetah": 1.0, "hopper": 1.3, "walker2d": 1.1, "humanoid": 0.4}
ENV_SPEED |= dict.fromkeys(("pick-place", "hammer", "door-open", "assembly"), 0.2)  # Meta-World on MJX-Warp
COMPILE_S, EVAL_S = 90.0, 4.0  # compile of the four programs (MJX); one evaluation of every run


@dataclass(frozen=True)
class Options:
    """What the command line fixes for a whole figure (tests shrink it to pointmass / onestep)."""

    envs: tuple[str, ...]
    algos: tuple[str, ...]
    seeds: int = 5
    steps: int = 1_000_000
    eaps: tuple[float, ...] = FIG4_EAPS
    ns: tuple[int, ...] = FIG5_NS
    coefs: tuple[float, ...] = COEF_GRID
    select_seeds: int = 2
    preset: str | None = None  # one preset for every algorithm (tests: smoke); None: PRESET
    ctrl_cost_on: str = "y"
    overrides: tuple[str, ...] = ()
    call_s: float = 540.0


@dataclass(frozen=True)
class Job:
    """One program of a figure: `keys` are its `key=value` TrainConfig overrides."""

    figure: str
    env: str
    algo: str
    name: str  # unique within the figure, also its run directory: <out>/<figure>/<env>/<name>
    keys: tuple[str, ...]
    runs: int
    steps: int
    meta: dict = field(default_factory=dict, compare=False)  # eaps, seeds, N, coef, ...

    def run_dir(self, out: Path) -> Path:
        return out / self.figure / self.env / self.name

    def estimate_s(self) -> float:
        from mnse_jax.config.cli import parse_args

        config = parse_args(list(self.keys))
        single, cap = SPS[self.algo]
        speed = ENV_SPEED.get(self.env, 1.0) * min(self.runs * single, cap)
        evals = math.ceil(config.num_chunks / config.chunks_per_eval)
        return COMPILE_S + self.runs * config.total_env_steps / speed + EVAL_S * evals


def table2_eap(env: str) -> float:
    """The EAP of Table 2 for `env` (0.4 where the paper has none: the toy envs of the tests)."""
    return ENVS[env].paper_eap or 0.4


def _keys(o: Options, env: str, algo: str, steps: int, *extra: str) -> tuple[str, ...]:
    preset = o.preset or PRESET[algo]
    base = (f"preset={preset}", f"env={env}", f"algo={algo}", f"total_steps={steps}", f"ctrl_cost_on={o.ctrl_cost_on}")
    keys = (*ALGO_KEYS.get(algo, ()), *extra, *o.overrides)
    return (*base, f"checkpoint_every={steps}", "progress=false", *keys)


def _fit(figure: str, env: str, algo: str, name: str, o: Options, steps: int, eaps: tuple, extra: tuple) -> list[Job]:
    """Jobs for `eaps` x `o.seeds` runs, split over EAP values and then seeds until each fits a call."""
    groups, count = [eaps], o.seeds
    while True:
        jobs = []
        for g in groups:
            for first in range(0, o.seeds, count):
                n = min(count, o.seeds - first)
                tag = ("" if len(groups) == 1 else f"-eap{'_'.join(f'{e:g}' for e in g)}") + (
                    "" if count == o.seeds else f"-seed{first}"
                )
                sweep = (f"eaps=[{','.join(f'{e:g}' for e in g)}]",) if len(g) > 1 else (f"eap={g[0]:g}",)
                keys = _keys(o, env, algo, steps, *sweep, f"seeds={n}", f"seed={first}", *extra)
                meta = {"eaps": list(g), "seeds": list(range(first, first + n))}
                jobs.append(Job(figure, env, algo, name + tag, keys, len(g) * n, steps, meta))
        if max(j.estimate_s() for j in jobs) <= o.call_s or (len(groups) == len(eaps) and count == 1):
            return jobs
        if len(groups) < len(eaps):
            size = math.ceil(len(groups[0]) / 2)
            groups = [tuple(eaps[i : i + size]) for i in range(0, len(eaps), size)]
        else:
            count = max(1, math.ceil(count / 2))


def fig4(o: Options) -> list[Job]:
    """Return vs EAP: each algorithm's EAPs x seeds in one program (split only if it exceeds a call)."""
    jobs = []
    for env in o.envs:
        for algo in o.algos:
            jobs += _fit("fig4", env, algo, algo, o, o.steps, o.eaps, ("actuator=saturation",))
            if algo == "ppo" and o.steps < PPO_OWN_STEPS:
                jobs += _fit("fig4", env, algo, "ppo_own", o, PPO_OWN_STEPS, o.eaps, ("actuator=saturation",))
    return jobs


def select_coefs(o: Options) -> list[Job]:
    """Figure 3's bonus coefficients: each bonus algorithm's coefficient grid on seeds SELECT_SEED, ..."""
    jobs = []
    for env in o.envs:
        for algo in (a for a in o.algos if a in ("noveld", "minred")):
            coefs = f"{algo}.coefs=[{','.join(f'{c:g}' for c in o.coefs)}]"
            keys = _keys(o, env, algo, o.steps, "actuator=default", f"eap={table2_eap(env):g}")
            keys += (coefs, f"seeds={o.select_seeds}", f"seed={SELECT_SEED}")
            meta = {"coefs": list(o.coefs), "seeds": list(range(SELECT_SEED, SELECT_SEED + o.select_seeds))}
            jobs.append(Job("fig3", env, algo, f"{algo}-select", keys, len(o.coefs) * o.select_seeds, o.steps, meta))
    return jobs


def fig3(o: Options, chosen: dict[str, dict[str, float]]) -> list[Job]:
    """Learning curves at Table 2's actuators; NovelD / MinRed at the coefficient `chosen[env][algo]` (if chosen)."""
    jobs = []
    for env in o.envs:
        for algo in o.algos:
            extra: tuple[str, ...] = ("actuator=default",)
            if algo in ("noveld", "minred"):
                coef = chosen.get(env, {}).get(algo)
                if coef is None:
                    continue  # planned after --select-coefs
                extra += (f"{algo}.coef={coef:g}",)
            jobs += _fit("fig3", env, algo, algo, o, o.steps, (table2_eap(env),), extra)
    return jobs


def fig5(o: Options) -> list[Job]:
    """Return vs N: one MNSE program per (env, N) at Table 2's actuator, seeds vmapped."""
    jobs = []
    for env in o.envs:
        for n in o.ns:
            extra = ("actuator=default", f"mnse.mapping_bins={n}")
            for job in _fit("fig5", env, "mnse", f"N{n}", o, o.steps, (table2_eap(env),), extra):
                jobs.append(Job(**{**job.__dict__, "meta": {**job.meta, "N": n}}))
    return jobs


def calls(jobs: list[Job], call_s: float, remaining: dict[str, float] | None = None) -> list[list[Job]]:
    """Jobs packed in order into device calls of at most `call_s` estimated seconds (`remaining`: measured)."""
    out: list[list[Job]] = []
    load = call_s
    for job in jobs:
        t = (remaining or {}).get(job.name + "@" + job.env, job.estimate_s())
        if load + t > call_s:
            out.append([])
            load = 0.0
        out[-1].append(job)
        load += t
    return out
