"""Hand-designed gaits and controllers as policies with stable-baselines3's ``predict``.

Every policy here maps observations of the earthworm_gym environments to actions
with the environments' encoding (``u = 2 (target - l_min) / (l_max - l_min) - 1``,
order ``a_1, b_1, ..., a_n, b_n``), so that learned and hand-designed gaits are driven,
evaluated and rendered through exactly the same code path::

    policy = GaitPolicy(gaits.preset("rectilinear", params), params, dt=0.1)
    action, state = policy.predict(obs, state, episode_start)

The recurrent ``state`` SB3 passes around is used as each environment's gait clock: an
int array (n_envs,) of control steps since the gait (re)started; ``episode_start``
resets it. Observations may be one (D,) vector or a batch (N, D).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .checks import finite_real, non_negative, positive
from .gaits import Gait, gait_from_dict, preset
from .params import RobotParams

__all__ = ["COMMAND_LIBRARY_PATH", "CommandController", "GaitPolicy", "HeadingFeedbackController",
           "LibraryGait", "StrokeCompleteController", "TurnController", "WaypointController",
           "actuator_columns", "command_library", "targets_to_action"]


def targets_to_action(targets: np.ndarray, params: RobotParams) -> np.ndarray:
    """Target lengths (..., n, 2) in m -> actions (..., 2n) float32 in [-1, 1]."""
    t = np.asarray(targets, dtype=np.float64)
    u = 2.0 * (t - params.length_contracted) / params.stroke - 1.0
    return np.clip(u.reshape(*t.shape[:-2], -1), -1.0, 1.0).astype(np.float32)


def _batch(observation: np.ndarray) -> tuple[np.ndarray, bool]:
    obs = np.asarray(observation)
    if obs.ndim == 1:
        return obs[None, :], True
    if obs.ndim != 2:
        raise ValueError(f"observation must have shape (D,) or (N, D), got {obs.shape}")
    return obs, False


def _clock(state: np.ndarray | None, episode_start: np.ndarray | None, n: int) -> np.ndarray:
    clock = np.zeros(n, dtype=np.int64) if state is None else np.array(state, dtype=np.int64)
    if clock.shape != (n,):
        raise ValueError(f"state must have shape ({n},) (one gait clock per env), got {clock.shape}")
    if episode_start is not None:
        clock[np.asarray(episode_start, dtype=bool).reshape(n)] = 0
    return clock


class GaitPolicy:
    """An open-loop hand-designed gait: the action at control step k is the gait's
    target at t = k dt.

    Parameters
    ----------
    gait : the gait (``earthworm_gym.gaits``), built for ``params.n_segments`` segments.
    params : the robot of the environment. dt : the environment's control period (s).
    """

    def __init__(self, gait: Gait, params: RobotParams, dt: float) -> None:
        positive("dt", dt)
        if gait.n_segments != params.n_segments:
            raise ValueError(f"gait has {gait.n_segments} segments, params.n_segments = "
                             f"{params.n_segments}")
        self.gait, self.params, self.dt = gait, params, float(dt)
        period = gait.period_for(params)
        steps = period / self.dt
        # one period of actions, precomputed when the period is a whole number of steps
        self._table = None
        if abs(steps - round(steps)) < 1e-9:
            self._table = targets_to_action(gait.targets(params, self.dt, 1.0), params)
        #: Control steps per gait period (rounded up when the period is not a whole number).
        self.period_steps = len(self._table) if self._table is not None else max(
            1, math.ceil(steps - 1e-9))

    @property
    def whole_period(self) -> bool:
        """Whether the gait's period is a whole number of control steps (its actions then
        repeat every :attr:`period_steps` steps)."""
        return self._table is not None

    def actions_at(self, clock: np.ndarray) -> np.ndarray:
        """Actions (N, 2n) for gait clocks (N,) in control steps."""
        if self._table is not None:
            return self._table[np.asarray(clock) % len(self._table)]
        return np.stack([targets_to_action(self.gait.target_at(k * self.dt, self.params),
                                           self.params) for k in clock])

    def predict(self, observation: np.ndarray, state: np.ndarray | None = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, np.ndarray]:
        obs, single = _batch(observation)
        clock = _clock(state, episode_start, len(obs))
        act = self.actions_at(clock)
        return (act[0] if single else act), clock + 1


class _SwitchingController:
    """Chooses per env among gait policies from the observation; restarts the gait
    clock when the choice changes. ``state`` is (2, N): gait clock and current choice.

    A running gait is kept until the end of its period (a proposal to switch to another
    gait waits for the period boundary); relaxing (:attr:`RELAXED`) is allowed at any
    step. Switching mid-period restarts a gait before it has moved the robot, and the
    head's swing within a period would otherwise flip the choice back and forth every few
    steps (a limit cycle without progress).
    """

    RELAXED = -1
    NO_GAIT = -2

    def __init__(self, policies: Sequence[GaitPolicy], params: RobotParams) -> None:
        self.policies = list(policies)
        self.params = params
        self._period_steps = np.array([pol.period_steps for pol in self.policies],
                                      dtype=np.int64)

    def choose(self, obs: np.ndarray, current: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def predict(self, observation: np.ndarray, state: np.ndarray | None = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, np.ndarray]:
        obs, single = _batch(observation)
        n = len(obs)
        if state is None:
            st = np.zeros((2, n), dtype=np.int64)
            st[1] = self.NO_GAIT
        else:
            st = np.array(state, dtype=np.int64)
            if st.shape == (2,) and n == 1:
                st = st.reshape(2, 1)
            if st.shape != (2, n):
                raise ValueError(f"state must have shape (2, {n}) (gait clock and choice per "
                                 f"env), got {st.shape}")
        if episode_start is not None:
            mask = np.asarray(episode_start, dtype=bool).reshape(n)
            st[0, mask] = 0
            st[1, mask] = self.NO_GAIT
        current = st[1]
        proposed = self.choose(obs, current)
        running = current >= 0
        mid_period = running & (st[0] % self._period_steps[np.where(running, current, 0)] != 0)
        choice = np.where(mid_period & (proposed != self.RELAXED), current, proposed)
        st[0, choice != current] = 0  # a new gait starts from its beginning
        st[1] = choice
        act = np.ones((n, 2 * self.params.n_segments), dtype=np.float32)  # relaxed
        for g, pol in enumerate(self.policies):
            rows = choice == g
            if rows.any():
                act[rows] = pol.actions_at(st[0, rows])
        st[0] += 1
        return (act[0] if single else act), st


def _bend_columns(names: Sequence[str], n: int) -> list[int] | None:
    """Indices of the bend columns ``bend_1 .. bend_n``, or None if absent."""
    try:
        return [names.index(f"bend_{j}") for j in range(1, n + 1)]
    except ValueError:
        return None


def _head_minus_body_heading(obs: np.ndarray, bends: list[int] | None) -> np.ndarray:
    """``theta_1 - mean_k theta_k`` (rad, (N,)): the head heading minus the mean heading of
    the plates, from the bends ``phi_j = theta_j - theta_{j+1}``; 0 when relaxed.

    Within a gait period the head swings far more than the body (about 12 degrees against
    4 for ``circular_left``), and a relaxing robot settles close to the plates' mean
    heading, so the controllers steer by it.
    """
    if bends is None:
        return np.zeros(len(obs))
    cum = np.cumsum(obs[:, bends].astype(np.float64), axis=1)  # theta_1 - theta_k, k >= 2
    return cum.sum(axis=1) / (len(bends) + 1)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return np.mod(angle + math.pi, 2.0 * math.pi) - math.pi


def _angle_deg(name: str, value: float) -> float:
    """An angle in degrees, in (0, 180], as radians."""
    if not 0.0 < finite_real(name, value) <= 180.0:
        raise ValueError(f"{name} = {value!r}: must be in (0, 180] (degrees)")
    return math.radians(value)


#: Goal columns TurnController reads, by the heading they measure: Turn-v1's body heading
#: error (used as given) and Turn-v0's head plate error (corrected to the body's).
_BODY_ERROR_COLUMNS = ("target_body_heading_error_sin", "target_body_heading_error_cos")
_HEAD_ERROR_COLUMNS = ("target_heading_error_sin", "target_heading_error_cos")


class TurnController(_SwitchingController):
    """Turn baseline: turn with the left or the right gait toward the target heading
    and relax (hold still, anchored by friction) once within ``tolerance_deg``; resume
    turning only once the error exceeds ``resume_deg`` (hysteresis; default twice the
    tolerance), so that the small heading change of relaxing does not restart the gait.

    The error steered by is that of the plates' mean heading. Turn-v1 observes it
    directly (columns ``target_body_heading_error_sin``, ``_cos``, used as given); from
    Turn-v0's head plate error (``target_heading_error_sin``, ``_cos``) it is recovered
    with the bends (equal to the head's when relaxed, which is what Turn-v0 scores). The
    columns are picked by name, the body's when both are present. A gait runs to the end
    of its period before the other one takes over; relaxing may interrupt it.

    ``observation_names``: the environment's column names (``env.unwrapped.observation_names``).
    """

    def __init__(self, left: Gait, params: RobotParams, dt: float,
                 observation_names: Sequence[str], right: Gait | None = None,
                 tolerance_deg: float = 2.0, resume_deg: float | None = None) -> None:
        right = left.mirror() if right is None else right
        super().__init__([GaitPolicy(left, params, dt), GaitPolicy(right, params, dt)], params)
        names = list(observation_names)
        #: Whether the goal columns are the body heading error (Turn-v1), not the head's.
        self.body_error = all(c in names for c in _BODY_ERROR_COLUMNS)
        columns = _BODY_ERROR_COLUMNS if self.body_error else _HEAD_ERROR_COLUMNS
        if not all(c in names for c in columns):
            raise ValueError(
                f"observation_names has neither {list(_BODY_ERROR_COLUMNS)} (Turn-v1) nor "
                f"{list(_HEAD_ERROR_COLUMNS)} (Turn-v0)")
        self._isin, self._icos = names.index(columns[0]), names.index(columns[1])
        # the head-minus-body correction is needed only for the head plate's error
        self._bends = None if self.body_error else _bend_columns(names, params.n_segments)
        self.tolerance = _angle_deg("tolerance_deg", tolerance_deg)
        self.resume = 2.0 * self.tolerance if resume_deg is None else _angle_deg(
            "resume_deg", resume_deg)
        if self.resume < self.tolerance:
            raise ValueError(f"resume_deg = {resume_deg!r}: must be >= tolerance_deg = "
                             f"{tolerance_deg!r}")

    def heading_error(self, obs: np.ndarray) -> np.ndarray:
        """Target heading minus the plates' mean heading (rad, wrapped), (N,)."""
        err = np.arctan2(obs[:, self._isin], obs[:, self._icos])
        if self.body_error:
            return err
        return _wrap(err + _head_minus_body_heading(obs, self._bends))

    def choose(self, obs: np.ndarray, current: np.ndarray) -> np.ndarray:
        err = self.heading_error(obs)
        abs_err = np.abs(err)
        hold = (abs_err < self.tolerance) | ((current == self.RELAXED) & (abs_err <= self.resume))
        return np.where(hold, self.RELAXED, np.where(err > 0, 0, 1))


class WaypointController(_SwitchingController):
    """Waypoint-v0 baseline: the straight gait while the current waypoint lies within
    ``bearing_deg`` of the heading, the left or right turning gait otherwise (with
    hysteresis: straight again once the bearing is back under half of it).

    The bearing is taken from the plates' mean heading (the head swings within a gait
    period); an episode starts with the straight gait if the bearing allows it. A gait
    runs to the end of its period before another takes over.
    """

    def __init__(self, straight: Gait, left: Gait, params: RobotParams, dt: float,
                 observation_names: Sequence[str], right: Gait | None = None,
                 bearing_deg: float = 20.0) -> None:
        right = left.mirror() if right is None else right
        super().__init__([GaitPolicy(straight, params, dt), GaitPolicy(left, params, dt),
                          GaitPolicy(right, params, dt)], params)
        names = list(observation_names)
        self._ifwd = names.index("waypoint_forward")
        self._ileft = names.index("waypoint_left")
        self._bends = _bend_columns(names, params.n_segments)
        self.bearing = _angle_deg("bearing_deg", bearing_deg)

    def waypoint_bearing(self, obs: np.ndarray) -> np.ndarray:
        """Direction of the current waypoint from the plates' mean heading (rad, > 0 left)."""
        bearing = np.arctan2(obs[:, self._ileft], obs[:, self._ifwd])
        return _wrap(bearing + _head_minus_body_heading(obs, self._bends))

    def choose(self, obs: np.ndarray, current: np.ndarray) -> np.ndarray:
        bearing = self.waypoint_bearing(obs)
        straight = (current == 0) | (current == self.NO_GAIT)
        turning = np.where(straight, np.abs(bearing) > self.bearing,
                           np.abs(bearing) > 0.5 * self.bearing)
        return np.where(turning, np.where(bearing > 0, 1, 2), 0)


#: Goal columns of Straight (goal direction minus head heading, lateral offset in body lengths).
_AXIS_COLUMNS = ("goal_heading_error_sin", "goal_heading_error_cos", "lateral_offset")


class HeadingFeedbackController:
    """A straight gait with heading feedback (Straight-v0 and its variants): the gait runs
    open loop and one side's strokes are shortened to steer back onto the goal axis.

    Steering error (rad, > 0: steer left): ``e = (goal direction - mean plate heading) -
    atan(offset / lookahead)``, the offset the centre of mass's distance left of the
    goal axis (pure pursuit of the axis point ``lookahead`` ahead). The steering command
    ``c = clip(gain e, -1, 1)`` shortens the strokes of the side away from the turn:
    for ``c > 0`` (turn left) every right actuator's command ``u`` becomes
    ``u + c (1 - u)`` (toward relaxed), for ``c < 0`` every left one's: the body then
    bends toward the side that still contracts fully, and the anchors walk it round.
    A sound robot on the axis gets ``c = 0`` and plays the gait unchanged.

    Parameters
    ----------
    gait : the straight gait. params, dt : the robot and control period (s).
    observation_names : the environment's column names (``env.unwrapped.observation_names``).
    gain : steering command per radian of error, > 0. lookahead_bl : the pursuit
        distance, body lengths, > 0.
    """

    def __init__(self, gait: Gait, params: RobotParams, dt: float,
                 observation_names: Sequence[str], gain: float = 4.0,
                 lookahead_bl: float = 2.0) -> None:
        self.gait_policy = GaitPolicy(gait, params, dt)
        self.params = params
        names = list(observation_names)
        if not all(c in names for c in _AXIS_COLUMNS):
            raise ValueError(f"observation_names lacks {list(_AXIS_COLUMNS)} (a Straight task)")
        self._isin, self._icos, self._ioff = (names.index(c) for c in _AXIS_COLUMNS)
        self._bends = _bend_columns(names, params.n_segments)
        self.gain = positive("gain", gain)
        self.lookahead = positive("lookahead_bl", lookahead_bl)

    def steering(self, obs: np.ndarray) -> np.ndarray:
        """The steering command ``c`` in [-1, 1] (> 0: left), (N,)."""
        err = np.arctan2(obs[:, self._isin], obs[:, self._icos]).astype(np.float64)
        err = _wrap(err + _head_minus_body_heading(obs, self._bends))  # the body's heading
        err -= np.arctan(obs[:, self._ioff].astype(np.float64) / self.lookahead)
        return np.clip(self.gain * err, -1.0, 1.0)

    def predict(self, observation: np.ndarray, state: np.ndarray | None = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, np.ndarray]:
        obs, single = _batch(observation)
        clock = _clock(state, episode_start, len(obs))
        act = self.gait_policy.actions_at(clock).astype(np.float64)
        c = self.steering(obs)[:, None]
        left, right = act[:, 0::2], act[:, 1::2]
        act[:, 1::2] = np.where(c > 0, right + c * (1.0 - right), right)
        act[:, 0::2] = np.where(c < 0, left - c * (1.0 - left), left)
        act = act.astype(np.float32)
        return (act[0] if single else act), clock + 1


def actuator_columns(observation_names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """The indices of the newest frame's actuator length (``length_*``) and rate (``rate_*``)
    columns of an observation (with ``observation_history``, older frames end in ``_prevK``);
    ``ValueError`` unless there are as many of each, and some."""
    names = list(observation_names)
    lengths = np.array([i for i, c in enumerate(names) if re.fullmatch(r"length_[ab]\d+", c)])
    rates = np.array([i for i, c in enumerate(names) if re.fullmatch(r"rate_[ab]\d+", c)])
    if len(lengths) == 0 or len(lengths) != len(rates):
        raise ValueError("observation_names must name as many length_* as rate_* columns "
                         "(an earthworm_gym observation)")
    return lengths, rates


class StrokeCompleteController:
    """The stroke-complete rule, a closed-loop gait without a clock: every actuator gets
    the same command; while the actuators contract (their mean observed rate < 0) they go
    on until every one is within ``lo`` of the stroke of its contracted length, then relax;
    while they relax, until every one is within ``hi`` of its relaxed length, then
    contract; at rest they go the other way (contract from the relaxed half). It reads only
    the actuator lengths and rates of the observation, so it is memoryless, and on flat
    ground it plays the 0.8 s square wave of every segment together, the best
    hand-designed straight gait, for thresholds from 0.1 to 0.25 (on the 0.1 s control
    grid; ``benchmarks/straight_ceiling.py --feedback``).

    Parameters
    ----------
    observation_names : the environment's column names (``env.unwrapped.observation_names``;
        its ``length_*`` and ``rate_*`` columns are read).
    lo, hi : the fractions of the stroke left when the actuators reverse, contracting and
        relaxing, in (0, 1).
    """

    def __init__(self, observation_names: Sequence[str], lo: float = 0.25,
                 hi: float = 0.25) -> None:
        self._lengths, self._rates = actuator_columns(observation_names)
        self.lo, self.hi = self.check_thresholds(lo, hi)

    @staticmethod
    def check_thresholds(lo: Any, hi: Any) -> tuple[float, float]:
        """``(lo, hi)`` as floats, or ``ValueError`` naming the one outside (0, 1)."""
        out = []
        for name, value in (("lo", lo), ("hi", hi)):
            v = finite_real(name, value)
            if not 0.0 < v < 1.0:
                raise ValueError(f"{name} = {value!r}: must be a fraction of the stroke in (0, 1)")
            out.append(v)
        return out[0], out[1]

    def actions(self, obs: np.ndarray) -> np.ndarray:
        """Actions (N, 2n) float32 in {-1, +1} for observations (N, D)."""
        s = obs[:, self._lengths]
        rate = obs[:, self._rates].mean(axis=1)
        relax = np.where(s.max(axis=1) <= -1.0 + 2.0 * self.lo, 1.0, -1.0)    # was contracting
        contract = np.where(s.min(axis=1) >= 1.0 - 2.0 * self.hi, -1.0, 1.0)  # was relaxing
        at_rest = np.where(s.mean(axis=1) > 0.0, -1.0, 1.0)
        command = np.where(rate < 0.0, relax, np.where(rate > 0.0, contract, at_rest))
        return np.repeat(command[:, None], len(self._lengths), axis=1).astype(np.float32)

    def predict(self, observation: np.ndarray, state: np.ndarray | None = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, None]:
        obs, single = _batch(observation)
        act = self.actions(obs)
        return (act[0] if single else act), None


#: The command controller's gait library (written by ``benchmarks/command_gaits.py --write``).
COMMAND_LIBRARY_PATH = Path(__file__).resolve().parent / "data" / "command_gaits.json"

@dataclasses.dataclass(frozen=True)
class LibraryGait:
    """One gait of :class:`CommandController`'s library: the gait, its measured forward
    speed of the body (m/s) and yaw rate of the body (rad/s) in steady state (Command-v0's
    definitions), its friction power (W) and a label."""

    gait: Gait
    forward_speed: float
    yaw_rate: float
    power: float = math.nan
    label: str = ""


def command_library(path: str | Path | None = None) -> list[LibraryGait]:
    """The gait library of ``path`` (default :data:`COMMAND_LIBRARY_PATH`: the
    grid-searched and CMA-ES gaits and their slowed versions, measured on the default
    robot; docs/environments.md, "Command-v0")."""
    data = json.loads(Path(COMMAND_LIBRARY_PATH if path is None else path).read_text())
    return [LibraryGait(gait_from_dict(e["gait"]), float(e["forward_speed"]),
                        float(e["yaw_rate"]), float(e.get("power", math.nan)),
                        str(e.get("label", ""))) for e in data["gaits"]]


#: Columns CommandController reads (Command-v0's goal columns).
_COMMAND_COLUMNS = ("command_forward_speed", "command_yaw_rate", "mean_forward_speed",
                    "mean_yaw_rate")


class CommandController:
    """Command-v0 baseline: the library gait nearest the command, corrected by feedback
    on the measured speeds.

    The library (:func:`command_library`) holds gaits with their measured steady-state
    forward speed ``v_g`` and yaw rate ``w_g`` of the body. Each step the controller forms
    a reference ``(v_ref, w_ref) = (v_c + k_v I_v, w_c + k_w I_w)`` from the command
    ``(v_c, w_c)`` and the integrals ``I = integral (command - measured) dt`` of the
    errors of the window-averaged speeds Command-v0 observes (``mean_forward_speed``,
    ``mean_yaw_rate``), and :meth:`lookup` picks the gait nearest it in
    ``((v - v_g) / v_scale)^2 + ((w - w_g) / w_scale)^2`` (the scales: the library's
    fastest speed and yaw rate). The integral of the yaw-rate error is the heading lag
    behind the commanded heading, so its feedback steers the heading as
    :class:`TurnController` does. The integrals restart at every command change and
    integrate only once ``settle_s`` has passed since it (the measured means lag the gait
    by the averaging window); each correction is clipped to ``max_correction`` of its
    scale. A zero command relaxes the robot (friction holds it still).

    As the other controllers, a gait runs to the end of its period before another takes
    over; relaxing may interrupt it. ``state`` is ``(7, N)`` float64 per env: gait clock,
    choice (-1 relaxed), steps since the command changed, ``I_v``, ``I_w``, and the last
    command.

    Parameters
    ----------
    params, dt : the robot and the control period (s). observation_names : the
    environment's columns (those of Command-v0). library : the gaits (default: the
    package's library). speed_gain, yaw_rate_gain : ``k_v``, ``k_w`` (1/s). settle_s :
    s. max_correction : fraction of the scales.
    """

    RELAXED = -1
    NO_GAIT = -2

    def __init__(self, params: RobotParams, dt: float, observation_names: Sequence[str],
                 library: Sequence[LibraryGait] | None = None, speed_gain: float = 0.3,
                 yaw_rate_gain: float = 0.3, settle_s: float = 4.8,
                 max_correction: float = 0.25) -> None:
        self.params, self.dt = params, positive("dt", dt)
        self.library = list(command_library() if library is None else library)
        if not self.library:
            raise ValueError("library: needs at least one gait")
        names = list(observation_names)
        missing = [c for c in _COMMAND_COLUMNS if c not in names]
        if missing:
            raise ValueError(f"observation_names lacks {missing} (Command-v0's goal columns)")
        self._cols = [names.index(c) for c in _COMMAND_COLUMNS]
        self.policies = [GaitPolicy(g.gait, params, self.dt) for g in self.library]
        self._period_steps = np.array([p.period_steps for p in self.policies], dtype=np.int64)
        self.speeds = np.array([g.forward_speed for g in self.library])
        self.yaw_rates = np.array([g.yaw_rate for g in self.library])
        self.speed_scale = max(float(np.max(np.abs(self.speeds))), 1e-12)
        self.yaw_rate_scale = max(float(np.max(np.abs(self.yaw_rates))), 1e-12)
        self.speed_gain = non_negative("speed_gain", speed_gain)
        self.yaw_rate_gain = non_negative("yaw_rate_gain", yaw_rate_gain)
        self.settle_steps = round(non_negative("settle_s", settle_s) / self.dt)
        self.max_correction = non_negative("max_correction", max_correction)

    def lookup(self, speed: Any, yaw_rate: Any) -> np.ndarray:
        """Indices (N,) of the library gaits nearest the commands ``speed`` (m/s) and
        ``yaw_rate`` (rad/s) (arrays (N,) or scalars; the first of equally near ones)."""
        v = np.atleast_1d(np.asarray(speed, dtype=np.float64))
        w = np.atleast_1d(np.asarray(yaw_rate, dtype=np.float64))
        d = ((v[:, None] - self.speeds[None, :]) / self.speed_scale) ** 2 + \
            ((w[:, None] - self.yaw_rates[None, :]) / self.yaw_rate_scale) ** 2
        return np.argmin(d, axis=1)

    def _correction(self, integral: np.ndarray, gain: float, scale: float) -> np.ndarray:
        limit = self.max_correction * scale
        return np.clip(gain * integral, -limit, limit)

    def predict(self, observation: np.ndarray, state: np.ndarray | None = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, np.ndarray]:
        obs, single = _batch(observation)
        n = len(obs)
        if state is None:
            st = np.zeros((7, n))
            st[1] = self.NO_GAIT
            st[5:] = np.nan
        else:
            st = np.array(state, dtype=np.float64).reshape(7, -1)
            if st.shape != (7, n):
                raise ValueError(f"state must have shape (7, {n}), got {np.shape(state)}")
        if episode_start is not None:
            mask = np.asarray(episode_start, dtype=bool).reshape(n)
            st[:, mask] = 0.0
            st[1, mask] = self.NO_GAIT
            st[5:, mask] = np.nan
        length = self.params.body_length
        o = obs.astype(np.float64)
        cmd_v, cmd_w = o[:, self._cols[0]] * length, o[:, self._cols[1]]
        mean_v, mean_w = o[:, self._cols[2]] * length, o[:, self._cols[3]]
        changed = ~((cmd_v == st[5]) & (cmd_w == st[6]))
        st[2:5, changed] = 0.0
        st[5], st[6] = cmd_v, cmd_w
        settled = st[2] >= self.settle_steps
        st[3] += np.where(settled, self.dt * (cmd_v - mean_v), 0.0)
        st[4] += np.where(settled, self.dt * (cmd_w - mean_w), 0.0)
        # anti-windup: the integrals stop where their corrections are clipped
        for row, gain, scale in ((3, self.speed_gain, self.speed_scale),
                                 (4, self.yaw_rate_gain, self.yaw_rate_scale)):
            if gain > 0:
                limit = self.max_correction * scale / gain
                st[row] = np.clip(st[row], -limit, limit)
        v_ref = np.maximum(0.0, cmd_v + self._correction(st[3], self.speed_gain,
                                                          self.speed_scale))
        w_ref = cmd_w + self._correction(st[4], self.yaw_rate_gain, self.yaw_rate_scale)
        proposed = np.where((cmd_v == 0.0) & (cmd_w == 0.0), self.RELAXED,
                            self.lookup(v_ref, w_ref))
        current = st[1].astype(np.int64)
        clock = st[0].astype(np.int64)
        running = current >= 0
        mid_period = running & (clock % self._period_steps[np.where(running, current, 0)] != 0)
        choice = np.where(mid_period & (proposed != self.RELAXED), current, proposed)
        clock[choice != current] = 0
        act = np.ones((n, 2 * self.params.n_segments), dtype=np.float32)  # relaxed
        for g in np.unique(choice[choice >= 0]):
            rows = choice == g
            act[rows] = self.policies[g].actions_at(clock[rows])
        st[0] = clock + 1
        st[1] = choice
        st[2] += 1
        return (act[0] if single else act), st


def preset_policy(name: str, params: RobotParams, dt: float) -> GaitPolicy:
    """A :class:`GaitPolicy` of a preset gait (rectilinear, circular_left, ...)."""
    return GaitPolicy(preset(name, params), params, dt)
