"""Wall-clock time to a walking ant: T3000 per configuration, ours against Brax's PPO and SAC.

    python -m benchmarks.time_to_return --out results/time_to_return --repeats 3     # all default configurations
    python -m benchmarks.time_to_return --plan --gpus 8                               # what fits one device call
    python -m benchmarks.time_to_return --out DIR --config sac_throughput --config "sac_throughput gamma=0.99"

T3000 is the seconds from process start to the first deterministic evaluation (>= 16 episodes) with mean return
>= `--threshold` on MJX ant (eap 1.0, actuator none). Each run is its own process (`worker.py`): it drives the
compiled programs of `training.programs` (ours) or Brax's `train` with a progress callback (the anchors), evaluates
at least every `--eval-steps` env steps or `--eval-seconds` of training, whichever comes first, and streams each
evaluation to `<out>/runs/<config>-<seed>.jsonl` as it happens (a killed run keeps its curve). After
`--budget-s` of wall clock a run stops. `cli.py` runs the repeats one after another (or one per GPU with
`--gpus N`) and writes `summary.json` (provenance, per run and per configuration: median and range) and
`return_vs_wallclock.png`. Configurations: `configs.py` (a name, then `key=value` overrides).
"""
