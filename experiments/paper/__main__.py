"""One command per figure of the paper: plan its grid, run it, and write its summary JSON, PNG and markdown table.

    python -m experiments.paper fig4 --env ant --plan          # the device calls, their jobs and estimates
    python -m experiments.paper fig4 --env ant --only ant/sac --budget-s 540   # one call's jobs
    python -m experiments.paper fig3 --select-coefs            # NovelD / MinRed coefficients on seeds 100, 101
    python -m experiments.paper fig3 --summarize-only          # rebuild the figure from the files under --out

Writes under <out>/<figure>/: one run directory per job (<env>/<job>/: metrics.jsonl streamed per chunk,
config.yaml with its preset, job.json), summary.json (provenance, per-run curves, statistics), <figure>.png and
<figure>.md; Figure 3 also coefs.json (the chosen coefficients). Extra `key=value` arguments after `--` go to
every run's TrainConfig. experiments/README.md lists which calls make which figure.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from experiments.paper import figures, grid, runner, summary
from mnse_jax.runner.provenance import provenance

DEFAULTS = {
    "fig3": (
        ("ant", "halfcheetah", "hopper", "walker2d", "humanoid", "pick-place", "hammer", "door-open", "assembly"),
        ("mnse", "sac", "noveld", "minred"),
        5,
    ),
    "fig4": (("ant", "halfcheetah"), ("sac", "mnse", "td3", "ppo"), 5),
    "fig5": (("ant", "halfcheetah", "hopper", "walker2d"), ("mnse",), 3),
}


def _list(text: str | None, cast: type = str) -> tuple | None:
    return None if text is None else tuple(cast(v) for v in text.split(",") if v)


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m experiments.paper", description=__doc__)
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = "key=value arguments after -- go to every run's TrainConfig"
    p.add_argument("figure", choices=sorted(DEFAULTS))
    p.add_argument("--env", help="comma list of environments (default: the figure's)")
    p.add_argument("--algos", help="comma list of algorithms (default: the figure's)")
    p.add_argument("--out", type=Path, default=Path("results/paper"))
    p.add_argument("--seeds", type=int, help="reported seeds 0 .. seeds-1 (default: 5; fig5: 3)")
    p.add_argument("--steps", type=int, default=1_000_000, help="env steps per run")
    p.add_argument("--eaps", help=f"fig4's EAP values (default {','.join(map(str, grid.FIG4_EAPS))})")
    p.add_argument("--ns", help=f"fig5's N values (default {','.join(map(str, grid.FIG5_NS))})")
    p.add_argument("--coefs", help="fig3's coefficient grid for --select-coefs (default the paper's 5e-3 .. 5e-1)")
    p.add_argument("--select-seeds", type=int, default=2, help="seeds per coefficient in --select-coefs")
    p.add_argument("--select-coefs", action="store_true", help="fig3: run the coefficient selection jobs")
    p.add_argument("--preset", help="one preset for every algorithm (tests: smoke); default: grid.PRESET")
    p.add_argument("--ctrl-cost-on", default="y", choices=("y", "u"))
    p.add_argument("--call-s", type=float, default=540.0, help="estimated seconds per device call in --plan")
    p.add_argument("--budget-s", type=float, help="stop (resumably) after this many seconds")
    p.add_argument("--only", help="comma list of env/job names to run (from --plan)")
    p.add_argument("--plan", action="store_true", help="print the device calls and their estimates; run nothing")
    p.add_argument("--summarize-only", action="store_true", help="rebuild JSON, PNG and table from the files")
    p.add_argument("--keep-checkpoints", action="store_true", help="keep finished runs' checkpoints")
    argv = sys.argv[1:] if argv is None else list(argv)
    cut = argv.index("--") if "--" in argv else len(argv)  # key=value TrainConfig overrides for every run
    args = p.parse_args(argv[:cut])
    args.overrides = argv[cut + 1 :]
    return args


def options(a: argparse.Namespace) -> grid.Options:
    envs, algos, seeds = DEFAULTS[a.figure]
    return grid.Options(
        envs=_list(a.env) or envs,
        algos=_list(a.algos) or algos,
        seeds=a.seeds or seeds,
        steps=a.steps,
        eaps=_list(a.eaps, float) or grid.FIG4_EAPS,
        ns=_list(a.ns, int) or grid.FIG5_NS,
        coefs=_list(a.coefs, float) or grid.COEF_GRID,
        select_seeds=a.select_seeds,
        preset=a.preset,
        ctrl_cost_on=a.ctrl_cost_on,
        overrides=tuple(a.overrides),
        call_s=a.call_s,
    )


def plan_jobs(a: argparse.Namespace, o: grid.Options, chosen: dict) -> list[grid.Job]:
    if a.figure == "fig4":
        return grid.fig4(o)
    if a.figure == "fig5":
        return grid.fig5(o)
    coefs = {env: {algo: e["coef"] for algo, e in by.items()} for env, by in chosen.items()}
    return grid.select_coefs(o) if a.select_coefs else grid.fig3(o, coefs)


def print_plan(a: argparse.Namespace, o: grid.Options, jobs: list[grid.Job]) -> list[dict]:
    """The device calls: command, jobs (configs) and estimated seconds of each; also returned."""
    todo = [j for j in jobs if not runner.finished(j, a.out)]
    plan = []
    base = f"python -m experiments.paper {a.figure} --out {a.out}" + (" --select-coefs" if a.select_coefs else "")
    extra = (" -- " + " ".join(o.overrides)) if o.overrides else ""
    for i, call in enumerate(grid.calls(todo, o.call_s), 1):
        only = ",".join(f"{j.env}/{j.name}" for j in call)
        est = sum(j.estimate_s() for j in call)
        cmd = f"{base} --env {','.join(sorted({j.env for j in call}))} --only {only} --budget-s {o.call_s:g}{extra}"
        plan.append({"call": i, "command": cmd, "estimate_s": round(est), "jobs": [list(j.keys) for j in call]})
        print(f"call {i} (~{est / 60:.1f} min): {cmd}")
        for j in call:
            print(f"    {j.env}/{j.name}: {j.runs} runs x {j.steps} steps, ~{j.estimate_s():.0f} s: {' '.join(j.keys)}")
    if a.figure == "fig3" and not a.select_coefs:
        missing = [f"{e}/{b}" for e in o.envs for b in o.algos if b in ("noveld", "minred") and not _has(a, e, b)]
        if missing:
            print(f"not planned until `--select-coefs` has run: {', '.join(missing)}")
    print(f"{len(plan)} call(s), ~{sum(p['estimate_s'] for p in plan) / 60:.0f} min of device time (estimate)")
    return plan


def _has(a: argparse.Namespace, env: str, algo: str) -> bool:
    return algo in summary.chosen_coefs(a.out).get(env, {})


def write_summary(a: argparse.Namespace, o: grid.Options, status: dict, chosen: dict) -> dict:
    """summary.json, <figure>.png and <figure>.md under <out>/<figure>/, from the files."""
    root = a.out / a.figure
    root.mkdir(parents=True, exist_ok=True)
    runs = summary.collect(a.out, a.figure)
    stats = summary.statistics(runs)
    result = {
        "figure": a.figure,
        "provenance": provenance(),
        "options": {k: v for k, v in o.__dict__.items()},
        "status": status,
        "presets": {algo: o.preset or grid.PRESET[algo] for algo in o.algos},
        "coefs": {e: {b: {**v, "seeds": list(v["seeds"])} for b, v in by.items()} for e, by in chosen.items()},
        "stats": stats,
        "runs": runs,
    }
    (root / "summary.json").write_text(json.dumps(result, indent=1, default=str))
    (root / f"{a.figure}.md").write_text(summary.markdown(a.figure, stats, runs))
    figures.plot(a.figure, runs, stats, root / f"{a.figure}.png")
    print(f"wrote {root / 'summary.json'}, {root / (a.figure + '.png')}, {root / (a.figure + '.md')}")
    return result


def main(argv: list[str] | None = None) -> dict:
    a = parse(argv)
    o = options(a)
    chosen = summary.chosen_coefs(a.out) if a.figure == "fig3" else {}
    jobs = plan_jobs(a, o, chosen)
    if a.only:
        wanted = set(_list(a.only))
        unknown = wanted - {f"{j.env}/{j.name}" for j in jobs}
        if unknown:
            raise SystemExit(f"--only {','.join(sorted(unknown))}: not a job of this plan (see --plan)")
        jobs = [j for j in jobs if f"{j.env}/{j.name}" in wanted]
    if a.plan:
        return {"plan": print_plan(a, o, jobs)}
    status = (
        {}
        if a.summarize_only
        else runner.run_jobs(jobs, a.out, budget_s=a.budget_s, keep_checkpoints=a.keep_checkpoints)
    )
    if a.figure == "fig3":
        chosen = summary.chosen_coefs(a.out)
        (a.out / "fig3").mkdir(parents=True, exist_ok=True)
        (a.out / "fig3" / "coefs.json").write_text(json.dumps(chosen, indent=1, default=list))
    return write_summary(a, o, status, chosen)


if __name__ == "__main__":
    main()
