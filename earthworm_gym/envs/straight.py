"""Straight: crawl as fast as possible along the initial heading."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numba import njit

from ..checks import non_negative
from ..params import RobotParams
from .base import COMMON_DOC, EarthwormEnv
from .core import RobotBatch, Task

__all__ = ["MAX_EPISODE_STEPS", "StraightEnv", "StraightTask"]

#: Registered time limit: 300 steps = 30 s at dt = 0.1 s (10 periods of the 3 s preset gaits).
MAX_EPISODE_STEPS = 300


@njit(cache=True, error_model="numpy", inline="always")
def _goal_and_info(i, head, direction, distance, offset, inv_body_length, goal, info) -> None:
    """Goal columns and info values of robot i (see ``StraightTask.obs_columns``)."""
    err = direction[i] - head[i, 2]
    goal[i, 0] = math.sin(err)
    goal[i, 1] = math.cos(err)
    goal[i, 2] = offset[i] * inv_body_length
    info[i, 0] = offset[i]
    info[i, 1] = distance[i]
    info[i, 2] = direction[i]


@njit(cache=True, error_model="numpy")
def straight_step(body, head, origin, axes, direction, distance, offset, weights, terms,
                  terminated, goal, info) -> None:
    """One step of B robots' Straight task (arrays as the attributes of ``StraightTask``).

    ``weights`` (3,): progress factor ``forward_reward_weight / (dt body_length)``
    (1/(m s)), lateral factor ``-lateral_cost_weight / body_length`` (1/m),
    ``1 / body_length`` (1/m). Writes ``terms`` (B, 2): progress, lateral; ``terminated``
    (B,) False; the goal columns ``goal`` (B, 3) and info values ``info`` (B, 3).
    """
    if terms.shape[1] != 2 or goal.shape[1] != 3 or info.shape[1] != 3:
        raise ValueError("straight_step: terms (B, 2), goal (B, 3) and info (B, 3) expected")
    for i in range(body.shape[0]):
        rel_x = body[i, 0] - origin[i, 0]
        rel_y = body[i, 1] - origin[i, 1]
        along = axes[i, 0, 0] * rel_x + axes[i, 0, 1] * rel_y  # along u: past the start line
        left = axes[i, 1, 0] * rel_x + axes[i, 1, 1] * rel_y  # along v: off the goal axis
        # displacement of the centre of mass along u in the step = change of its distance
        terms[i, 0] = (along - distance[i]) * weights[0]
        terms[i, 1] = abs(left) * weights[1]
        distance[i] = along
        offset[i] = left
        terminated[i] = False
        _goal_and_info(i, head, direction, distance, offset, weights[2], goal, info)


@njit(cache=True, error_model="numpy")
def straight_refresh(rows, head, direction, distance, offset, inv_body_length, goal,
                     info) -> None:
    """Goal columns and info values of robots ``rows`` (after a reset)."""
    if goal.shape[1] != 3 or info.shape[1] != 3:
        raise ValueError("straight_refresh: goal (B, 3) and info (B, 3) expected")
    for i in rows:
        _goal_and_info(i, head, direction, distance, offset, inv_body_length, goal, info)


class StraightTask(Task):
    """Goal: the head heading at reset (the goal direction ``psi``) and the start line.

    Per robot: ``origin`` (2,) the centre of mass at reset (m), ``direction`` the goal
    direction ``psi`` (rad), and ``axes`` its unit vectors forward ``u = (cos psi, sin psi)``
    and left ``v = (-sin psi, cos psi)``. The *goal axis* is the line through ``origin`` along
    ``u``; the *start line* (drawn when rendering) crosses it at ``origin``. The step is
    the Numba kernel :func:`straight_step`.
    """

    obs_columns = (
        ("goal_heading_error_sin", -1.0, 1.0),
        ("goal_heading_error_cos", -1.0, 1.0),
        ("lateral_offset", -math.inf, math.inf),
    )
    reward_terms = ("reward_progress", "reward_lateral")
    info_columns = (("lateral_offset", float), ("forward_distance", float),
                    ("goal_direction", float))
    reset_options = ()  # the goal is the start heading: nothing to override
    obs_mirror_signs = {"goal_heading_error_sin": -1.0, "goal_heading_error_cos": 1.0,
                        "lateral_offset": -1.0}
    state_fields = ("origin", "direction", "axes", "_distance", "_offset")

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
        self._weights = np.array([
            self.forward_reward_weight / (self.dt * self.body_length),
            -self.lateral_cost_weight / self.body_length,
            1.0 / self.body_length,
        ])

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
        straight_refresh(idx, robots.head, self.direction, self._distance, self._offset,
                         self._weights[2], self.goal_obs, self.info_values)

    def step(self, robots: RobotBatch, terms: np.ndarray, terminated: np.ndarray) -> None:
        straight_step(robots.body, robots.head, self.origin, self.axes, self.direction,
                      self._distance, self._offset, self._weights, terms, terminated,
                      self.goal_obs, self.info_values)

    def render_goal(self, robots: RobotBatch, i: int) -> dict[str, Any]:
        return {"line": (self.origin[i].copy(), float(self.direction[i]))}


class StraightEnv(EarthwormEnv):
    __doc__ = r"""
    ## Description
    Straight-line crawling of the planar metameric earthworm-like robot
    (docs/model.md): n segments (6 by default), each with a left and a right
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
