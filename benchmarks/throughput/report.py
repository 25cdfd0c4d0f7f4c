"""What the benchmark reports: ratios against Brax and SAC, the targets, and a one-line-per-case table."""

from __future__ import annotations

import json
from typing import Any


def summarize(sections: dict[str, Any]) -> dict[str, Any]:
    """Ratios and the speed targets from whatever sections finished (None where a number is missing)."""
    sps = lambda sec, name: sections.get(sec, {}).get(name, {}).get("env_steps_per_s")
    div = lambda x, y: x / y if x is not None and y else None
    train, out = (
        sections.get("train", {}),
        {"ours_over_brax": {}, "mnse_time_over_sac": {}, "seeds_speedup": {}},
    )
    algos = sorted({name.split("/", 1)[0] for name in train} - {"brax"})  # sac, mnse, sac+<variant>, ...
    for setting in sorted({name.split("/", 1)[1] for name in train}):
        for algo in algos:
            out["ours_over_brax"][f"{algo}/{setting}"] = div(
                sps("train", f"{algo}/{setting}"), sps("train", f"brax/{setting}")
            )
        out["mnse_time_over_sac"][setting] = div(sps("train", f"sac/{setting}"), sps("train", f"mnse/{setting}"))
        for v in {a.split("+", 1)[1] for a in algos if "+" in a}:  # each variant against base, per algo
            for algo in ("sac", "mnse"):
                out.setdefault("variant_speedup", {})[f"{algo}+{v}/{setting}"] = div(
                    sps("train", f"{algo}+{v}/{setting}"), sps("train", f"{algo}/{setting}")
                )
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
            note = (
                r.get("skipped")
                or r.get("error")
                or (
                    f"first eval {r['to_first_eval_s']:.1f} s, startup {r['startup_s']:.1f} s"
                    if "startup_s" in r
                    else ""
                )
            )
            lines.append(f"{section:<8} {name:<26} {' '.join(text)} {note}")
    lines.append("targets: " + json.dumps(results["summary"]["targets"]))
    return "\n".join(lines)
