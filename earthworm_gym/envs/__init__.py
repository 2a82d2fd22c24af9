"""Gymnasium environments of the planar earthworm-like robot.

* :class:`StraightEnv`, :class:`TurnEnv`, :class:`WaypointEnv` -- one robot (``gym.Env``),
  registered as ``earthworm_gym/Straight-v0``, ``Turn-v0``, ``Waypoint-v0``;
* :class:`StraightVectorEnv`, :class:`TurnVectorEnv`, :class:`WaypointVectorEnv` -- the
  native vector versions (``gym.make_vec(..., vectorization_mode="vector_entry_point")``),
  equal bit for bit to single environments seeded ``s, s + 1, ...``;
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
from .turn import TurnEnv, TurnTask
from .vector import EarthwormVectorEnv, StraightVectorEnv, TurnVectorEnv, WaypointVectorEnv
from .waypoint import WaypointEnv, WaypointTask

__all__ = [
    "ENV_IDS",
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
    "TurnVectorEnv",
    "WaypointEnv",
    "WaypointTask",
    "WaypointVectorEnv",
    "register_envs",
]
