"""Turn: rotate on the spot (or while crawling) to a target heading.

Two versions: ``Turn-v0`` (:class:`TurnEnv`, :class:`TurnTask`) scores the head plate's
heading; ``Turn-v1`` (:class:`TurnV1Env`, :class:`BodyTurnTask`) scores the body's, the
mean heading of the plates (:func:`body_heading_batch`), so that bending alone does not
count as turning.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numba import njit

from ..checks import finite_real, non_negative, real_range
from ..params import RobotParams
from .base import COMMON_DOC, EarthwormEnv
from .core import RobotBatch, Task

__all__ = ["BODY_HEADING", "HEAD_HEADING", "MAX_EPISODE_STEPS", "BodyTurnTask", "TurnEnv",
           "TurnTask", "TurnV1Env", "body_heading_batch", "turn_refresh", "turn_step"]

#: Heading modes of :func:`turn_step` and :func:`turn_refresh` (the heading scored):
#: Turn-v0's head plate heading ``theta_1``, Turn-v1's body heading (the plates' mean).
HEAD_HEADING = 0
BODY_HEADING = 1

#: Registered time limit: 600 steps = 60 s at dt = 0.1 s (docs/environments.md, "Episode
#: end", says how it compares with the gaits' turning rates).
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


@njit(cache=True, error_model="numpy", inline="always")
def _score(i, err, abs_error, error, hold, success, constants, hold_steps, terms,
           terminated) -> None:
    """Reward terms, hold count, success and termination of robot i from its new heading
    error ``err`` (rad, wrapped); the previous ``|e|`` is ``abs_error[i]``."""
    weight, tolerance, bonus = constants[0], constants[1], constants[2]
    a = abs(err)
    terms[i, 0] = (abs_error[i] - a) * weight
    abs_error[i] = a
    error[i] = err
    hold[i] = hold[i] + 1 if a < tolerance else 0
    newly = hold[i] == hold_steps and not success[i]
    success[i] = success[i] or newly
    terms[i, 1] = (1.0 if newly else 0.0) * bonus
    terminated[i] = success[i]


@njit(cache=True, error_model="numpy", inline="always")
def _body_heading(head_heading: float, beta_row) -> float:
    """``theta_1 + mean_k beta_k`` (rad, unwrapped): the arithmetic mean of the N plate
    headings ``theta_k = theta_1 + beta_k`` (``beta_row`` (N,), ``beta_1 = 0``)."""
    total = 0.0
    for k in range(beta_row.shape[0]):
        total += beta_row[k]
    return head_heading + total / beta_row.shape[0]


@njit(cache=True, error_model="numpy")
def body_heading_batch(head, beta, out) -> None:
    """Body headings of B robots: ``out[i] = head[i, 2] + mean_k beta[i, k]`` (rad,
    unwrapped), the mean of the plate headings (``head`` (B, 6) as ``RobotBatch.head``,
    ``beta`` (B, N) the plates' heading offsets from the head plate, ``out`` (B,))."""
    if beta.shape[0] != head.shape[0] or out.shape[0] != head.shape[0]:
        raise ValueError("body_heading_batch: head (B, 6), beta (B, N) and out (B,) expected")
    for i in range(head.shape[0]):
        out[i] = _body_heading(head[i, 2], beta[i])


@njit(cache=True, error_model="numpy", inline="always")
def _scored_heading(mode: int, i, head, beta) -> float:
    """Robot i's heading that ``mode`` scores (rad, unwrapped): the head plate's
    (:data:`HEAD_HEADING`) or the body's (:data:`BODY_HEADING`)."""
    if mode == BODY_HEADING:
        return _body_heading(head[i, 2], beta[i])
    return head[i, 2]


@njit(cache=True, error_model="numpy", inline="always")
def _body_info(i, head, beta, target, body, info) -> None:
    """The info values only the body heading mode has (columns 3 .. 5 of
    ``BodyTurnTask.info_columns``); ``body`` robot i's body heading (rad)."""
    info[i, 3] = _heading_error(target[i], head[i, 2])
    info[i, 4] = body
    info[i, 5] = beta[i, 0] - beta[i, beta.shape[1] - 1]  # sum of the bends: theta_1 - theta_N


@njit(cache=True, error_model="numpy")
def _check_shapes(mode: int, head, beta, goal, info) -> None:
    """``ValueError`` unless ``mode`` is a heading mode and ``head`` (B, 6), ``beta`` (B, N),
    ``goal`` (B, 2) and ``info`` (B, 3) (head heading) or (B, 6) (body heading)."""
    if mode != HEAD_HEADING and mode != BODY_HEADING:
        raise ValueError("turn kernels: mode must be HEAD_HEADING (0) or BODY_HEADING (1)")
    columns = 6 if mode == BODY_HEADING else 3
    if goal.shape[1] != 2 or info.shape[1] != columns or beta.shape[0] != head.shape[0]:
        raise ValueError("turn kernels: head (B, 6), beta (B, N), goal (B, 2) and info (B, 3) "
                         "(head heading) or (B, 6) (body heading) expected")


@njit(cache=True, error_model="numpy")
def turn_step(mode: int, head, beta, target, error, abs_error, hold, success, constants,
              hold_steps: int, terms, terminated, goal, info) -> None:
    """One step of B robots' Turn task (arrays as the attributes of ``TurnTask``).

    ``mode``: the heading scored, :data:`HEAD_HEADING` (Turn-v0, the head plate's
    ``theta_1 = head[i, 2]``) or :data:`BODY_HEADING` (Turn-v1, the plates' mean heading,
    :func:`body_heading_batch`; ``beta`` (B, N) the plate heading offsets from the head
    plate, rad). ``constants`` (3,): ``heading_reward_weight`` (1/rad), the success
    tolerance (rad), ``success_bonus``. Writes ``terms`` (B, 2): heading, success;
    ``terminated`` (B,) (the robot has succeeded); the goal columns ``goal`` (B, 2) and
    info values ``info`` (B, 3) (head heading) or (B, 6) (body heading).
    """
    _check_shapes(mode, head, beta, goal, info)
    if terms.shape[1] != 2:
        raise ValueError("turn_step: terms (B, 2) expected")
    for i in range(head.shape[0]):
        heading = _scored_heading(mode, i, head, beta)
        err = _heading_error(target[i], heading)
        _score(i, err, abs_error, error, hold, success, constants, hold_steps, terms,
               terminated)
        _goal_and_info(i, target, error, success, goal, info)
        if mode == BODY_HEADING:
            _body_info(i, head, beta, target, heading, info)


@njit(cache=True, error_model="numpy")
def turn_refresh(mode: int, rows, head, beta, target, error, abs_error, success, goal,
                 info) -> None:
    """After a reset of robots ``rows``: their heading errors, goal columns and info
    values (``mode`` and the arrays as in :func:`turn_step`)."""
    _check_shapes(mode, head, beta, goal, info)
    for i in rows:
        heading = _scored_heading(mode, i, head, beta)
        error[i] = _heading_error(target[i], heading)
        abs_error[i] = abs(error[i])
        _goal_and_info(i, target, error, success, goal, info)
        if mode == BODY_HEADING:
            _body_info(i, head, beta, target, heading, info)


class _TargetHeadingTask(Task):
    """What Turn-v0 and Turn-v1 share: the arguments, the per-robot state (target, error,
    hold count, success), the target draw and the kernels :func:`turn_step` and
    :func:`turn_refresh`. Subclasses set the columns and :attr:`heading_mode`, the heading
    scored."""

    reward_terms = ("reward_heading", "reward_success")
    reset_options = ("target_heading",)
    state_fields = ("target", "_abs_error", "_error", "hold", "success")
    #: :data:`HEAD_HEADING` or :data:`BODY_HEADING`, the kernels' ``mode``.
    heading_mode: ClassVar[int]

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

    @staticmethod
    def _given_target(options: Mapping[str, Any] | None) -> float | None:
        """``options['target_heading']`` (rad, finite), or None when not given."""
        if not options or "target_heading" not in options:
            return None
        return finite_real("options['target_heading']", options["target_heading"])

    def check_options(self, robots: RobotBatch, options: Mapping[str, Any]) -> Mapping[str, Any]:
        self._given_target(options)
        return options

    def reset(self, robots: RobotBatch, idx: np.ndarray, options: Mapping[str, Any] | None) -> None:
        """Target = start heading + s * U(turn_range_deg), s = -1 or +1 with equal odds
        (draws: the angle, then the sign). ``options={"target_heading": rad}`` sets the
        absolute target heading instead (no draws)."""
        given = self._given_target(options)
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
        turn_refresh(self.heading_mode, idx, robots.head, robots.beta, self.target, self._error,
                     self._abs_error, self.success, self.goal_obs, self.info_values)

    def step(self, robots: RobotBatch, terms: np.ndarray, terminated: np.ndarray) -> None:
        turn_step(self.heading_mode, robots.head, robots.beta, self.target, self._error,
                  self._abs_error, self.hold, self.success, self._constants, self.hold_steps,
                  terms, terminated, self.goal_obs, self.info_values)

    def render_goal(self, robots: RobotBatch, i: int) -> dict[str, Any]:
        return {"heading": float(self.target[i])}


class TurnTask(_TargetHeadingTask):
    """Goal: a target heading (rad, absolute, unwrapped) per robot.

    The heading error is ``e = wrap(target - theta_1)`` in ``[-pi, pi)`` (``theta_1`` the
    head heading; ``e > 0``: turn left). A robot succeeds when ``|e| <
    success_tolerance_deg`` for ``hold_steps = max(1, ceil(success_hold_time / dt))``
    consecutive steps. The step is the Numba kernel :func:`turn_step` with ``mode =
    HEAD_HEADING``.
    """

    obs_columns = (
        ("target_heading_error_sin", -1.0, 1.0),
        ("target_heading_error_cos", -1.0, 1.0),
    )
    info_columns = (("heading_error", float), ("target_heading", float), ("is_success", bool))
    heading_mode = HEAD_HEADING


class BodyTurnTask(_TargetHeadingTask):
    """Turn-v1's goal: a target for the body heading (rad, absolute, unwrapped) per robot.

    The body heading is the arithmetic mean of the N = n + 1 plate headings along the
    chain, ``theta_bar = theta_1 + mean_k beta_k = theta_1 - sum_j (N - j) phi_j / N``
    (continuous, unwrapped; see :class:`TurnV1Env` for why this mean). The heading error
    is ``e = wrap(target - theta_bar)`` in ``[-pi, pi)`` (``e > 0``: turn left); success,
    arguments, targets and draws are those of :class:`TurnTask`. The step is the Numba
    kernel :func:`turn_step` with ``mode = BODY_HEADING``.
    """

    obs_columns = (
        ("target_body_heading_error_sin", -1.0, 1.0),
        ("target_body_heading_error_cos", -1.0, 1.0),
    )
    info_columns = (("heading_error", float), ("target_heading", float), ("is_success", bool),
                    ("head_heading_error", float), ("body_heading", float),
                    ("total_bend", float))
    heading_mode = BODY_HEADING


#: The task-argument table of both versions' docstrings (their arguments are the same).
_TASK_ARGUMENTS = r"""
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
    `gym.make("earthworm_gym/Turn-v0")` truncates after 600 steps (60 s at dt = 0.1 s).
""" + _TASK_ARGUMENTS
    task_class = TurnTask


class TurnV1Env(EarthwormEnv):
    __doc__ = r"""
    ## Description
    Turning of the planar metameric earthworm-like robot (docs/model.md), scored by the
    heading of its body rather than of its head plate. The robot starts at rest with a
    random heading and a target heading 45 to 180 degrees to its left or right (drawn
    each episode); the goal is to bring the body heading, the mean heading of the plates,
    to the target and hold it there. Bending alone turns the head plate but hardly the
    body, so a bent posture does not count as a turn.

    The body heading is the arithmetic mean of the N = n + 1 plate headings along the
    chain, `theta_bar = theta_1 + mean_k beta_k = theta_1 - sum_j (N - j) phi_j / N`
    (`beta_k` the plate heading offsets from the head plate, `phi_j` the bends): continuous
    and unwrapped for every posture, linear in the bends, equal to the plates' circular
    mean up to third order in their spread, and the heading the hand-designed controllers
    steer by (`TurnController`, `WaypointController`). A rigid rotation of the robot
    changes it by the rotation angle. docs/environments.md ("Turn-v1: the body heading")
    compares it with the circular mean and with Turn-v0's head plate heading.
""" + COMMON_DOC + r"""
    ## Task Observation (indices 5n+3, 5n+4, i.e. 33, 34 with n = 6)

    | Index | Observation | Range | Unit |
    |---|---|---|---|
    | 5n+3 | `target_body_heading_error_sin`: sin of `e = wrap(target - theta_bar)` (> 0: turn left) | [-1, 1] | - |
    | 5n+4 | `target_body_heading_error_cos`: cos of `e` | [-1, 1] | - |

    (Named differently from Turn-v0's `target_heading_error_sin`, `_cos`, the head plate's
    error, so that a controller can tell which heading it is given.)

    ## Rewards
    `reward = reward_heading + reward_success + reward_ctrl`:
    - `reward_heading = heading_reward_weight * (|e_{t-1}| - |e_t|)`, the reduction of the
      absolute wrapped body heading error in the step (rad), so an episode's sum is about
      the initial error;
    - `reward_success = success_bonus` on the step the robot succeeds, else 0;
    - `reward_ctrl`: see above.

    Task `info` keys: `heading_error` (rad, `e`, the body's, wrapped to [-pi, pi)),
    `target_heading` (rad, absolute), `is_success` (bool), `head_heading_error` (rad,
    `wrap(target - theta_1)`, the head plate's), `body_heading` (rad, `theta_bar`,
    unwrapped), `total_bend` (rad, the sum of the bends, `theta_1 - theta_N`; > 0: bent
    left).

    ## Episode End
    ### Termination
    Success: `|e| < success_tolerance_deg` for `success_hold_time` s (that many
    consecutive steps, at least one), `e` the body heading error.
    ### Truncation
    `gym.make("earthworm_gym/Turn-v1")` truncates after 600 steps (60 s at dt = 0.1 s), as
    Turn-v0.
""" + _TASK_ARGUMENTS + r"""
    ## Version History
    See docs/environments.md ("Turn-v1: the body heading"): v1 scores the body heading
    where v0 scores the head plate's.
    """
    task_class = BodyTurnTask
