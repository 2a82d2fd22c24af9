"""Straight: crawl as fast as possible along the initial heading."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..params import RobotParams
from .base import COMMON_DOC, EarthwormEnv
from .core import RobotBatch, Task, const, non_negative, vecdot

__all__ = ["MAX_EPISODE_STEPS", "StraightEnv", "StraightTask"]

#: Registered time limit: 300 steps = 30 s at dt = 0.1 s (10 periods of the 3 s preset gaits).
MAX_EPISODE_STEPS = 300


class StraightTask(Task):
    """Goal: the head heading at reset (the goal direction ``psi``) and the start line.

    Per robot: ``origin`` (2,) the centre of mass at reset (m), ``direction`` the goal
    direction ``psi`` (rad), and ``axes`` its unit vectors forward ``u = (cos psi, sin psi)``
    and left ``v = (-sin psi, cos psi)``. The *goal axis* is the line through ``origin`` along
    ``u``; the *start line* (drawn when rendering) crosses it at ``origin``.
    """

    obs_columns = (
        ("goal_heading_error_sin", -1.0, 1.0),
        ("goal_heading_error_cos", -1.0, 1.0),
        ("lateral_offset", -math.inf, math.inf),
    )
    reward_terms = ("reward_progress", "reward_lateral")

    def __init__(self, num_robots: int, params: RobotParams, dt: float, *,
                 forward_reward_weight: float = 1.0, lateral_cost_weight: float = 0.1) -> None:
        super().__init__(num_robots, params, dt)
        self.forward_reward_weight = non_negative("forward_reward_weight", forward_reward_weight)
        self.lateral_cost_weight = non_negative("lateral_cost_weight", lateral_cost_weight)
        B = self.num_robots
        self.origin = np.zeros((B, 2))
        self.direction = np.zeros(B)
        #: (B, 2, 2): rows the forward unit vector u and the left unit vector v of the goal
        self.axes = np.zeros((B, 2, 2))
        self._distance = np.zeros(B)  # centre of mass past the start line, along u (m)
        self._offset = np.zeros(B)  # centre of mass left of the goal axis, along v (m)
        self._progress_factor = const(self.forward_reward_weight / (self.dt * self.body_length))
        self._lateral_factor = const(-self.lateral_cost_weight / self.body_length)
        self._inv_body_length = const(1.0 / self.body_length)

    def reset(self, robots: RobotBatch, idx: np.ndarray, options: Mapping[str, Any] | None) -> None:
        psi = robots.body[idx, 2]
        self.origin[idx] = robots.body[idx, 0:2]
        self.direction[idx] = psi
        c, s = np.cos(psi), np.sin(psi)
        self.axes[idx, 0, 0] = c
        self.axes[idx, 0, 1] = s
        self.axes[idx, 1, 0] = -s
        self.axes[idx, 1, 1] = c
        self._distance[idx] = 0.0
        self._offset[idx] = 0.0

    def step(self, robots: RobotBatch) -> tuple[dict[str, np.ndarray], np.ndarray]:
        rel = robots.com - self.origin
        proj = vecdot(self.axes, rel[:, None, :])  # (B, 2): along u, along v
        distance = proj[:, 0]
        # displacement of the centre of mass along u in the step = change of its distance
        progress = (distance - self._distance) * self._progress_factor
        self._distance = distance
        self._offset = proj[:, 1]
        terms = {
            "reward_progress": progress,
            "reward_lateral": np.abs(self._offset) * self._lateral_factor,
        }
        return terms, np.zeros(self.num_robots, dtype=bool)

    def observe(self, robots: RobotBatch, rows: slice | np.ndarray, head: np.ndarray,
                cols: Sequence[np.ndarray]) -> None:
        err = self.direction[rows] - head[:, 2]
        np.sin(err, out=cols[0])
        np.cos(err, out=cols[1])
        np.multiply(self._offset[rows], self._inv_body_length, out=cols[2])

    def state_info(self, robots: RobotBatch, rows: slice | np.ndarray) -> dict[str, np.ndarray]:
        return {
            "lateral_offset": self._offset[rows].copy(),
            "forward_distance": self._distance[rows].copy(),
            "goal_direction": self.direction[rows].copy(),
        }

    def render_goal(self, robots: RobotBatch, i: int) -> dict[str, Any]:
        return {"line": (self.origin[i].copy(), float(self.direction[i]))}


class StraightEnv(EarthwormEnv):
    __doc__ = r"""
    ## Description
    Straight-line crawling of the planar metameric earthworm-like robot
    (shared/MODEL.md): n segments (6 by default), each with a left and a right
    length actuator, join n + 1 plates that slide on the ground with anisotropic
    Coulomb friction. The robot starts at rest with a random heading; the goal is to
    move its centre of mass as fast as possible along that initial heading (the goal
    direction) and to stay on the goal axis, the line through the start position along
    the goal direction.
""" + COMMON_DOC + r"""
    ## Task Observation (indices 5n+3 .. 5n+5, i.e. 33 .. 35 with n = 6)

    | Index | Observation | Range | Unit |
    |---|---|---|---|
    | 5n+3 | sin of the heading error `e = psi - theta_1` (1) | [-1, 1] | - |
    | 5n+4 | cos of `e` | [-1, 1] | - |
    | 5n+5 | lateral offset of the centre of mass from the goal axis (2) | R | body lengths |

    (1) goal direction minus head heading; > 0: the goal is to the left.
    (2) > 0: left of the axis; divided by the body length.

    ## Rewards
    `reward = reward_progress + reward_lateral + reward_ctrl`:
    - `reward_progress = forward_reward_weight * ((c_t - c_{t-1}) . u) / dt / body_length`:
      speed of the centre of mass `c` along the goal direction `u`, body lengths/s;
    - `reward_lateral = -lateral_cost_weight * |lateral offset| / body_length` (after the step);
    - `reward_ctrl`: see above.

    Task `info` keys: `lateral_offset` (m, signed, > 0 left), `forward_distance` (m, centre of
    mass past the start line), `goal_direction` (rad).

    ## Episode End
    Never terminates. `gym.make("earthworm_gym/Straight-v0")` truncates after 300 steps
    (30 s at dt = 0.1 s).

    ## Task Arguments

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `forward_reward_weight` | float | `1.0` | weight of `reward_progress` |
    | `lateral_cost_weight` | float | `0.1` | weight of `reward_lateral` |

    Reset `options`: none.
    """
    task_class = StraightTask

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
