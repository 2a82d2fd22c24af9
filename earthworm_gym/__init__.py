"""earthworm_gym: simulate, train and evaluate a planar metameric earthworm-like robot.

The physics is the dynamic model of Zhou, Fang, Bi and Xu, "Dynamic models for Planar
Peristaltic Locomotion of a Metameric Earthworm-like Robot", made well-posed as
docs/model.md describes. Importing the package registers the Gymnasium ids
``earthworm_gym/Straight-v0``, ``Turn-v1``, ``Turn-v0``, ``Waypoint-v0`` and
``StraightTerrain-v0`` (:mod:`earthworm_gym.envs.registration`) and selects a fork-safe
Numba threading layer (:mod:`earthworm_gym.physics.threads`). Floors other than the
uniform one are friction fields (:mod:`earthworm_gym.terrain`).
"""

from . import gaits, metrics, terrain
from .envs import registration as _registration  # noqa: F401  (registers the Gymnasium ids)
from .params import RobotParams
from .physics import CompileNotice
from .physics import threads as _threads  # noqa: F401  (the fork-safe layer, before any launch)
from .simulate import Trajectory, simulate

__version__ = "0.1.0"

__all__ = ["CompileNotice", "RobotParams", "Trajectory", "gaits", "metrics", "simulate", "terrain",
           "__version__"]
