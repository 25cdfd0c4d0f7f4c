"""`python -m benchmarks.throughput`: the sections (each a list of named cases), the budget, the JSON rewritten after
every case (so a time-out keeps what finished), the summary (ratios, targets) and the table."""

from __future__ import annotations

import argparse
import json
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax

from benchmarks.throughput.cases import brax_case, compile_case, ours_case, physics_case, sampled_case, update_case
from benchmarks.throughput.settings import JSON_NAME, floats, ints, parse, words
from mnse_jax.envs import make as make_env
from mnse_jax.runner.provenance import provenance


@dataclass
class Bench:
    """The run's arguments, results (the JSON) and clock."""

    args: argparse.Namespace
    path: Path
    results: dict[str, Any]
    start: float = field(default_factory=time.perf_counter)

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def save(self) -> None:
        self.results["meta"]["elapsed_s"] = self.elapsed()
        self.results["summary"] = summarize(self.results["sections"])
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.results, indent=2, default=float))
        tmp.replace(self.path)

    def cases(self, section: str) -> dict[str, Any]:
        return self.results["sections"].setdefault(section, {})


def device_memory() -> dict[str, int] | None:
    """Process-wide device memory counters (peak is cumulative since start); None on CPU."""
    stats = jax.devices()[0].memory_stats()
    if not stats:
        return None
    return {k: int(stats[k]) for k in ("peak_bytes_in_use", "bytes_in_use", "bytes_limit") if k in stats}


def run_cases(bench: Bench, section: str, cases: list[tuple[str, Callable[[], dict[str, Any]]]]) -> None:
    """Run each (name, fn) unless the budget is spent; a case's estimate is the slowest case so far."""
    results, slowest = bench.cases(section), 0.0
    for name, fn in cases:
        if name in results:  # already measured in this run (e.g. 1 seed in the train section)
            continue
        if bench.elapsed() + slowest > bench.args.budget_s:  # the slowest case so far would not fit
            when = f"at {bench.elapsed():.0f} s, a ~{slowest:.0f} s case ends past {bench.args.budget_s:g} s"
            results[name] = {"skipped": f"budget: {when}"}
            print(f"  {section}/{name}: skipped (budget)", flush=True)
            bench.save()
            continue
        t = time.perf_counter()
        try:
            results[name] = {**fn(), "case_wall_s": time.perf_counter() - t, "device_memory": device_memory()}
        except Exception as err:  # keep the other cases; record what failed
            traceback.print_exc()
            results[name] = {"error": f"{type(err).__name__}: {err}"[:2000]}
        slowest = max(slowest, time.perf_counter() - t)
        print(f"  {section}/{name}: {brief(results[name])}  [{bench.elapsed():.0f} s]", flush=True)
        bench.save()


def brief(record: dict[str, Any]) -> str:
    keys = ("env_steps_per_s", "ms_per_update", "to_first_eval_s", "compile_s", "skipped", "error")
    return "  ".join(
        f"{k}={record[k]:.4g}" if isinstance(record[k], float) else f"{k}={record[k]}" for k in keys if k in record
    )


def summarize(sections: dict[str, Any]) -> dict[str, Any]:
    """Ratios and the speed targets from whatever sections finished (None where a number is missing)."""
    sps = lambda sec, name: sections.get(sec, {}).get(name, {}).get("env_steps_per_s")
    div = lambda x, y: x / y if x is not None and y else None
    train = sections.get("train", {})
    out: dict[str, Any] = {"ours_over_brax": {}, "mnse_time_over_sac": {}, "seeds_speedup": {}}
    algos = sorted({name.split("/", 1)[0] for name in train} - {"brax"})  # sac, mnse, ...
    for setting in sorted({name.split("/", 1)[1] for name in train}):
        for algo in algos:
            out["ours_over_brax"][f"{algo}/{setting}"] = div(
                sps("train", f"{algo}/{setting}"), sps("train", f"brax/{setting}")
            )
        out["mnse_time_over_sac"][setting] = div(sps("train", f"sac/{setting}"), sps("train", f"mnse/{setting}"))
    for name in sections.get("seeds", {}):
        algo = name.split("/seeds")[0]
        out["seeds_speedup"][name] = div(sps("seeds", name), sps("seeds", f"{algo}/seeds1"))
    update = sections.get("update", {})
    for name, case in update.items():  # in-program sampling + normalization cost over the isolated update
        algo, _, rest = name.partition("/")
        if rest.startswith("sampled"):
            isolated = update.get(f"{algo}/seeds1", {}).get("ms_per_update")
            sampled = case.get("ms_per_update")
            out.setdefault("sampled_minus_isolated_ms", {})[name] = (
                sampled - isolated if sampled is not None and isolated is not None else None
            )
    compiled = [c.get("startup_s") for k, c in sections.get("compile", {}).items() if k.startswith("sac/")]
    check = lambda v, ok: {"value": v, "met": None if v is None else bool(ok(v))}
    sac_brax = [v for k, v in out["ours_over_brax"].items() if k.startswith("sac/") and v is not None]
    mnse = [v for v in out["mnse_time_over_sac"].values() if v is not None]
    speed16 = [v for k, v in out["seeds_speedup"].items() if k.endswith("seeds16") and v is not None]
    out["targets"] = {
        "sac_over_brax>=2.5 (min over settings)": check(min(sac_brax, default=None), lambda v: v >= 2.5),
        "mnse_time_over_sac<=1.15 (max over settings)": check(max(mnse, default=None), lambda v: v <= 1.15),
        "seeds16_speedup>=5 (min over algos)": check(min(speed16, default=None), lambda v: v >= 5.0),
        "sac_startup_to_first_eval_s<30": check(compiled[0] if compiled else None, lambda v: v < 30.0),
    }
    return out


def table(results: dict[str, Any]) -> str:
    """One line per case: the section, the case and its main numbers."""
    lines = [f"{'section':<8} {'case':<26} {'env steps/s':>12} {'ms/update':>10} {'compile s':>10} {'note'}"]
    for section, cases in results["sections"].items():
        for name, r in cases.items():
            comp = r.get("compile_s", r.get("chunk_compile_s"))
            cells = [r.get("env_steps_per_s"), r.get("ms_per_update"), comp]
            text = [
                f"{c:>{w}.4g}" if isinstance(c, float) else f"{'-':>{w}}"
                for c, w in zip(cells, (12, 10, 10), strict=True)
            ]
            startup = (
                f"first eval {r['to_first_eval_s']:.1f} s, startup {r['startup_s']:.1f} s" if "startup_s" in r else ""
            )
            note = r.get("skipped") or r.get("error") or startup
            lines.append(f"{section:<8} {name:<26} {' '.join(text)} {note}")
    lines.append("targets: " + json.dumps(results["summary"]["targets"]))
    return "\n".join(lines)


def section_physics(bench: Bench) -> None:
    a, cases = bench.args, []
    for name in words(a.physics_envs):
        env = make_env(name, actuator="none")  # the training env stack: AutoReset(Episode(Actuator(base)))
        cases += [
            (f"{name}/{n}", lambda e=env, n=n: physics_case(e, n, a.physics_steps, a.repeats))
            for n in ints(a.physics_num_envs)
        ]
        if name in ("ant", "halfcheetah", "hopper", "walker2d", "humanoid"):
            import brax.envs

            raw = brax.envs.get_environment(name, backend="mjx")  # no wrappers: no auto-reset, no time limit
            cases += [
                (f"{name}/{n}/raw_brax", lambda e=raw, n=n: physics_case(e, n, a.physics_steps, a.repeats))
                for n in ints(a.raw_num_envs)
            ]
    run_cases(bench, "physics", cases)


def section_update(bench: Bench) -> None:
    """Every algo at every seed count, then the speed variants of the first algo (`<algo>/seeds<n>/<variant>`)."""
    a = bench.args
    cases = [
        (f"{algo}/seeds{s}", lambda algo=algo, s=s: update_case(a, algo, s))
        for s in ints(a.update_seeds)
        for algo in words(a.algos)
    ]
    first = words(a.algos)[0]
    cases += [
        (f"{first}/seeds{s}/{v}", lambda s=s, v=v: update_case(a, first, s, v))
        for s in ints(a.update_seeds)
        for v in words(a.update_variants)
    ]
    n = ints(a.train_num_envs)[0]
    cases += [(f"{algo}/sampled{n}", lambda algo=algo: sampled_case(a, algo)) for algo in words(a.algos)]
    run_cases(bench, "update", cases)


def section_train(bench: Bench) -> None:
    """Per setting (num_envs, updates per env step): ours, then Brax."""
    a, cases = bench.args, []
    for n in ints(a.train_num_envs):
        for ratio in floats(a.ratios):
            cases += [
                (f"{algo}/{n}/{ratio:g}", lambda algo=algo, n=n, r=ratio: ours_case(a, algo, n, r, 1))
                for algo in words(a.algos)
            ]
            if not a.skip_brax:
                cases.append((f"brax/{n}/{ratio:g}", lambda n=n, r=ratio: brax_case(a, n, r)))
    run_cases(bench, "train", cases)


def section_seeds(bench: Bench) -> None:
    a, n, ratio = bench.args, bench.args.seeds_num_envs, bench.args.seeds_ratio
    cases = bench.cases("seeds")
    for algo in words(a.algos):  # 1 seed is the train section's program: reuse its number
        same = bench.cases("train").get(f"{algo}/{n}/{ratio:g}", {})
        if 1 in ints(a.seeds) and "env_steps_per_s" in same:
            cases[f"{algo}/seeds1"] = {**same, "reused_from": f"train/{algo}/{n}/{ratio:g}"}
    run_cases(
        bench,
        "seeds",
        [
            (f"{algo}/seeds{s}", lambda algo=algo, s=s: ours_case(a, algo, n, ratio, s))
            for s in ints(a.seeds)
            for algo in words(a.algos)
        ],
    )


def section_compile(bench: Bench) -> None:
    a = bench.args
    run_cases(
        bench,
        "compile",
        [(f"{algo}/{a.compile_env}", lambda algo=algo: compile_case(a, algo)) for algo in words(a.algos)],
    )


RUNNERS: dict[str, Callable[[Bench], None]] = {
    "compile": section_compile,
    "physics": section_physics,
    "update": section_update,
    "train": section_train,
    "seeds": section_seeds,
}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the selected sections, print the table, return (and write) the results."""
    args = parse(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    command = None if argv is None else ["python", "-m", "benchmarks.throughput", *argv]
    meta = {"device_count": jax.device_count(), "args": {k: str(v) for k, v in vars(args).items()}}
    bench = Bench(args, args.out / JSON_NAME, {"provenance": provenance(command), "meta": meta, "sections": {}})
    bench.save()
    for section in words(args.sections):
        t = time.perf_counter()
        print(f"== {section} (at {bench.elapsed():.0f} s)", flush=True)
        RUNNERS[section](bench)
        meta.setdefault("section_s", {})[section] = time.perf_counter() - t
        print(f"== {section}: {time.perf_counter() - t:.1f} s", flush=True)
        bench.save()
    print(table(bench.results), flush=True)
    return bench.results
