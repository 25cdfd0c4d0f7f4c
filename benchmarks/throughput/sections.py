"""The sections: each builds its list of named cases from the arguments and runs them under the budget."""

from __future__ import annotations

from collections.abc import Callable

from benchmarks.throughput.brax_baseline import brax_case
from benchmarks.throughput.cases import compile_case, ours_case, physics_case, sampled_case, update_case
from benchmarks.throughput.harness import Bench, run_cases
from benchmarks.throughput.settings import floats, ints, words
from benchmarks.throughput.variants import pick, variant
from mnse_jax.envs import make as make_env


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


def train_variants(bench: Bench) -> list[str]:
    """`--train-variants`: names, or `auto` = the update section's fastest variant if it beats base by 5 %."""
    names = words(bench.args.train_variants)
    if names != ["auto"]:
        for v in names:
            variant(v)  # unknown names fail here, before any case runs
        return names
    best = pick(bench.cases("update"), words(bench.args.algos)[0])
    return [best] if best else []


def section_train(bench: Bench) -> None:
    """Per setting: ours, Brax, then ours with each train variant (`<algo>+<variant>/<n>/<ratio>`)."""
    a, cases, extra = bench.args, [], train_variants(bench)
    bench.results["meta"]["train_variants"] = extra
    for n in ints(a.train_num_envs):
        for ratio in floats(a.ratios):
            cases += [
                (f"{algo}/{n}/{ratio:g}", lambda algo=algo, n=n, r=ratio: ours_case(a, algo, n, r, 1))
                for algo in words(a.algos)
            ]
            if not a.skip_brax:
                cases.append((f"brax/{n}/{ratio:g}", lambda n=n, r=ratio: brax_case(a, n, r)))
            cases += [
                (f"{algo}+{v}/{n}/{ratio:g}", lambda algo=algo, n=n, r=ratio, v=v: ours_case(a, algo, n, r, 1, v))
                for v in extra
                for algo in words(a.algos)
            ]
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
