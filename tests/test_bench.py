"""The throughput benchmark (benchmarks.throughput): its bookkeeping (ratios, targets, budget, timing) and named
speed variants on hand-made numbers, and its CPU-sized variant end to end (no timing assertions)."""

from __future__ import annotations

import dataclasses
import json
import time

import pytest

from benchmarks import profile_summary
from benchmarks.throughput import cases, cli, settings
from benchmarks.throughput.settings import VARIANTS, variant
from mnse_jax.config import TrainConfig


def test_summarize_ratios_and_targets_from_hand_numbers():
    sections = {
        "train": {
            "sac/128/0.25": {"env_steps_per_s": 30_000.0},
            "mnse/128/0.25": {"env_steps_per_s": 25_000.0},
            "brax/128/0.25": {"env_steps_per_s": 10_000.0},
            "sac/1024/1": {"env_steps_per_s": 4_000.0},
            "mnse/1024/1": {"env_steps_per_s": 3_600.0},
            "brax/1024/1": {"skipped": "budget"},
        },
        "seeds": {
            "sac/seeds1": {"env_steps_per_s": 30_000.0},
            "sac/seeds16": {"env_steps_per_s": 180_000.0},
            "mnse/seeds1": {"env_steps_per_s": 25_000.0},
            "mnse/seeds16": {"env_steps_per_s": 100_000.0},
        },
        "compile": {"sac/ant": {"startup_s": 31.5}, "mnse/ant": {"startup_s": 12.0}},
        "update": {
            "sac/seeds1": {"ms_per_update": 0.12},
            "sac/sampled128": {"ms_per_update": 0.14},
            "mnse/sampled128": {"ms_per_update": 0.3},  # no isolated 1-seed MNSE case
        },
    }
    s = cli.summarize(sections)
    assert s["sampled_minus_isolated_ms"] == {"sac/sampled128": pytest.approx(0.02), "mnse/sampled128": None}
    assert s["ours_over_brax"]["sac/128/0.25"] == pytest.approx(3.0)
    assert s["ours_over_brax"]["mnse/128/0.25"] == pytest.approx(2.5)
    assert s["ours_over_brax"]["sac/1024/1"] is None  # Brax skipped there
    assert s["mnse_time_over_sac"]["128/0.25"] == pytest.approx(1.2)
    assert s["mnse_time_over_sac"]["1024/1"] == pytest.approx(4000 / 3600)
    assert s["seeds_speedup"]["sac/seeds16"] == pytest.approx(6.0)
    assert s["seeds_speedup"]["mnse/seeds16"] == pytest.approx(4.0)
    t = s["targets"]
    assert t["sac_over_brax>=2.5 (min over settings)"] == {"value": pytest.approx(3.0), "met": True}
    assert t["mnse_time_over_sac<=1.15 (max over settings)"]["met"] is False  # 1.2 at 128 envs
    assert t["seeds16_speedup>=5 (min over algos)"] == {"value": pytest.approx(4.0), "met": False}
    assert t["sac_startup_to_first_eval_s<30"] == {"value": 31.5, "met": False}
    empty = cli.summarize({})
    assert all(v == {"value": None, "met": None} for v in empty["targets"].values())


def test_the_update_case_times_an_agents_cycle_in_whole_rounds():
    """With `mnse.model_every=2` the update case runs MNSE's cycle as the trainer does, so `update_k` must be a
    multiple of it: 3 updates are refused with a line naming both numbers before anything compiles."""
    args = settings.parse(["--quick", "--set", "mnse.model_every=2"])
    args.train_env = "pointmass"
    args.update_k = 3
    with pytest.raises(SystemExit, match=r"update_k=3 is not a multiple of the agent's cycle of 2"):
        cases.update_case(args, "mnse", seeds=1)


def test_set_overrides_parse_literals_and_reach_the_config():
    args = settings.parse(["--quick", "--set", "update_unroll=4", "--set", "activation=tanh"])
    assert settings.overrides(args) == {"update_unroll": 4, "activation": "tanh"}
    assert settings.overrides(settings.parse(["--quick"])) == {}
    more = settings.overrides(settings.parse(["--set", "normalize_obs=False", "--set", "gamma=0.9"]))
    assert more == {"normalize_obs": False, "gamma": 0.9}
    config = settings.base_config(args, "pointmass")
    assert config.update_unroll == 4 and config.activation == "tanh"
    with pytest.raises(ValueError, match="foo"):
        settings.overrides(settings.parse(["--set", "update_unroll=2", "--set", "foo"]))
    for bad in ("not_a_key=1", "=4"):  # unknown and empty keys fail before any case runs
        with pytest.raises(ValueError, match="TrainConfig field"):
            settings.overrides(settings.parse(["--set", bad]))


def test_timed_runs_warmup_then_repeats_and_threads_the_carry():
    calls = []
    carry, times = cases.timed(lambda c: calls.append(c) or c + 1, 0, repeats=3, warmup=2)
    assert calls == [0, 1, 2, 3, 4] and carry == 5
    assert len(times) == 3 and all(t >= 0 for t in times)


def test_parse_quick_defaults_flags_win_and_bad_sections_raise():
    quick = settings.parse(["--quick"])
    assert quick.train_env == "pointmass" and quick.hidden == settings.QUICK["hidden"]
    full = settings.parse(["--repeats", "7", "--ratios", "1.0"])
    assert full.repeats == 7 and full.ratios == "1.0" and full.train_env == "ant"
    assert full.buffer_size == 1_000_000 and full.batch_size == 256 and full.budget_s == 480.0
    with pytest.raises(ValueError, match="--sections"):
        settings.parse(["--sections", "physics,warp"])
    with pytest.raises(ValueError, match="'unroll8' is not allowed"):  # before any case runs
        settings.parse(["--update-variants", "unroll4,unroll8"])
    assert settings.parse(["--update-variants="]).update_variants == ""  # none


def test_run_cases_records_errors_and_skips_what_no_longer_fits(tmp_path):
    args = settings.parse(["--quick", "--budget-s", "0.3"])
    bench = cli.Bench(args, tmp_path / "b.json", {"meta": {}, "sections": {}})

    def slow():
        time.sleep(0.2)
        return {"env_steps_per_s": 1.0}

    def broken():
        raise RuntimeError("no such env")

    cases = [("b", broken), ("a", slow), ("c", slow), ("d", slow)]
    cli.run_cases(bench, "physics", cases)
    got = json.loads((tmp_path / "b.json").read_text())["sections"]["physics"]
    assert got["a"]["env_steps_per_s"] == 1.0 and got["a"]["case_wall_s"] >= 0.2
    assert "RuntimeError: no such env" in got["b"]["error"]
    # After "a" (0.2 s) the estimate is 0.2 s: "c" would end past 0.3 s, so it and "d" are skipped.
    assert "budget" in got["c"]["skipped"] and "budget" in got["d"]["skipped"]


@pytest.mark.slow
def test_quick_benchmark_writes_every_section(tmp_path, capsys):
    """The CPU variant end to end: pointmass, SAC, no Brax, no MJX; keys only, never timings."""
    out = tmp_path / "bench"
    argv = ["--quick", "--skip-brax", "--algos", "sac", "--seeds", "1"]
    results = cli.main([*argv, "--update-seeds", "2", "--out", str(out)])
    written = json.loads((out / settings.JSON_NAME).read_text())
    assert written["sections"].keys() == set(settings.SECTIONS)
    assert written["summary"] == json.loads(json.dumps(results["summary"]))
    meta, prov = written["meta"], written["provenance"]
    assert {"command", "date", "device", "versions", "commit", "dirty", "xla_flags"} == prov.keys()
    assert prov["command"].startswith("python -m benchmarks.throughput --quick") and prov["versions"]["jax"]
    assert {"device_count", "args", "section_s", "elapsed_s"} <= meta.keys()
    assert meta["section_s"].keys() == set(settings.SECTIONS)
    s = written["sections"]
    assert s["physics"]["pointmass/16"]["env_steps_per_s"] > 0
    update = s["update"]["sac/seeds2"]
    assert update["seeds"] == 2 and update["ms_per_update"] > 0
    assert update["updates_per_call"] == settings.QUICK["update_k"]
    # The quick update variants of the first algo, at each update seed count (`--update-seeds 2` here).
    for name in ("unroll4", "cmdbuf_none"):
        case = s["update"][f"sac/seeds2/{name}"]
        assert case["variant"] == name and case["ms_per_update"] > 0 and case["seeds"] == 2, case
    # The in-program update without physics, beside the isolated one (`train_num_envs` 8 in --quick).
    sampled = s["update"]["sac/sampled8"]
    assert sampled["ms_per_update"] > 0 and sampled["updates_per_call"] % sampled["updates_per_vector_step"] == 0
    assert written["summary"]["sampled_minus_isolated_ms"] == {"sac/sampled8": None}  # no 1-seed isolated case
    train = s["train"]["sac/8/0.25"]
    assert train["env_steps_per_s"] > 0 and train["updates_per_chunk"] == train["env_steps_per_chunk"] // 4
    assert s["train"].keys() == {"sac/8/0.25"}  # `--algos sac`, `--skip-brax`
    assert written["summary"]["ours_over_brax"]["sac/8/0.25"] is None
    assert s["seeds"]["sac/seeds1"]["reused_from"] == "train/sac/8/0.25"
    comp = s["compile"]["sac/pointmass"]
    assert comp["compile_s_by_program"].keys() == {"init", "prefill", "chunk", "evaluate"}
    assert comp["to_first_eval_s"] >= comp["startup_s"] > 0
    assert "device_memory" in comp  # None on CPU
    assert set(written["summary"]["targets"]) == set(cli.summarize({})["targets"])
    table = capsys.readouterr().out
    assert "env steps/s" in table and "sac/8/0.25" in table and "targets:" in table


@pytest.mark.slow
def test_quick_compile_section_follows_the_parallel_compile_path(tmp_path):
    """With parallel_compile on (the GPU default), the compile case compiles all four up front, as `run` does."""
    out = tmp_path / "bench"
    argv = ["--quick", "--skip-brax", "--algos", "sac", "--sections", "compile", "--set", "parallel_compile=True"]
    written = cli.main([*argv, "--out", str(out)])
    comp = written["sections"]["compile"]["sac/pointmass"]
    assert comp["parallel_compile"] is True
    assert list(comp["compile_s_by_program"]) == ["all four, concurrently"]
    assert (
        comp["run_s_by_program"].keys() == comp["memory_by_program"].keys() == {"init", "prefill", "chunk", "evaluate"}
    )
    assert comp["to_first_eval_s"] >= comp["startup_s"] > comp["compile_s"] > 0
    timeline = comp["compile_timeline_s"]  # evaluate is lowered second, right after init
    assert sorted(timeline, key=lambda n: timeline[n]["lower_start"]) == ["init", "evaluate", "prefill", "chunk"]
    for t in timeline.values():
        assert 0 <= t["lower_start"] <= t["lower_end"] <= t["compiled"] <= comp["compile_s"]


def test_profile_summary_counts_per_unit_from_hand_events():
    lines = {"gpu / stream": [("gemm", 3000.0), ("fusion", 1000.0), ("gemm", 1000.0), ("fusion", 1000.0)], "x": []}
    got = profile_summary.summarize_lines(lines, units=2, top=1)
    assert got.keys() == {"gpu / stream"}  # empty lines are left out
    line = got["gpu / stream"]
    assert line["events_per_unit"] == 2.0 and line["busy_ms_per_unit"] == pytest.approx(3e-3)
    assert line["distinct_names"] == 2
    assert line["top"] == [{"name": "gemm", "count_per_unit": 1.0, "ms_per_unit": pytest.approx(2e-3)}]
    with pytest.raises(ValueError, match="units=0"):
        profile_summary.profiled(lambda c: c, 0, units=0)


@pytest.mark.slow
def test_quick_update_section_with_profile_traces_each_case(tmp_path):
    """`--profile` traces one more call per case; on the CPU the XLA threads of the host plane are summarized."""
    argv = ["--quick", "--skip-brax", "--algos", "sac", "--sections", "update", "--update-variants", "", "--profile"]
    written = cli.main([*argv, "--out", str(tmp_path)])
    for name in ("sac/seeds1", "sac/sampled8"):
        profile = written["sections"]["update"][name]["profile"]
        assert profile["units_per_call"] == written["sections"]["update"][name]["updates_per_call"]
        assert profile["lines"], profile  # at least one line with events
        assert all(line["events_per_unit"] > 0 and line["top"] for line in profile["lines"].values())


def test_variant_returns_the_table_entry_and_each_is_a_valid_config():
    assert "base" in VARIANTS and variant("base").config == {} and variant("base").compiler_options == {}
    assert variant("unroll4").config == {"update_unroll": 4}
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    for name, entry in VARIANTS.items():
        assert variant(name) is entry
        assert set(entry.config) <= fields, name
        assert all(isinstance(k, str) and k.startswith("xla_") for k in entry.compiler_options), name
        config = TrainConfig.from_preset("smoke", env="pointmass", **entry.config)  # validates
        for key, value in entry.config.items():
            assert getattr(config, key) == value, (name, key)


@pytest.mark.parametrize("bad", ["unroll8", "", "BASE"])
def test_unknown_variant_raises_naming_the_allowed_ones(bad):
    with pytest.raises(ValueError, match="not allowed") as err:
        variant(bad)
    message = str(err.value)
    assert repr(bad) in message
    allowed = message.split("allowed:")[-1]
    assert all(name in allowed for name in VARIANTS), message
