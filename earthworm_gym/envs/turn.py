"""Turn: rotate on the spot (or while crawling) to a target heading."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numba import njit

from ..checks import finite_real, non_negative, real_range
from ..params import RobotParams
from .base import COMMON_DOC, EarthwormEnv
from .core import RobotBatch, Task

__all__ = ["MAX_EPISODE_STEPS", "TurnEnv", "TurnTask"]

#: Registered time limit: 600 steps = 60 s at dt = 0.1 s: the circular presets turn about
#: 1.3 deg/s (180 degrees in about 140 s would not fit, 45 degrees does), the fastest
#: grid-searched hand-designed gait (agents/gait_search.py: "112200", nP = 2, 0.1 s steps)
#: turns about 28 deg/s once settled.
MAX_EPISODE_STEPS = 600


@njit(cache=True, error_model="numpy", inline="always")
def _heading_error(target: float, heading: float) -> float:
    """``target - heading`` (rad) wrapped to [-pi, pi) as core.wrap_angle (numpy's float mod)."""
    return np.mod(target - heading + math.pi, 2.0 * math.pi) - math.pi


@njit(cache=True, error_model="numpy", inline="always")
def _goal_and_info(i, target, error, success, goal, info) -> None:
    """Goal columns and info values of robot i (see ``TurnTask.obs_columns``)."""
    goal[i, 0] = math.sin(error[i])
    goal[i, 1] = math.cos(error[i])
    info[i, 0] = error[i]
    info[i, 1] = target[i]
    info[i, 2] = 1.0 if success[i] else 0.0


@njit(cache=True, error_model="numpy")
def turn_step(head, target, error, abs_error, hold, success, constants, hold_steps: int,
              terms, terminated, goal, info) -> None:
    """One step of B robots' Turn task (arrays as the attributes of ``TurnTask``).

    ``constants`` (3,): ``heading_reward_weight`` (1/rad), the success tolerance (rad),
    ``success_bonus``. Writes ``terms`` (B, 2): heading, success; ``terminated`` (B,) (the
    robot has succeeded); the goal columns ``goal`` (B, 2) and info values ``info`` (B, 3).
    """
    if terms.shape[1] != 2 or goal.shape[1] != 2 or info.shape[1] != 3:
        raise ValueError("turn_step: terms (B, 2), goal (B, 2) and info (B, 3) expected")
    weight, tolerance, bonus = constants[0], constants[1], constants[2]
    for i in range(head.shape[0]):
        err = _heading_error(target[i], head[i, 2])
        a = abs(err)
        terms[i, 0] = (abs_error[i] - a) * weight
        abs_error[i] = a
        error[i] = err
        hold[i] = hold[i] + 1 if a < tolerance else 0
        newly = hold[i] == hold_steps and not success[i]
        success[i] = success[i] or newly
        terms[i, 1] = (1.0 if newly else 0.0) * bonus
        terminated[i] = success[i]
        _goal_and_info(i, target, error, success, goal, info)


@njit(cache=True, error_model="numpy")
def turn_refresh(rows, head, target, error, abs_error, success, goal, info) -> None:
    """After a reset of robots ``rows``: their heading errors, goal columns and info
    values (``head`` as in :func:`turn_step`)."""
    if goal.shape[1] != 2 or info.shape[1] != 3:
        raise ValueError("turn_refresh: goal (B, 2) and info (B, 3) expected")
    for i in rows:
        error[i] = _heading_error(target[i], head[i, 2])
        abs_error[i] = abs(error[i])
        _goal_and_info(i, target, error, success, goal, info)


class TurnTask(Task):
    """Goal: a target heading (rad, absolute, unwrapped) per robot.

    The heading error is ``e = wrap(target - theta_1)`` in ``[-pi, pi)`` (``theta_1`` the
    head heading; ``e > 0``: turn left). A robot succeeds when ``|e| <
    success_tolerance_deg`` for ``hold_steps = max(1, ceil(success_hold_time / dt))``
    consecutive steps. The step is the Numba kernel :func:`turn_step`.
    """

    obs_columns = (
        ("target_heading_error_sin", -1.0, 1.0),
        ("target_heading_error_cos", -1.0, 1.0),
    )
    reward_terms = ("reward_heading", "reward_success")
    info_columns = (("heading_error", float), ("target_heading", float), ("is_success", bool))

    def __init__(self, num_robots: int, params: RobotParams, dt: float, *,
                 turn_range_deg: tuple[float, float] = (45.0, 180.0),
                 heading_reward_weight: float = 1.0,
                 success_tolerance_deg: float = 5.0,
                 success_hold_time: float = 1.0,
                 success_bonus: float = 1.0) -> None:
        super().__init__(num_robots, params, dt)
        self.turn_range_deg = real_range("turn_range_deg", turn_range_deg, lo_bound=0.0,
                                         hi_bound=180.0)
        self.heading_reward_weight = non_negative("heading_reward_weight", heading_reward_weight)
        self.success_tolerance_deg = finite_real("success_tolerance_deg", success_tolerance_deg)
        if not 0.0 < self.success_tolerance_deg <= 180.0:
            raise ValueError(
                f"success_tolerance_deg = {success_tolerance_deg!r}: must be in (0, 180]")
        self.success_hold_time = non_negative("success_hold_time", success_hold_time)
        self.success_bonus = non_negative("success_bonus", success_bonus)
        self._tolerance = math.radians(self.success_tolerance_deg)
        self.hold_steps = max(1, math.ceil(self.success_hold_time / self.dt - 1e-9))
        B = self.num_robots
        self.target = np.zeros(B)
        self._abs_error = np.zeros(B)  # |e| after the last reset / step
        self._error = np.zeros(B)
        self.hold = np.zeros(B, dtype=np.int64)
        self.success = np.zeros(B, dtype=bool)
        self._constants = np.array([self.heading_reward_weight, self._tolerance,
                                    self.success_bonus])

    def reset(self, robots: RobotBatch, idx: np.ndarray, options: Mapping[str, Any] | None) -> None:
        """Target = start heading + s * U(turn_range_deg), s = -1 or +1 with equal odds
        (draws: the angle, then the sign). ``options={"target_heading": rad}`` sets the
        absolute target heading instead (no draws)."""
        given = None if not options or "target_heading" not in options else finite_real(
            "options['target_heading']", options["target_heading"])
        lo, hi = self.turn_range_deg
        for i in idx:
            if given is not None:
                self.target[i] = given
                continue
            rng = robots.rngs[i]
            angle = math.radians(rng.uniform(lo, hi))
            sign = -1.0 if rng.random() < 0.5 else 1.0
            self.target[i] = robots.body[i, 2] + sign * angle
        self.hold[idx] = 0
        self.success[idx] = False
        turn_refresh(idx, robots.head, self.target, self._error, self._abs_error, self.success,
                     self.goal_obs, self.info_values)

    def step(self, robots: RobotBatch, terms: np.ndarray, terminated: np.ndarray) -> None:
        turn_step(robots.head, self.target, self._error, self._abs_error, self.hold,
                  self.success, self._constants, self.hold_steps, terms, terminated,
                  self.goal_obs, self.info_values)

    def render_goal(self, robots: RobotBatch, i: int) -> dict[str, Any]:
        return {"heading": float(self.target[i])}


class TurnEnv(EarthwormEnv):
    __doc__ = r"""
    ## Description
    Turning of the planar metameric earthworm-like robot (docs/model.md). The robot
    starts at rest with a random heading and a target heading 45 to 180 degrees to its
    left or right (drawn each episode); the goal is to bring the head heading to the
    target and hold it there.
""" + COMMON_DOC + r"""
    ## Task Observation (indices 5n+3, 5n+4, i.e. 33, 34 with n = 6)

    | Index | Observation | Range | Unit |
    |---|---|---|---|
    | 5n+3 | sin of the heading error `e = wrap(target - theta_1)` (> 0: turn left) | [-1, 1] | - |
    | 5n+4 | cos of `e` | [-1, 1] | - |

    ## Rewards
    `reward = reward_heading + reward_success + reward_ctrl`:
    - `reward_heading = heading_reward_weight * (|e_{t-1}| - |e_t|)`, the reduction of the
      absolute wrapped heading error in the step (rad), so an episode's sum is about the
      initial error;
    - `reward_success = success_bonus` on the step the robot succeeds, else 0;
    - `reward_ctrl`: see above.

    Task `info` keys: `heading_error` (rad, wrapped to [-pi, pi)), `target_heading`
    (rad, absolute), `is_success` (bool).

    ## Episode End
    ### Termination
    Success: `|e| < success_tolerance_deg` for `success_hold_time` s (that many
    consecutive steps, at least one).
    ### Truncation
    `gym.make("earthworm_gym/Turn-v0")` truncates after 600 steps (60 s at dt = 0.1 s;
    the circular presets turn at about 1.3 deg/s, the fastest grid-searched
    hand-designed gait at about 28 deg/s).

    ## Task Arguments

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `turn_range_deg` | (float, float) | `(45, 180)` | target angle from the start heading (1) |
    | `heading_reward_weight` | float | `1.0` | weight of `reward_heading` |
    | `success_tolerance_deg` | float | `5.0` | success tolerance on `|e|`, deg |
    | `success_hold_time` | float | `1.0` | time `|e|` must stay inside it, s |
    | `success_bonus` | float | `1.0` | reward on success |

    (1) deg, drawn uniformly in the range; the side (left or right) is random.

    Reset `options`: `{"target_heading": rad}` sets the absolute target heading.
    """
    task_class = TurnTask
