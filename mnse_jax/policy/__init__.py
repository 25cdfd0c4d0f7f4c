"""A trained policy without its training state: `load_policy(RUN_DIR)` (or a `policy.msgpack` export), its rollouts,
frames, videos and HTML pages (what `python -m mnse_jax.play` uses)."""

from mnse_jax.policy.files import load_policy
from mnse_jax.policy.network import Policy

__all__ = ["Policy", "load_policy"]
