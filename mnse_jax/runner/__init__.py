"""The host side of a training run: everything between the command line and the compiled programs of `training`.

`loop.run` is the host loop. Around it: the run directory and its lock (`rundir`, `lock`), resume checks (`resume`),
checkpoints (`checkpoint`, `damaged`) and the metrics log (`metrics`, `host_io`, `tensorboard`, `provenance`),
stops, signals and deadlines (`stops`, `interrupt`, `watchdog`, `hard_exit`), failures as one-line errors
(`failures`, `diverged`), the memory estimate (`memory`), devices and processes (`sharding`, `distributed`) and the
progress bar (`progress`). `training` never imports this package. Importing the package imports none of its
modules: `mnse_jax/__init__` installs the signal handlers of `interrupt` before jax loads.
"""
