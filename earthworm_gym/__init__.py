"""earthworm_gym: simulate, train and evaluate a planar metameric earthworm-like robot.

The physics is the dynamic model of Zhou, Fang, Bi and Xu, "Dynamic models for Planar
Peristaltic Locomotion of a Metameric Earthworm-like Robot", made well-posed as in
shared/MODEL.md. See README.md.
"""

from . import gaits, metrics
from .envs import registration as _registration  # noqa: F401  (registers the Gymnasium ids)
from .params import RobotParams
from .simulate import Trajectory, simulate

__version__ = "0.1.0"

__all__ = ["RobotParams", "Trajectory", "gaits", "metrics", "simulate", "__version__"]
