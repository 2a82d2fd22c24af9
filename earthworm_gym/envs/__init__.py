"""Gymnasium environments of the planar earthworm-like robot.

* :class:`StraightEnv`, :class:`TurnEnv`, :class:`TurnV1Env`, :class:`WaypointEnv` -- one
  robot (``gym.Env``), registered as ``earthworm_gym/Straight-v0``, ``Turn-v0``,
  ``Turn-v1`` (the body heading is scored instead of the head plate's), ``Waypoint-v0``
  (and ``StraightTerrain-v0``, Straight on random terrain);
* :class:`StraightVectorEnv`, :class:`TurnVectorEnv`, :class:`TurnV1VectorEnv`,
  :class:`WaypointVectorEnv` -- the native vector versions
  (``gym.make_vec(..., vectorization_mode="vector_entry_point")``), equal bit for bit to
  single environments seeded ``s, s + 1, ...``, built by the registry;
* :mod:`.registration` -- the task registry: one :class:`EnvEntry` per id
  (:data:`REGISTRY`, :func:`register_task`; docs/environments.md shows how to add a task);
* :mod:`.options` -- :class:`EnvOptions`, the constructor arguments common to all of them,
  validated once;
* :mod:`.core` -- the batched robot core (:class:`RobotBatch`) and the :class:`Task` base
  that both share; :mod:`.rendering` -- the pygame top-down view.

Every registered task's environment, vector environment and task class is exported here
under its own name (read from the registry). The stable-baselines3 adapter is
:mod:`earthworm_gym.integrations.sb3`.
"""

from .base import EarthwormEnv
from .core import RobotBatch, RobotState, Task
from .options import EnvOptions
from .registration import (
    BUILTIN_ENTRIES,
    ENV_IDS,
    REGISTRY,
    EnvEntry,
    Evaluation,
    register_envs,
    register_task,
)
from .vector import EarthwormVectorEnv


def _task_classes() -> dict[str, type]:
    """The single, vector and task classes of the package's entries, by name."""
    out: dict[str, type] = {}
    for entry in BUILTIN_ENTRIES:
        for cls in (entry.env, entry.vector_env, entry.task_class):
            out[cls.__name__] = cls
    return out


_TASK_CLASSES = _task_classes()
globals().update(_TASK_CLASSES)

__all__ = [
    "ENV_IDS",
    "REGISTRY",
    "EarthwormEnv",
    "EarthwormVectorEnv",
    "EnvEntry",
    "EnvOptions",
    "Evaluation",
    "RobotBatch",
    "RobotState",
    "Task",
    "register_envs",
    "register_task",
]
__all__ += sorted(_TASK_CLASSES)
