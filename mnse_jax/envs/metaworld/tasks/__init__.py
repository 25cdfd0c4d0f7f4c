"""The Meta-World tasks of the paper's table 2, one module each."""

from mnse_jax.envs.metaworld.tasks.assembly import ASSEMBLY
from mnse_jax.envs.metaworld.tasks.door_open import DOOR_OPEN
from mnse_jax.envs.metaworld.tasks.hammer import HAMMER
from mnse_jax.envs.metaworld.tasks.pick_place import PICK_PLACE

__all__ = ["ASSEMBLY", "DOOR_OPEN", "HAMMER", "PICK_PLACE"]
