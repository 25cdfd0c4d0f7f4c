"""The figure commands (`python -m experiments.paper`) at CPU size on pointmass: plan, run, summarize, rebuild."""

from __future__ import annotations

import json

import pytest

from experiments.paper import grid
from experiments.paper.__main__ import main

pytest.importorskip("rliable", reason="the statistics need rliable: pip install -e '.[test]'")

TINY = [
    "num_envs=8",
    "hidden=[16]",
    "learning_starts=400",
    "log_every=200",
    "eval_every=400",
    "episode_length=20",
    "eval_episodes=2",
    "nse_states=2",
    "nse_samples=8",
    "compile_cache=null",
]


def test_jobs_split_until_each_fits_a_call():
    o = grid.Options(envs=("ant",), algos=("mnse",), call_s=200.0)
    jobs = grid.fig4(o)
    assert all(j.estimate_s() <= 200.0 for j in jobs) or all(j.runs == 1 for j in jobs)
    assert sum(j.runs for j in jobs) == 25  # every (EAP, seed) pair exactly once
    assert [(e, s) for j in jobs for e in j.meta["eaps"] for s in j.meta["seeds"]] == [
        (e, s) for e in grid.FIG4_EAPS for s in range(5)
    ]
    whole = grid.fig4(grid.Options(envs=("ant",), algos=("sac",)))
    assert len(whole) == 1 and "eaps=[1,0.6,0.4,0.2,0.1]" in whole[0].keys and "preset=fast" in whole[0].keys
    assert all(len(call) >= 1 for call in grid.calls(jobs, 200.0))
    # The figures run the paper's MNSE (Algorithm 1's objective), not the package's default joint objective.
    assert all({"mnse.objective=paper", "mnse.entropy=inner"} <= set(j.keys) for j in jobs)
    assert not any("mnse.objective" in k for k in whole[0].keys)


def test_fig3_waits_for_the_coefficient_selection(tmp_path):
    o = grid.Options(envs=("ant",), algos=("sac", "noveld"))
    assert [j.algo for j in grid.fig3(o, {})] == ["sac"]
    select = grid.select_coefs(o)
    assert [j.name for j in select] == ["noveld-select"] and "seed=100" in select[0].keys
    assert "noveld.coef=0.05" in grid.fig3(o, {"ant": {"noveld": 0.05}})[1].keys


@pytest.mark.slow
def test_fig4_on_pointmass_runs_summarizes_and_rebuilds_from_partial_files(tmp_path, capsys):
    args = ["fig4", "--env", "pointmass", "--algos", "sac,mnse", "--eaps", "1.0,0.4", "--seeds", "2"]
    args += ["--steps", "1200", "--preset", "smoke", "--out", str(tmp_path)]
    tiny = ["--", *TINY]
    plan = main([*args, "--plan", *tiny])["plan"]
    assert len(plan) == 1 and len(plan[0]["jobs"]) == 2  # sac and mnse, each one program of 2 EAPs x 2 seeds
    result = main([*args, *tiny])
    root = tmp_path / "fig4"
    assert result["status"] == {"pointmass/sac": "done", "pointmass/mnse": "done"}
    for name in ("summary.json", "fig4.png", "fig4.md"):
        assert (root / name).stat().st_size > 0
    assert len(result["runs"]) == 8 and all(r["finished"] for r in result["runs"])
    assert {(r["algo"], r["eap"], r["seed"]) for r in result["runs"]} == {
        (a, e, s) for a in ("sac", "mnse") for e in (1.0, 0.4) for s in (0, 1)
    }
    assert set(result["stats"]) == {"pointmass eap=1", "pointmass eap=0.4"}
    cell = result["stats"]["pointmass eap=0.4"]
    assert cell["algos"]["sac"]["n"] == 2 and set(cell["p_mnse_better"]) == {"sac"}
    assert "smoke" in (root / "pointmass" / "sac" / "config.yaml").read_text()  # the preset, recorded
    assert not (root / "pointmass" / "sac" / "checkpoints").exists()  # finished: the buffers are not kept
    assert main([*args, "--plan", *tiny])["plan"] == []  # nothing left to run

    again = main([*args, "--summarize-only", *tiny])
    assert again["stats"] == result["stats"] and again["runs"] == result["runs"]

    metrics = root / "pointmass" / "mnse" / "metrics.jsonl"  # a job killed after its 2nd chunk, mid-write
    lines = metrics.read_text().splitlines()
    metrics.write_text("\n".join(lines[:2]) + "\n" + lines[2][: len(lines[2]) // 2])
    (root / "fig4.png").unlink()
    partial = main([*args, "--summarize-only", *tiny])
    mnse = [r for r in partial["runs"] if r["algo"] == "mnse"]
    assert len(mnse) == 4 and not any(r["finished"] for r in mnse)
    assert all(r["final_env_steps"] == 800 for r in mnse)  # its last evaluation
    assert (root / "fig4.png").exists() and "(2)*" in (root / "fig4.md").read_text()  # marked as stopped early
    assert json.loads((root / "summary.json").read_text())["figure"] == "fig4"
