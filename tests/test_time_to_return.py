"""benchmarks.time_to_return on pointmass at CPU size: a reachable and an unreachable threshold from one streamed
run, the plan, and configuration parsing. The Brax anchors need MJX ant (GPU); they are not run here."""

from __future__ import annotations

import json

from benchmarks.time_to_return import cli, report
from benchmarks.time_to_return.configs import ABLATIONS, Spec, plan

SMALL = ["num_envs=16", "batch_size=64", "learning_starts=256", "updates_per_step=0.125", "episode_length=50"]
SMALL += ["buffer_size=20000", "hidden=[32,32]"]


def test_reachable_threshold_end_to_end_and_unreachable_from_the_same_stream(tmp_path):
    argv = ["--out", str(tmp_path), "--config", "sac_throughput gamma=0.99", "--repeats", "1", "--env", "pointmass"]
    argv += ["--budget-s", "1", "--threshold=-1e9", "--chunk-steps", "800", "--set", *SMALL]
    cli.main(argv)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "provenance" in summary and (tmp_path / "return_vs_wallclock.png").exists()
    (run,) = summary["runs"]
    assert run["reached"] and run["returncode"] == 0 and run["finished"]
    assert 0 < run["compile_s"] < run["cold_start_first_record_s"] <= run["cold_start_first_eval_s"]
    assert run["t_reach_s"] == run["cold_start_first_eval_s"] and run["t_reach_excl_compile_s"] > 0
    row = summary["configs"]["sac_throughput gamma=0.99"]
    assert row["reached"] == 1 and row["t_reach_s"]["median"] == run["t_reach_s"]
    events = report.read_stream(tmp_path / "runs" / "sac_throughput+gamma=0.99-seed0.jsonl")
    assert [e["event"] for e in events][-1] == "end"
    far = report.summarize_run(events, threshold=1e9)
    far.update(config="x")
    assert not far["reached"] and far["t_reach_s"] is None and far["best_return"] == run["best_return"]
    row = report.summarize_configs([far], ["x"])["x"]
    assert row["t_reach_s"] == "not reached" and row["best_return"]["median"] == run["best_return"]


def test_a_killed_run_keeps_its_curve(tmp_path):
    path = tmp_path / "r.jsonl"
    lines = [{"event": "start", "t": 0.1}, {"event": "eval", "t": 5.0, "env_steps": 10, "return": 2.0}]
    path.write_text("\n".join(json.dumps(x) for x in lines) + '\n{"event": "ev')  # cut off mid-line
    run = report.summarize_run(report.read_stream(path), threshold=1.0)
    assert run["reached"] and run["t_reach_s"] == 5.0 and not run["finished"] and run["evals"] == [[5.0, 10, 2.0]]


def test_specs_overrides_and_plan():
    spec = Spec.parse("sac_throughput critic_layer_norm=false gamma=0.99")
    args = spec.ours_args("ant", ("seeds=1",), 3, 25_000)
    assert args[:2] == ["algo=sac", "preset=throughput"] and args[-2:] == ["critic_layer_norm=false", "gamma=0.99"]
    agent, kwargs = Spec.parse("brax_ppo num_envs=2048").brax_kwargs(1, 250_000, 15.0)
    assert agent == "ppo" and kwargs["num_envs"] == 2048 and kwargs["seed"] == 1 and kwargs["num_evals"] >= 200
    lines = plan([Spec.parse(a) for a in ABLATIONS], repeats=3, budget_s=300, gpus=8)
    assert "8 runs fit" in lines[0] and lines[1].startswith("call 1:") and len(lines) == 2 + len(ABLATIONS) // 2
    assert "nothing fits" in plan([spec], 3, 600, 1)[-1]
