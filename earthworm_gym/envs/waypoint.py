"""Waypoint: reach a chain of waypoints with the head plate, one after the other."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numba import njit

from ..checks import integer, non_negative, positive, real_range
from ..params import RobotParams
from .base import COMMON_DOC, EarthwormEnv
from .core import RobotBatch, Task

__all__ = ["MAX_EPISODE_STEPS", "WaypointEnv", "WaypointTask"]

#: Registered time limit: 1000 steps = 100 s at dt = 0.1 s. Three waypoints 0.3 to 0.6 m
#: apart are about 1.4 m of path; the rectilinear preset crawls 3.7 cm/s.
MAX_EPISODE_STEPS = 1000


@njit(cache=True, error_model="numpy", inline="always")
def _goal_and_info(i, head, current, distance, reached, count: int, inv_body_length, goal,
                   info) -> None:
    """Goal columns and info values of robot i (see ``WaypointTask.obs_columns``)."""
    dx = current[i, 0] - head[i, 0]
    dy = current[i, 1] - head[i, 1]
    c = math.cos(head[i, 2])
    s = math.sin(head[i, 2])
    goal[i, 0] = (c * dx + s * dy) * inv_body_length
    goal[i, 1] = (c * dy - s * dx) * inv_body_length
    goal[i, 2] = distance[i] * inv_body_length
    info[i, 0] = reached[i]
    info[i, 1] = distance[i]
    info[i, 2] = current[i, 0]
    info[i, 3] = current[i, 1]
    info[i, 4] = 1.0 if reached[i] >= count else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _distance_to(i, point, head) -> float:
    """Distance (m) from robot i's head plate centre to ``point[i]`` (2,)."""
    dx = point[i, 0] - head[i, 0]
    dy = point[i, 1] - head[i, 1]
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True, error_model="numpy")
def waypoint_step(head, waypoints, reached, current, distance, constants, terms, terminated,
                  goal, info) -> None:
    """One step of B robots' Waypoint task (arrays as the attributes of ``WaypointTask``).

    ``constants`` (4,): progress factor ``progress_reward_weight / body_length`` (1/m),
    ``reach_radius`` (m), ``reach_bonus``, ``1 / body_length`` (1/m). At most one waypoint
    is reached per robot and step. Writes ``terms`` (B, 2): progress, reach;
    ``terminated`` (B,) (all reached); the goal columns ``goal`` (B, 3) and info values
    ``info`` (B, 5).
    """
    if terms.shape[1] != 2 or goal.shape[1] != 3 or info.shape[1] != 5:
        raise ValueError("waypoint_step: terms (B, 2), goal (B, 3) and info (B, 5) expected")
    factor, radius, bonus, inv_body_length = constants[0], constants[1], constants[2], \
        constants[3]
    count = waypoints.shape[1]
    for i in range(head.shape[0]):
        d = _distance_to(i, current, head)
        terms[i, 0] = (distance[i] - d) * factor
        hit = d <= radius and reached[i] < count
        if hit:
            reached[i] += 1
            nxt = min(reached[i], count - 1)
            current[i, 0] = waypoints[i, nxt, 0]
            current[i, 1] = waypoints[i, nxt, 1]
            d = _distance_to(i, current, head)
        distance[i] = d
        terms[i, 1] = (1.0 if hit else 0.0) * bonus
        terminated[i] = reached[i] >= count
        _goal_and_info(i, head, current, distance, reached, count, inv_body_length, goal, info)


@njit(cache=True, error_model="numpy")
def waypoint_refresh(rows, head, current, distance, reached, count: int, inv_body_length,
                     goal, info) -> None:
    """After a reset of robots ``rows``: their distance to the current waypoint, goal
    columns and info values."""
    if goal.shape[1] != 3 or info.shape[1] != 5:
        raise ValueError("waypoint_refresh: goal (B, 3) and info (B, 5) expected")
    for i in rows:
        distance[i] = _distance_to(i, current, head)
        _goal_and_info(i, head, current, distance, reached, count, inv_body_length, goal, info)


class WaypointTask(Task):
    """Goal: ``n_waypoints`` points per robot (m, world frame), reached in order.

    Sampling (chained, each ahead of the previous one): starting from the head
    position ``p_0`` and the start heading ``psi_0``, for k = 1..W:
    ``psi_k = psi_{k-1} + U(waypoint_angle_range_deg)``,
    ``p_k = p_{k-1} + U(waypoint_distance_range) (cos psi_k, sin psi_k)`` (draws: the angle,
    then the distance, waypoint by waypoint). The current waypoint is reached when the
    head plate centre is within ``reach_radius`` of it (at most one waypoint per step).
    The step is the Numba kernel :func:`waypoint_step`.
    """

    obs_columns = (
        ("waypoint_forward", -math.inf, math.inf),
        ("waypoint_left", -math.inf, math.inf),
        ("waypoint_distance", 0.0, math.inf),
    )
    reward_terms = ("reward_progress", "reward_reach")
    reset_options = ("waypoints",)
    state_fields = ("waypoints", "reached", "_current", "_distance")
    info_columns = (("waypoints_reached", int), ("distance_to_waypoint", float),
                    ("waypoint_x", float), ("waypoint_y", float), ("is_success", bool))

    def __init__(self, num_robots: int, params: RobotParams, dt: float, *,
                 n_waypoints: int = 3,
                 waypoint_distance_range: tuple[float, float] = (0.3, 0.6),
                 waypoint_angle_range_deg: tuple[float, float] = (-45.0, 45.0),
                 reach_radius: float = 0.05,
                 progress_reward_weight: float = 1.0,
                 reach_bonus: float = 1.0) -> None:
        super().__init__(num_robots, params, dt)
        self.n_waypoints = W = integer("n_waypoints", n_waypoints, low=1)
        self.waypoint_distance_range = real_range(
            "waypoint_distance_range", waypoint_distance_range, positive_low=True)
        self.waypoint_angle_range_deg = real_range(
            "waypoint_angle_range_deg", waypoint_angle_range_deg, lo_bound=-180.0, hi_bound=180.0)
        self.reach_radius = positive("reach_radius", reach_radius)
        self.progress_reward_weight = non_negative("progress_reward_weight",
                                                   progress_reward_weight)
        self.reach_bonus = non_negative("reach_bonus", reach_bonus)
        B = self.num_robots
        self.waypoints = np.zeros((B, W, 2))
        self.reached = np.zeros(B, dtype=np.int64)  # waypoints reached = the current one's index
        self._current = np.zeros((B, 2))  # current waypoint (the last once all are reached)
        self._distance = np.zeros(B)  # head to the current waypoint after the last reset / step
        self._constants = np.array([self.progress_reward_weight / self.body_length,
                                    self.reach_radius, self.reach_bonus, 1.0 / self.body_length])

    def _given_waypoints(self, options: Mapping[str, Any] | None) -> np.ndarray | None:
        """``options['waypoints']`` as a finite ``(n_waypoints, 2)`` float array (m), or None
        when not given."""
        if not options or "waypoints" not in options:
            return None
        value = options["waypoints"]
        message = (f"options['waypoints'] = {value!r}: must be a finite ({self.n_waypoints}, 2) "
                   "array of real numbers (m)")
        try:
            given = np.array(value)
        except (TypeError, ValueError):  # ragged
            raise ValueError(message) from None
        if given.dtype.kind not in "iuf" or given.shape != (self.n_waypoints, 2) \
                or not np.isfinite(given).all():
            raise ValueError(f"{message}, got shape {given.shape} and dtype {given.dtype}")
        return given.astype(np.float64)

    def check_options(self, robots: RobotBatch, options: Mapping[str, Any]) -> Mapping[str, Any]:
        self._given_waypoints(options)
        return options

    def reset(self, robots: RobotBatch, idx: np.ndarray, options: Mapping[str, Any] | None) -> None:
        """Sample the waypoints (see the class docstring), or take
        ``options={"waypoints": (W, 2) array}`` (m, world frame; no draws)."""
        given = self._given_waypoints(options)
        (d_lo, d_hi), (a_lo, a_hi) = self.waypoint_distance_range, self.waypoint_angle_range_deg
        for i in idx:
            if given is not None:
                self.waypoints[i] = given
                continue
            rng = robots.rngs[i]
            x, y = float(robots.head[i, 0]), float(robots.head[i, 1])
            psi = float(robots.head[i, 2])
            for k in range(self.n_waypoints):
                psi += math.radians(rng.uniform(a_lo, a_hi))
                d = rng.uniform(d_lo, d_hi)
                x += d * math.cos(psi)
                y += d * math.sin(psi)
                self.waypoints[i, k, 0] = x
                self.waypoints[i, k, 1] = y
        self.reached[idx] = 0
        self._current[idx] = self.waypoints[idx, 0]
        waypoint_refresh(idx, robots.head, self._current, self._distance, self.reached,
                         self.n_waypoints, self._constants[3], self.goal_obs, self.info_values)

    def step(self, robots: RobotBatch, terms: np.ndarray, terminated: np.ndarray) -> None:
        waypoint_step(robots.head, self.waypoints, self.reached, self._current, self._distance,
                      self._constants, terms, terminated, self.goal_obs, self.info_values)

    def render_goal(self, robots: RobotBatch, i: int) -> dict[str, Any]:
        return {"waypoints": self.waypoints[i].copy(), "current": int(self.reached[i]),
                "radius": self.reach_radius}


class WaypointEnv(EarthwormEnv):
    __doc__ = r"""
    ## Description
    Waypoint following with the planar metameric earthworm-like robot (docs/model.md).
    The robot starts at rest with a random heading; `n_waypoints` points are drawn in a
    chain ahead of it (each 0.3 to 0.6 m beyond the previous one, within +-45 degrees of
    the previous leg's direction, by default). The goal is to bring the head plate
    within `reach_radius` of each in turn.
""" + COMMON_DOC + r"""
    ## Task Observation (indices 5n+3 .. 5n+5, i.e. 33 .. 35 with n = 6)

    | Index | Observation | Range | Unit |
    |---|---|---|---|
    | 5n+3 | forward component of the vector head -> current waypoint (1) | R | body lengths |
    | 5n+4 | its leftward component (1) | R | body lengths |
    | 5n+5 | distance from the head plate to the current waypoint | [0, Inf) | body lengths |

    (1) in the head plate's frame (x forward, y left), divided by the body length.
    After the last waypoint is reached the "current" one stays the last.

    ## Rewards
    `reward = reward_progress + reward_reach + reward_ctrl`:
    - `reward_progress = progress_reward_weight * (d_{t-1} - d_t) / body_length`, the
      reduction of the head's distance to the current waypoint in the step (body lengths);
    - `reward_reach = reach_bonus` on the step a waypoint is reached (distance <=
      `reach_radius`), after which the next waypoint is current;
    - `reward_ctrl`: see above.

    Task `info` keys: `waypoints_reached` (int), `distance_to_waypoint` (m),
    `waypoint_x`, `waypoint_y` (m, the current waypoint), `is_success` (bool, all reached).

    ## Episode End
    ### Termination
    All waypoints reached.
    ### Truncation
    `gym.make("earthworm_gym/Waypoint-v0")` truncates after 1000 steps (100 s at
    dt = 0.1 s).

    ## Task Arguments

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `n_waypoints` | int | `3` | waypoints per episode |
    | `waypoint_distance_range` | (float, float) | `(0.3, 0.6)` | leg length, m (1) |
    | `waypoint_angle_range_deg` | (float, float) | `(-45, 45)` | leg turn, deg (2) |
    | `reach_radius` | float | `0.05` | reach distance of the head plate centre, m |
    | `progress_reward_weight` | float | `1.0` | weight of `reward_progress` |
    | `reach_bonus` | float | `1.0` | reward per waypoint reached |

    (1) distance of each waypoint from the previous one (the first: from the head plate).
    (2) turn of each leg's direction from the previous leg's (the first: from the start
    heading).

    Reset `options`: `{"waypoints": (n_waypoints, 2) array}` sets the waypoints (m, world
    frame) instead of sampling them.
    """
    task_class = WaypointTask
