"""Gymnasium environments of the planar earthworm-like robot.

* :class:`StraightEnv`, :class:`TurnEnv`, :class:`TurnV1Env`, :class:`WaypointEnv` -- one
  robot (``gym.Env``), registered as ``earthworm_gym/Straight-v0``, ``Turn-v0``,
  ``Turn-v1`` (the body heading is scored instead of the head plate's), ``Waypoint-v0``;
* :class:`StraightVectorEnv`, :class:`TurnVectorEnv`, :class:`TurnV1VectorEnv`,
  :class:`WaypointVectorEnv` -- the native vector versions
  (``gym.make_vec(..., vectorization_mode="vector_entry_point")``), equal bit for bit to
  single environments seeded ``s, s + 1, ...``;
* :mod:`.options` -- :class:`EnvOptions`, the constructor arguments common to all of them,
  validated once;
* :mod:`.core` -- the batched robot core (:class:`RobotBatch`) and the :class:`Task` base
  that both share; :mod:`.rendering` -- the pygame top-down view.

The stable-baselines3 adapter is :mod:`earthworm_gym.integrations.sb3`.
"""

from .base import EarthwormEnv
from .core import RobotBatch, Task
from .options import EnvOptions
from .registration import ENV_IDS, register_envs
from .straight import StraightEnv, StraightTask
from .turn import BodyTurnTask, TurnEnv, TurnTask, TurnV1Env
from .vector import (
    EarthwormVectorEnv,
    StraightVectorEnv,
    TurnV1VectorEnv,
    TurnVectorEnv,
    WaypointVectorEnv,
)
from .waypoint import WaypointEnv, WaypointTask

__all__ = [
    "ENV_IDS",
    "BodyTurnTask",
    "EarthwormEnv",
    "EarthwormVectorEnv",
    "EnvOptions",
    "RobotBatch",
    "StraightEnv",
    "StraightTask",
    "StraightVectorEnv",
    "Task",
    "TurnEnv",
    "TurnTask",
    "TurnV1Env",
    "TurnV1VectorEnv",
    "TurnVectorEnv",
    "WaypointEnv",
    "WaypointTask",
    "WaypointVectorEnv",
    "register_envs",
]
