"""The algorithms, one folder each (`agents/<algo>/`: agent, losses, configuration section), and their registry.

`registry.ALGORITHMS` is the one list of them; `registry.get(name)` one entry. `bonus` holds what NovelD and MinRed
share. Importing this package (or the registry) loads no jax: an agent module is imported when a trainer builds it.
"""

from mnse_jax.agents.registry import ALGO_NAMES, ALGORITHMS, SECTIONS, Algorithm, get

__all__ = ["ALGORITHMS", "ALGO_NAMES", "SECTIONS", "Algorithm", "get"]
