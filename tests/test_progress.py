"""What a run prints: the start-up phase lines, the schedule line, and the bar's ETA, speed and returns
(`mnse_jax.runner.progress`), checked against the loop's own schedule and hand-computed values."""

from __future__ import annotations

import io

import jax
import pytest

from mnse_jax.config import TrainConfig
from mnse_jax.runner.progress import Progress, clock, mean_return


def smoke(**overrides: object) -> TrainConfig:
    return TrainConfig.from_preset("smoke", env="pointmass", **overrides)


def loop_evaluations(config: TrainConfig, after: int) -> int:
    """Evaluations the host loop runs in chunks after+1 .. num_chunks (its condition, written out again)."""
    n = config.num_chunks
    return sum(1 for chunk in range(after, n) if (chunk + 1) % config.chunks_per_eval == 0 or chunk + 1 == n)


@pytest.mark.parametrize("eval_every", [2_000, 4_000, 6_000, 50_000])
def test_evaluations_due_follow_the_loop_schedule(eval_every: int) -> None:
    config = smoke(eval_every=eval_every)
    progress = Progress(config, enabled=True, out=io.StringIO(), bar_out=io.StringIO())
    progress.start(0)
    for done in range(config.num_chunks + 1):
        assert progress.evals_due() == loop_evaluations(config, done), (eval_every, done)
        if done < config.num_chunks:
            progress.chunk_done({}, 1.0, None)
    progress.close()


def test_eta_counts_chunks_and_evaluations_at_their_measured_times() -> None:
    """After chunk 1 of 6 (2 s) and an evaluation (5 s) every 2 chunks: 5 chunks * 2 s + 3 evaluations * 5 s."""
    config = smoke()  # 6 chunks of 2000 env steps, an evaluation every 2 chunks
    assert (config.num_chunks, config.chunks_per_eval, config.chunk_env_steps) == (6, 2, 2000)
    bar = io.StringIO()
    progress = Progress(config, enabled=True, out=io.StringIO(), bar_out=bar)
    progress.start(0)
    assert progress.status() == "eta ?, ? steps/s, train_ret -, eval_ret -"
    progress.chunk_done({"train/episode_return": [1.0, 2.0]}, 2.0, None)  # chunk 1: no evaluation yet
    assert progress.status() == "eta 0:10, 1000 steps/s, train_ret 1.5, eval_ret -"  # no evaluation measured yet
    progress.chunk_done({"train/episode_return": 3.0, "eval/episode_return": [None, 4.0]}, 4.0, 5.0)  # chunk 2
    # 4 chunks left at the mean 3 s, evaluations after chunks 4 and 6 at 5 s: 12 + 10 s; speed 2000 / 3 s
    assert progress.status() == "eta 0:22, 667 steps/s, train_ret 3.0, eval_ret 4.0"
    progress.close()
    assert "5008/13008 env steps" in bar.getvalue()  # the prefill, then whole chunks up to total_env_steps
    assert "step/s" not in bar.getvalue().replace("steps/s", "")  # one speed


def test_the_schedule_line_says_the_rounding_once() -> None:
    config = smoke()
    line = Progress(config, enabled=True).schedule_line(0)
    assert line.startswith(f"training: {config.total_env_steps} env steps (total_steps=12000 rounded up")
    assert "1008 random, then 6 chunks of 2000" in line
    exact = smoke(total_steps=config.total_env_steps)
    assert "rounded" not in Progress(exact, enabled=True).schedule_line(0)
    assert "per run (2 runs in parallel)" in Progress(smoke(seeds=2), enabled=True).schedule_line(0)


def test_phase_lines_end_with_seconds_and_name_the_compile_cache() -> None:
    out = io.StringIO()
    progress = Progress(smoke(), enabled=True, out=out)
    with progress.phase("building envs"):
        pass
    with progress.compiling(["chunk", "evaluate"]):
        pass
    with progress.compiling(["chunk", "evaluate"]):
        jax.monitoring.record_event("/jax/compilation_cache/cache_hits")
        jax.monitoring.record_event("/jax/compilation_cache/cache_hits")
    with progress.compiling(["chunk", "evaluate"]):
        jax.monitoring.record_event("/jax/compilation_cache/cache_hits")
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("building envs ... ") and lines[0].endswith(" s")
    assert lines[1].startswith("compiling 2 programs (chunk, evaluate) ... ") and lines[1].endswith(" s")
    assert lines[2].endswith(" s, loaded from the compile cache")
    assert lines[3].endswith(" s, 1 from the compile cache")
    with pytest.raises(ZeroDivisionError), progress.phase("failing"):
        1 / 0  # noqa: B018
    assert out.getvalue().endswith("failing ...\n")  # the line is finished, the error follows on its own line


def test_disabled_progress_prints_nothing(capsys: pytest.CaptureFixture) -> None:
    progress = Progress(smoke(), enabled=False)
    with progress.phase("building envs"), progress.compiling(["chunk"]):
        pass
    progress.start(0)
    progress.chunk_done({}, 1.0, None)
    progress.say("x")
    progress.close()
    assert capsys.readouterr() == ("", "")


def test_clock_and_mean_return() -> None:
    assert [clock(s) for s in (0, 59.4, 61, 3599, 3600, 3661)] == [
        "0:00",
        "0:59",
        "1:01",
        "59:59",
        "1:00:00",
        "1:01:01",
    ]
    assert mean_return({"r": [1.0, None, 2.0]}, "r") == "1.5"
    assert mean_return({"r": None}, "r") == mean_return({}, "r") == mean_return({"r": [None]}, "r") == "-"
