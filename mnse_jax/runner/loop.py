"""The host loop: a run directory, vmapped seeds, chunked training, metrics, evaluation, checkpoints, resume.

The device runs whole chunks; between chunks the host writes a `metrics.jsonl` line, evaluates when due and saves
an orbax checkpoint when due, at the end, and on Ctrl-C. Resuming restores the whole state (parameters, optimizer
states, buffer, environment states, keys, counters), so a resumed run reproduces the uninterrupted one bit for bit
on the same device with the same executables (on the CPU always; on a GPU, XLA's autotuner may choose other
kernels when a new process compiles again, concurrently even more so: see `compile_ahead`).
"""

from __future__ import annotations

import contextlib
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import jax

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.config.files import CONFIG_FILE, load_saved_config, run_record, save_config
from mnse_jax.host import cpu_threads
from mnse_jax.policy.files import write_export
from mnse_jax.policy.network import EXPORT_FILE
from mnse_jax.runner import distributed, diverged, rundir, watchdog
from mnse_jax.runner.checkpoint import Checkpointer, CheckpointMismatch
from mnse_jax.runner.failures import quiet_writes, run_errors, start_errors
from mnse_jax.runner.hard_exit import whole_writes
from mnse_jax.runner.host_io import METRICS_FILE, NoWriter, host_values, plot_curve
from mnse_jax.runner.interrupt import GracefulInterrupt
from mnse_jax.runner.memory import check_fits
from mnse_jax.runner.metrics import drop_records_after
from mnse_jax.runner.progress import Progress
from mnse_jax.runner.resume import check_same_run, resumed_config
from mnse_jax.runner.sharding import Layout
from mnse_jax.runner.stops import EXIT_STALLED, RunStatus
from mnse_jax.runner.tensorboard import metrics_writer
from mnse_jax.training.base import LoopState, Trainer
from mnse_jax.training.programs import compile_ahead, parallel_compile_on
from mnse_jax.training.trainers import make_trainer


@dataclass(frozen=True)
class RunResult:
    run_dir: Path
    state: LoopState  # the trainer's state, leading seed axis on every leaf (the real runs: docs/sharding.md)
    chunks_done: int
    interrupted: bool
    stop_signal: int | None = None  # the signal that interrupted the run (SIGINT, SIGTERM), if it was


def plot_map_of_run(run_dir: Path) -> None:
    """`map.png` of an MNSE run (f_theta per action dimension: `analysis.map_plot`), or a note where it fails."""
    try:
        from mnse_jax.analysis.map_plot import MAP_FILE
        from mnse_jax.analysis.map_plot import plot_map_of_run as plot
    except ImportError as err:  # matplotlib missing
        print(f"note: no map.png ({err})")
        return
    try:
        plot(run_dir)
    except Exception as err:  # a picture must not fail a finished run
        print(f"note: no {MAP_FILE} ({type(err).__name__}: {err})")


def default_run_dir(config: TrainConfig) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{config.env}-{config.algo}-eap{config.eap:g}-{stamp}"


def enable_compile_cache(path: str | None) -> bool:
    """Point JAX's persistent compilation cache at `path` (`~` expanded, created); True if this call enabled it.

    Does nothing and returns False for `path=None`, when `jax_compilation_cache_dir` is already set (by
    `jax.config.update`, by the `JAX_COMPILATION_CACHE_DIR` environment variable, or by an earlier call: an explicit
    setting wins) or when JAX's cache is switched off (`JAX_ENABLE_COMPILATION_CACHE=false`). A cached executable is
    the one XLA compiled for the same program, options and device, so results do not change. JAX writes only
    programs that took at least `jax_persistent_cache_min_compile_time_secs` (default 1 s) to compile, and never
    evicts entries unless `JAX_COMPILATION_CACHE_MAX_SIZE` (bytes) is set.

    Limitation: JAX opens the cache once per process, at the first compilation that finds a directory set, and
    keeps that directory until `jax.experimental.compilation_cache.compilation_cache.reset_cache()`; setting another
    one later in the same process is ignored. Call this before compiling what should be cached (`run` calls it
    first thing); in a notebook, the first `run` picks the directory for the kernel's lifetime.

    Raises ConfigError (one line naming `compile_cache=...`) if the directory cannot be created.
    """
    if path is None or jax.config.jax_compilation_cache_dir or not jax.config.jax_enable_compilation_cache:
        return False
    directory = Path(path).expanduser().absolute()
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(
            f"compile_cache={path!r} cannot be created as a directory ({err.strerror or err}); "
            "allowed: a writable directory path or null"
        ) from err
    jax.config.update("jax_compilation_cache_dir", str(directory))
    return True


def run(
    config: TrainConfig,
    *,
    run_dir: str | Path | None = None,
    max_chunks: int | None = None,
    trainer: Trainer | None = None,
    exit_on_signal: bool = False,
) -> RunResult:
    """Train `config` (or continue `config.resume`) and return the final state.

    `max_chunks` stops after that many chunks of this call (the run stays resumable), for tests and time budgets.
    `config.compile_cache` is enabled before anything compiles (see `enable_compile_cache`). A first SIGINT/SIGTERM
    during the chunks stops after the chunk's checkpoint, a second ends the process at once (`runner.interrupt`);
    one before the first chunk raises `interrupt.Interrupted` (a KeyboardInterrupt), or with `exit_on_signal` (the
    command line) ends the process at once with one line. `config.stall_timeout_s` bounds every chunk and evaluation.
    """
    from mnse_jax.envs import registry

    cpu_threads.warn_if_unlimited(physics=registry.get(config.env).physics)
    status = RunStatus()
    stop = GracefulInterrupt(
        startup=status.startup_line, abort=status.abort_line, graceful=False, exit_at_once=exit_on_signal
    )
    with stop:
        return _run(config, run_dir, max_chunks, trainer, stop, status)


def _run(
    config: TrainConfig,
    run_dir: str | Path | None,
    max_chunks: int | None,
    trainer: Trainer | None,
    stop: GracefulInterrupt,
    status: RunStatus,
) -> RunResult:
    if distributed.initialize(config) and not (config.run_dir or config.resume or run_dir):
        raise ConfigError("distributed runs need run_dir=DIR (one directory that every host sees)")
    enable_compile_cache(config.compile_cache)  # also on resume: the command line's value, as resumed_config keeps
    resume_dir = Path(config.resume) if config.resume else None
    if resume_dir is not None:  # every check that reads the directory comes before anything writes it
        config = resumed_config(load_saved_config(resume_dir), config, resume_dir)
        check_same_run(config, resume_dir)
        rundir.check_metrics(resume_dir)
        run_dir = resume_dir
    run_dir = Path(run_dir or config.run_dir or default_run_dir(config))
    if resume_dir is None:
        rundir.refuse_existing(run_dir)  # before anything is created
    progress = Progress(config, enabled=config.progress and distributed.is_primary())
    if trainer is None:
        runs = f"{config.num_runs} run{'s' if config.num_runs > 1 else ''}"
        with progress.phase(f"building envs: {config.env}, {config.num_envs} envs x {runs}"), warnings.catch_warnings():
            warnings.filterwarnings("ignore", "Brax System, piplines", UserWarning)  # brax's notice, every run
            trainer = make_trainer(config)
    check_fits(config, trainer)  # before anything compiles
    status.run_dir = run_dir
    with rundir.claim(run_dir, primary=distributed.is_primary()):  # a failed start removes what it created
        if resume_dir is None:
            rundir.refuse_existing(run_dir)  # again under the lock: a run that started meanwhile
        with start_errors(run_dir):
            ckpt = Checkpointer(run_dir / "checkpoints")
        try:
            return _run_locked(config, run_dir, resume_dir, max_chunks, trainer, ckpt, stop, status, progress)
        finally:  # a failed save must not hide the error that ended the run, nor its threads echo it
            with quiet_writes(), contextlib.suppress(Exception):
                ckpt.close()


def _run_locked(
    config: TrainConfig,
    run_dir: Path,
    resume_dir: Path | None,
    max_chunks: int | None,
    trainer: Trainer,
    ckpt: Checkpointer,
    stop: GracefulInterrupt,
    status: RunStatus,
    progress: Progress,
) -> RunResult:
    restoring = resume_dir is not None and ckpt.latest_step() is not None
    status.checkpoint = ckpt.latest_step()
    dog = watchdog.shared()

    def guarded(what: str) -> contextlib.AbstractContextManager[None]:
        seconds = config.stall_timeout_s
        return dog.deadline(seconds, lambda: status.stall_line(what, seconds or 0.0), EXIT_STALLED)

    layout = Layout.of(config)
    if restoring:
        layout.check_resume(ckpt.newest_metadata().get("layout"), resume_dir)
    distributed.barrier("mnse_jax.run: checked")  # every process has read the run directory before process 0 writes
    fns = layout.compile(trainer)
    skip = ("init", "prefill") if restoring else ()  # a resumed run never calls them
    names = [n for n in ("init", "prefill", "chunk", "evaluate") if n not in skip]
    threads = 4 if parallel_compile_on(config) else 1  # every program compiled before the bar, concurrently or not
    with progress.compiling(names), guarded("compiling the run's programs"):
        fns = compile_ahead(fns, layout.keys(config), threads=threads, skip=skip, spec=layout.spec)
    runs = config.num_runs  # the leading axis of every leaf: seeds, times the values of a sweep
    start_chunk = 0
    primary = distributed.is_primary()
    if restoring:
        abstract = layout.abstract_state(trainer, config)
        try:
            start_chunk, state = ckpt.restore_newest(abstract, report=lambda line: print(line, file=sys.stderr))
        except CheckpointMismatch as err:
            raise ConfigError(
                f"resume={str(resume_dir)!r}: its checkpoint does not fit its config.yaml ({err})"
            ) from err
        except ValueError as err:
            raise ConfigError(f"resume={str(resume_dir)!r}: {err}; allowed: a run directory with one") from err
        if start_chunk >= config.num_chunks:  # a finished run: nothing to train, so no file of it is rewritten
            return RunResult(run_dir=run_dir, state=layout.real_runs(state), chunks_done=start_chunk, interrupted=False)
        if primary:
            drop_records_after(run_dir / METRICS_FILE, key="chunk", value=start_chunk)
    else:  # a new run, or a resumed one that never reached its first checkpoint
        if primary:
            drop_records_after(run_dir / METRICS_FILE, key="chunk", value=0)
        random = f" and {config.env_steps_after(0)} random env steps per run" if config.prefill_steps else ""
        with progress.phase(f"initial state{random}"), guarded("the start-up (initial state and prefill)"):
            state = jax.block_until_ready(fns.prefill(layout.commit(fns.init(layout.keys(config)))))
    with start_errors(run_dir), whole_writes():
        if primary:
            save_config(config.replace(resume=None), run_dir / CONFIG_FILE)  # only once the state is known to fit it
            layout.write(run_dir)
        writer = metrics_writer(run_dir / METRICS_FILE, config) if primary else NoWriter()
    progress.start(start_chunk)
    saved_layout = {"layout": layout.record(), "config": run_record(config)}  # what a resume compares
    labels = config.run_labels  # run_seed, run_eap, ...: the same in every row
    interrupted = False
    chunks_done = saved_chunk = start_chunk
    stop.graceful = True  # from here on a first signal only asks to stop after the chunk and its checkpoint
    try:
        with writer, run_errors(run_dir, ckpt.directory, ckpt.latest_step):
            start_time = last_time = time.perf_counter()
            for chunk in range(start_chunk, config.num_chunks):
                if max_chunks is not None and chunk - start_chunk >= max_chunks:
                    break
                chunk_start = time.perf_counter()
                with guarded(f"chunk {chunk + 1}"):
                    state, metrics = fns.chunk(state)
                    record = {"chunk": chunk + 1, **host_values(layout.host_metrics(metrics), runs)}
                now = time.perf_counter()
                eval_s = None
                record["env_steps"] = config.env_steps_after(chunk + 1)
                record["env_steps_per_s"] = config.chunk_env_steps * runs / (now - last_time)
                record["time_s"] = now - start_time
                last = chunk + 1 == config.num_chunks
                if (chunk + 1) % config.chunks_per_eval == 0 or last:
                    with guarded(f"the evaluation after chunk {chunk + 1}"):
                        record.update(host_values(layout.host_metrics(fns.evaluate(state)), runs))
                    eval_s = time.perf_counter() - now
                bad = diverged.mark(record, runs)
                with whole_writes():
                    writer.write({"chunk": chunk + 1, **labels, **record})
                diverged.stop_if_diverged(bad, record, run_dir, ckpt.latest_step(), config.run_labels)
                chunks_done = status.chunks_done = chunk + 1
                progress.chunk_done(record, now - chunk_start, eval_s)
                interrupted = distributed.any_process(stop.requested)  # every process stops at the same chunk
                if (chunk + 1) % config.chunks_per_checkpoint == 0 or last or interrupted:
                    meta = {"chunk": chunk + 1, "env_steps": record["env_steps"], **saved_layout}
                    status.saving = chunk + 1
                    ckpt.save(chunk + 1, state, metadata=meta)
                    saved_chunk = status.checkpoint = chunk + 1
                    status.saving = None
                if interrupted:
                    break
                last_time = time.perf_counter()
            if chunks_done > saved_chunk:  # stopped early by max_chunks: keep the run resumable
                ckpt.save(chunks_done, state, metadata={"chunk": chunks_done, **saved_layout})
                status.checkpoint = chunks_done
            if primary and layout.processes == 1:  # the policy alone, loadable without the training state
                write_export(run_dir, trainer, layout.real_runs(state))
    finally:
        stop.graceful, stop.startup = False, status.closing_line  # nothing left to finish: a signal exits at once
        progress.close()
    if primary:
        plot_curve(run_dir)
        if config.algo == "mnse" and (run_dir / EXPORT_FILE).is_file():
            plot_map_of_run(run_dir)
    return RunResult(
        run_dir=run_dir,
        state=layout.real_runs(state),
        chunks_done=chunks_done,
        interrupted=interrupted,
        stop_signal=stop.signal if interrupted else None,
    )
