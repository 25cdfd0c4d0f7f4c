"""The upper bounds of the numeric keys: one table that validation, the errors and docs/failures.md read."""

from __future__ import annotations

from mnse_jax.config.checks import INT32_MAX
from mnse_jax.config.validate import MAX_STEPS

WIDTH_MAX = 16_384  # a layer of 16384 x 16384 float32 weights is 1 GiB, with Adam's moments 3 GiB

UPPER_BOUNDS: dict[str, tuple[int | float | str, str]] = {
    # key (top-level, dotted, or a derived property of TrainConfig): (the largest value, why); a string names the
    # property that is the bound. Integer keys not listed are bounded by int32, float keys by float32.
    "log_every": (MAX_STEPS, "a chunk's env steps are int32 counters"),
    "eval_every": (MAX_STEPS, "env steps are int32 counters"),
    "checkpoint_every": (MAX_STEPS, "env steps are int32 counters"),
    "learning_starts": (MAX_STEPS, "env steps are int32 counters"),
    "total_env_steps": (MAX_STEPS, "total_steps rounded up to whole chunks of log_every: int32 counters"),
    "updates_per_step": (4096.0, "gradient updates per env step"),
    "total_updates": (INT32_MAX, "the update counter is int32: num_envs x updates_per_step x vector steps"),
    "batch_size": (
        "buffer_capacity",
        "the replay capacity min(buffer_size, total steps): minibatches come from it",
    ),
    "hidden": (WIDTH_MAX, "a layer's width"),
    "mnse.inverse_hidden": (WIDTH_MAX, "a layer's width"),
    "minred.hidden": (WIDTH_MAX, "a layer's width"),
    "noveld.hidden": (WIDTH_MAX, "a layer's width"),
    "noveld.embed": (WIDTH_MAX, "a layer's width"),
    "mnse.mapping_bins": (4096, "pieces of the action map per action dimension"),
    "mnse.inverse_bins": (4096, "bins of the inverse dynamics per action dimension"),
    "eval_episodes": (4096, "evaluation episodes run in parallel, one world each"),
    "nse_states": (4096, "start states of the entropy estimate"),
    "nse_samples": (16_384, "policy samples per start state"),
    "nse_pairs": (INT32_MAX, "the entropy estimate's distance matrices hold nse_states x nse_samples^2 floats"),
    "stall_timeout_s": (INT32_MAX, "seconds on the watchdog's clock"),
    "connect_timeout_s": (INT32_MAX, "seconds jax.distributed waits, an int32 there"),
}
"""The upper bound of every numeric key that needs one below int32 / float32 (`validate` reads it); docs/failures.md
lists them."""
