"""Command: follow a commanded forward speed and yaw rate of the body that changes during
the episode (the joystick tasks of legged-robot benchmarks, for a crawler).

The body's velocity is measured as the plates' mean heading ``theta_bar`` (Turn-v1's body
heading, :func:`~earthworm_gym.envs.turn.body_heading_batch`) and the centre of mass
``c``: per step, the forward speed ``v_t = (c_t - c_{t-1}) . u(m_t) / dt`` along the mean
heading at the step's middle, ``m_t = (theta_bar_{t-1} + theta_bar_t) / 2``, and the yaw
rate ``w_t = (theta_bar_t - theta_bar_{t-1}) / dt`` (:func:`body_step_velocities`, the
same formulas on a recorded trajectory). The task scores their means over the last
``window_s`` seconds (a ring buffer; the robot was at rest, under a zero command, before
the episode), so that a gait's oscillation within its period averages out, against the
command's mean over the same steps (the target), so that the window's own lag is not
charged to the robot.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numba import njit

from ..checks import finite_real, non_negative, one_of, positive, real_in
from ..params import P_GRAVITY, P_MASS, P_XI_N, P_XI_TN, P_XI_TP, RobotParams
from .base import COMMON_DOC, EarthwormEnv
from .core import RobotBatch, Task

__all__ = ["COMMAND_REGION", "DRIFT_COLUMNS", "ENERGY_COSTS", "INTEGRAL_COLUMNS", "MAX_EPISODE_STEPS",
           "WINDOW_S", "CommandEnv", "CommandTask",
           "body_step_velocities", "command_refresh", "command_step", "in_region"]

#: Registered time limit: 600 steps = 60 s at dt = 0.1 s.
MAX_EPISODE_STEPS = 600
#: Averaging window of the measured speeds (s): one period of the slowest gaits of the
#: command controller's library (2.4 s), three of the fastest straight gait (0.8 s), six
#: of the fastest turning gaits (0.4 s); every library gait's period divides it
#: (docs/environments.md, "Command-v0").
WINDOW_S = 2.4
#: What ``reward_energy`` charges (``energy_cost``): the step's friction energy, or its part
#: above the floor ``xi_min M g`` per metre the centre of mass moves.
ENERGY_COSTS = ("dissipation", "excess")
#: The latest time a schedule entry may take effect (s; a year): later ones would never come
#: and only overflow the step counters.
MAX_SCHEDULE_TIME = 3.15e7
#: The command region's defaults (docs/environments.md, "Command-v0": measured by
#: benchmarks/command_gaits.py): the fastest forward speed (m/s), the fastest yaw rate
#: (rad/s), the smallest turning radius (m) and the forward speed lost per unit of yaw
#: rate at the fast edge (m/rad). A command (v, w) is reachable when ``|w| <= max_yaw_rate``
#: and ``min_turn_radius |w| <= v <= max_forward_speed - speed_per_yaw_rate |w|``.
COMMAND_REGION = {"max_forward_speed": 0.14, "max_yaw_rate": 0.175, "min_turn_radius": 0.3,
                  "speed_per_yaw_rate": 0.4}

#: The goal columns ``error_integral_time`` adds: the leaky integrals of the step's forward
#: speed (/ body length) and yaw rate minus the command in force, body lengths and rad.
INTEGRAL_COLUMNS = (("speed_error_integral", -math.inf, math.inf),
                    ("yaw_rate_error_integral", -math.inf, math.inf))
#: The goal column ``heading_drift_time`` adds (after the error integrals): the leaky
#: integral of the window-mean yaw rate minus its target, rad.
DRIFT_COLUMNS = (("heading_drift", -math.inf, math.inf),)

# episode step at which a robot's command never changes again
_NEVER = np.iinfo(np.int64).max


def body_step_velocities(com_xy: np.ndarray, body_heading: np.ndarray, dt: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Per-step forward speed (m/s) and yaw rate (rad/s) of the body, as Command-v0
    measures them, from ``K`` records ``com_xy`` (K, 2) m and ``body_heading`` (K,) rad
    (the plates' mean heading, unwrapped) ``dt`` s apart: ``(K - 1,)`` each."""
    d = np.diff(np.asarray(com_xy, dtype=np.float64), axis=0)
    heading = np.asarray(body_heading, dtype=np.float64)
    dh = np.diff(heading)
    mid = heading[:-1] + 0.5 * dh
    return (d[:, 0] * np.cos(mid) + d[:, 1] * np.sin(mid)) / dt, dh / dt


def in_region(speed: float, yaw_rate: float, region: Mapping[str, float]) -> bool:
    """Whether the command (``speed`` m/s, ``yaw_rate`` rad/s) lies in ``region``
    (:data:`COMMAND_REGION`'s keys)."""
    w = abs(yaw_rate)
    return (w <= region["max_yaw_rate"] and region["min_turn_radius"] * w <= speed
            <= region["max_forward_speed"] - region["speed_per_yaw_rate"] * w)


@njit(cache=True, error_model="numpy", inline="always")
def _body_heading(head_heading: float, beta_row) -> float:
    total = 0.0
    for k in range(beta_row.shape[0]):
        total += beta_row[k]
    return head_heading + total / beta_row.shape[0]


@njit(cache=True, error_model="numpy", inline="always")
def _with_integrals(goal_columns: int) -> bool:
    """Whether a goal of this width holds the error integrals: 6 columns, + 2 with the
    error integrals (8 or 9), + 1 with the heading drift (7 or 9)."""
    return goal_columns >= 8


@njit(cache=True, error_model="numpy", inline="always")
def _with_drift(goal_columns: int) -> bool:
    """Whether a goal of this width holds the heading drift (its last column)."""
    return goal_columns == 7 or goal_columns == 9


@njit(cache=True, error_model="numpy", inline="always")
def _goal_and_info(i, command, mean, step_v, heading, changes, integral, drift,
                   inv_body_length, goal, info) -> None:
    goal[i, 0] = command[i, 0] * inv_body_length
    goal[i, 1] = command[i, 1]
    goal[i, 2] = mean[i, 0] * inv_body_length
    goal[i, 3] = mean[i, 1]
    goal[i, 4] = mean[i, 2] * inv_body_length
    goal[i, 5] = mean[i, 3]
    m = goal.shape[1]
    if _with_integrals(m):  # with error_integral_time: the error integrals observed
        goal[i, 6] = integral[i, 0] * inv_body_length
        goal[i, 7] = integral[i, 1]
    if _with_drift(m):  # with heading_drift_time: the heading drift, last
        goal[i, m - 1] = drift[i]
    info[i, 0] = command[i, 0]
    info[i, 1] = command[i, 1]
    info[i, 2] = mean[i, 0]
    info[i, 3] = mean[i, 1]
    info[i, 4] = mean[i, 2]
    info[i, 5] = mean[i, 3]
    info[i, 6] = step_v[i, 0]
    info[i, 7] = step_v[i, 1]
    info[i, 8] = heading[i]
    info[i, 9] = changes[i]


@njit(cache=True, error_model="numpy")
def command_step(body, head, beta, dissipation, phys, prev_xy, heading, window, window_pos,
                 mean, step_v, command, changes, integral, drift, constants, terms, terminated,
                 goal, info) -> None:
    """One step of B robots' Command task (arrays as the attributes of ``CommandTask``).

    ``constants`` (12,): ``1 / dt``, the speed term's weight and sigma, the yaw-rate
    term's weight and sigma, ``-energy_cost_weight / (total weight * body length)``,
    ``1 / body_length``, the error integrals' decay per step ``exp(-dt / tau)``, the
    heading drift's decay per step, the drift term's weight and sigma, and the number of
    plates with ``energy_cost = "excess"`` (0: the whole dissipation is charged), which
    then subtracts each robot's friction floor ``xi_min M g`` (N, from its row of ``phys``
    (B, N_PARAMS): its own coefficients and mass where they are randomised) per metre the
    centre of mass moves. Per
    robot: the step's body velocities (``step_v`` (B, 2)) and the command in force during
    the step (``command`` (B, 2)) go into the ring buffer ``window`` (B, W, 4) at
    ``window_pos``; ``mean`` (B, 4) is the buffer's mean: the measured speeds, then the
    target (the command's mean over the same steps); ``integral`` (B, 2) the leaky
    integrals of the step velocities minus the command (m, rad); ``drift`` (B,) the
    leaky integral of the window-mean yaw rate minus its target (rad), each updated only
    where the goal observes it; ``terms`` (B, 3),
    or (B, 4) with the drift term: speed tracking, yaw-rate tracking (measured against
    target), energy, heading drift. Writes ``terminated`` (never), the goal columns (6,
    + 2 with the integrals, + 1 with the drift) and the info values.
    """
    with_integrals = _with_integrals(goal.shape[1])
    with_drift = _with_drift(goal.shape[1])
    if terms.shape[1] != (4 if with_drift else 3) or goal.shape[1] < 6 \
            or goal.shape[1] > 9 or info.shape[1] != 10 or window.shape[2] != 4 \
            or mean.shape[1] != 4 or integral.shape[1] != 2 or constants.shape[0] != 12 \
            or drift.shape[0] != body.shape[0]:
        raise ValueError("command_step: terms (B, 3), or (B, 4) with the drift column, goal "
                         "(B, 6 to 9: 7 or 9 with it), info (B, 10), window (B, W, 4), mean "
                         "(B, 4), integral (B, 2), drift (B,) and constants (12,) expected")
    inv_dt = constants[0]
    w_v, s_v, w_w, s_w, energy, inv_bl = (constants[1], constants[2], constants[3],
                                          constants[4], constants[5], constants[6])
    decay, dt = constants[7], 1.0 / constants[0]
    drift_decay, w_d, s_d, plates = constants[8], constants[9], constants[10], constants[11]
    size = window.shape[1]
    for i in range(body.shape[0]):
        theta = _body_heading(head[i, 2], beta[i])
        dtheta = theta - heading[i]
        mid = heading[i] + 0.5 * dtheta
        dx = body[i, 0] - prev_xy[i, 0]
        dy = body[i, 1] - prev_xy[i, 1]
        step_v[i, 0] = (dx * math.cos(mid) + dy * math.sin(mid)) * inv_dt
        step_v[i, 1] = dtheta * inv_dt
        heading[i] = theta
        prev_xy[i, 0] = body[i, 0]
        prev_xy[i, 1] = body[i, 1]
        p = window_pos[i]
        window[i, p, 0] = step_v[i, 0]
        window[i, p, 1] = step_v[i, 1]
        window[i, p, 2] = command[i, 0]
        window[i, p, 3] = command[i, 1]
        window_pos[i] = (p + 1) % size
        for c in range(4):
            total = 0.0
            for k in range(size):
                total += window[i, k, c]
            mean[i, c] = total / size
        ev = mean[i, 0] - mean[i, 2]
        ew = mean[i, 1] - mean[i, 3]
        terms[i, 0] = w_v * math.exp(-ev * ev / s_v)
        terms[i, 1] = w_w * math.exp(-ew * ew / s_w)
        charged = dissipation[i]
        if plates > 0.0:  # energy_cost "excess": the work above the floor of this motion
            xi_min = min(phys[i, P_XI_TP], phys[i, P_XI_TN], phys[i, P_XI_N])
            floor = xi_min * (plates * phys[i, P_MASS] * phys[i, P_GRAVITY])  # N
            charged = max(0.0, charged - floor * math.sqrt(dx * dx + dy * dy))
        terms[i, 2] = energy * charged
        terminated[i] = False
        if with_integrals:  # with error_integral_time
            integral[i, 0] = decay * integral[i, 0] + dt * (step_v[i, 0] - command[i, 0])
            integral[i, 1] = decay * integral[i, 1] + dt * (step_v[i, 1] - command[i, 1])
        if with_drift:  # with heading_drift_time
            drift[i] = drift_decay * drift[i] + dt * ew
            terms[i, 3] = w_d * math.exp(-drift[i] * drift[i] / s_d)
        _goal_and_info(i, command, mean, step_v, heading, changes, integral, drift, inv_bl,
                       goal, info)


@njit(cache=True, error_model="numpy")
def command_refresh(rows, reset, body, head, beta, prev_xy, heading, window, window_pos,
                    mean, step_v, command, changes, integral, drift, inv_body_length, goal,
                    info) -> None:
    """Goal columns and info values of robots ``rows``; with ``reset``, first their
    measurement state at rest (the window, the error integrals and the heading drift
    zeroed, the pose taken as the previous one)."""
    for i in rows:
        if reset:
            heading[i] = _body_heading(head[i, 2], beta[i])
            prev_xy[i, 0] = body[i, 0]
            prev_xy[i, 1] = body[i, 1]
            window[i] = 0.0
            window_pos[i] = 0
            mean[i] = 0.0
            step_v[i] = 0.0
            integral[i] = 0.0
            drift[i] = 0.0
        _goal_and_info(i, command, mean, step_v, heading, changes, integral, drift,
                       inv_body_length, goal, info)


class CommandTask(Task):
    """Goal: a commanded forward speed and yaw rate of the body, changing during the
    episode (see :class:`CommandEnv` for the draws, the schedules and the reward).

    Per robot: ``command`` (B, 2) the command in force (m/s, rad/s), ``next_change``
    (B,) the episode step at which it changes next, the schedule of a scheduled robot
    (``schedule`` (B, S, 3): step, speed, yaw rate; ``schedule_len``, ``schedule_next``)
    or random draws (``scheduled`` False), and the measurement state (the ring buffer of
    the last ``window_steps`` steps' body velocities and commands). The step is the Numba kernel
    :func:`command_step`; the draws at a command change run in Python, robot by robot.
    """

    obs_columns = (
        ("command_forward_speed", 0.0, math.inf),
        ("command_yaw_rate", -math.inf, math.inf),
        ("mean_forward_speed", -math.inf, math.inf),
        ("mean_yaw_rate", -math.inf, math.inf),
        ("target_forward_speed", 0.0, math.inf),
        ("target_yaw_rate", -math.inf, math.inf),
    )
    reward_terms = ("reward_speed", "reward_yaw_rate", "reward_energy")
    info_columns = (("command_forward_speed", float), ("command_yaw_rate", float),
                    ("mean_forward_speed", float), ("mean_yaw_rate", float),
                    ("target_forward_speed", float), ("target_yaw_rate", float),
                    ("body_forward_speed", float), ("body_yaw_rate", float),
                    ("body_heading", float), ("command_changes", int))
    reset_options = ("command", "schedule")
    # the commands' yaw rates are drawn symmetric about zero: a mirrored episode is as likely
    obs_mirror_signs = {"command_forward_speed": 1.0, "command_yaw_rate": -1.0,
                        "mean_forward_speed": 1.0, "mean_yaw_rate": -1.0,
                        "target_forward_speed": 1.0, "target_yaw_rate": -1.0,
                        "speed_error_integral": 1.0, "yaw_rate_error_integral": -1.0,
                        "heading_drift": -1.0}
    state_fields = ("command", "next_change", "changes", "scheduled", "schedule", "schedule_len",
                    "schedule_next", "_rngs", "_prev_xy", "_heading", "_window", "_window_pos",
                    "_mean", "_step_v", "_integral", "_drift")
    variable_length_fields = ("schedule",)  # as long as the batch's longest (grown on restore)

    def __init__(self, num_robots: int, params: RobotParams, dt: float, *,
                 max_forward_speed: float = COMMAND_REGION["max_forward_speed"],
                 max_yaw_rate: float = COMMAND_REGION["max_yaw_rate"],
                 min_turn_radius: float = COMMAND_REGION["min_turn_radius"],
                 speed_per_yaw_rate: float = COMMAND_REGION["speed_per_yaw_rate"],
                 mean_command_interval: float = 5.0,
                 zero_command_prob: float = 0.1,
                 turn_command_prob: float = 0.1,
                 straight_command_prob: float = 0.1,
                 window_s: float = WINDOW_S,
                 speed_reward_weight: float = 1.0,
                 speed_sigma: float = 1e-3,
                 yaw_rate_reward_weight: float = 0.5,
                 yaw_rate_sigma: float = 2.5e-3,
                 energy_cost_weight: float = 10.0,
                 energy_cost: str = "dissipation",
                 error_integral_time: float | None = None,
                 heading_drift_time: float | None = None,
                 heading_drift_reward_weight: float = 0.5,
                 heading_drift_sigma: float = 1e-3) -> None:
        self.error_integral_time = (None if error_integral_time is None else
                                    positive("error_integral_time", error_integral_time))
        self.heading_drift_time = (None if heading_drift_time is None else
                                   positive("heading_drift_time", heading_drift_time))
        self.heading_drift_reward_weight = non_negative("heading_drift_reward_weight",
                                                        heading_drift_reward_weight)
        self.heading_drift_sigma = positive("heading_drift_sigma", heading_drift_sigma)
        # the optional columns and term, before Task.__init__ sizes goal_obs
        columns = type(self).obs_columns
        if self.error_integral_time is not None:
            columns = (*columns, *INTEGRAL_COLUMNS)
        if self.heading_drift_time is not None:
            columns = (*columns, *DRIFT_COLUMNS)
            self.reward_terms = (*type(self).reward_terms, "reward_heading_drift")
        self.obs_columns = columns
        super().__init__(num_robots, params, dt)
        self.max_forward_speed = positive("max_forward_speed", max_forward_speed)
        self.max_yaw_rate = positive("max_yaw_rate", max_yaw_rate)
        self.min_turn_radius = non_negative("min_turn_radius", min_turn_radius)
        self.speed_per_yaw_rate = non_negative("speed_per_yaw_rate", speed_per_yaw_rate)
        if (self.min_turn_radius + self.speed_per_yaw_rate) * self.max_yaw_rate \
                > self.max_forward_speed:
            raise ValueError(
                f"(min_turn_radius + speed_per_yaw_rate) * max_yaw_rate = "
                f"{(self.min_turn_radius + self.speed_per_yaw_rate) * self.max_yaw_rate!r}: "
                f"must be <= max_forward_speed = {self.max_forward_speed!r} (else no command "
                "reaches max_yaw_rate)")
        self.mean_command_interval = positive("mean_command_interval", mean_command_interval)
        self.zero_command_prob = real_in("zero_command_prob", zero_command_prob, 0.0, 1.0)
        self.turn_command_prob = real_in("turn_command_prob", turn_command_prob, 0.0, 1.0)
        self.straight_command_prob = real_in("straight_command_prob", straight_command_prob,
                                             0.0, 1.0)
        shares = self.zero_command_prob + self.turn_command_prob + self.straight_command_prob
        if shares > 1.0:
            raise ValueError(f"zero_command_prob + turn_command_prob + straight_command_prob "
                             f"= {shares!r}: must be <= 1")
        self.window_s = positive("window_s", window_s)
        self.window_steps = max(1, round(self.window_s / self.dt))
        self.speed_reward_weight = non_negative("speed_reward_weight", speed_reward_weight)
        self.speed_sigma = positive("speed_sigma", speed_sigma)
        self.yaw_rate_reward_weight = non_negative("yaw_rate_reward_weight",
                                                   yaw_rate_reward_weight)
        self.yaw_rate_sigma = positive("yaw_rate_sigma", yaw_rate_sigma)
        self.energy_cost_weight = non_negative("energy_cost_weight", energy_cost_weight)
        self.energy_cost = one_of("energy_cost", energy_cost, ENERGY_COSTS)
        self.region = {"max_forward_speed": self.max_forward_speed,
                       "max_yaw_rate": self.max_yaw_rate,
                       "min_turn_radius": self.min_turn_radius,
                       "speed_per_yaw_rate": self.speed_per_yaw_rate}
        B = self.num_robots
        self.command = np.zeros((B, 2))
        self.next_change = np.full(B, _NEVER, dtype=np.int64)
        self.changes = np.zeros(B, dtype=np.int64)
        self.scheduled = np.zeros(B, dtype=bool)
        self.schedule = np.zeros((B, 1, 3))
        self.schedule_len = np.zeros(B, dtype=np.int64)
        self.schedule_next = np.zeros(B, dtype=np.int64)
        self._rngs: list[np.random.Generator | None] = [None] * B  # the episodes' commands
        self._prev_xy = np.zeros((B, 2))
        self._heading = np.zeros(B)
        self._window = np.zeros((B, self.window_steps, 4))
        self._window_pos = np.zeros(B, dtype=np.int64)
        self._mean = np.zeros((B, 4))
        self._step_v = np.zeros((B, 2))
        self._integral = np.zeros((B, 2))
        self._drift = np.zeros(B)
        weight = params.total_mass * params.gravity
        decay = (0.0 if self.error_integral_time is None
                 else math.exp(-self.dt / self.error_integral_time))
        drift_decay = (0.0 if self.heading_drift_time is None
                       else math.exp(-self.dt / self.heading_drift_time))
        self._constants = np.array([
            1.0 / self.dt, self.speed_reward_weight, self.speed_sigma,
            self.yaw_rate_reward_weight, self.yaw_rate_sigma,
            -self.energy_cost_weight / (weight * self.body_length), 1.0 / self.body_length,
            decay, drift_decay, self.heading_drift_reward_weight, self.heading_drift_sigma,
            float(params.n_plates) if energy_cost == "excess" else 0.0])

    # ----------------------------------------------------------------- commands
    def _check_command(self, key: str, speed: Any, yaw_rate: Any) -> tuple[float, float]:
        v = finite_real(f"{key} forward speed", speed)
        w = finite_real(f"{key} yaw rate", yaw_rate)
        if not 0.0 <= v <= self.max_forward_speed:
            raise ValueError(f"{key}: forward speed = {v!r} m/s: must be in "
                             f"[0, max_forward_speed = {self.max_forward_speed!r}]")
        if not abs(w) <= self.max_yaw_rate:
            raise ValueError(f"{key}: yaw rate = {w!r} rad/s: must be in "
                             f"[-max_yaw_rate, max_yaw_rate] = [{-self.max_yaw_rate!r}, "
                             f"{self.max_yaw_rate!r}]")
        return v, w

    @staticmethod
    def _schedule_entries(value: Any) -> list[tuple[Any, ...]]:
        """``options['schedule']`` as a list of tuples (each entry read once)."""
        try:
            return [tuple(e) for e in value]
        except TypeError:
            raise ValueError(f"options['schedule'] = {value!r}: must be a list of (time s, "
                             "forward speed m/s, yaw rate rad/s)") from None

    def _schedule_from(self, options: Mapping[str, Any] | None) -> np.ndarray | None:
        """``options``' command or schedule as ``(S, 3)`` rows (step, speed, yaw rate), or
        None (random draws)."""
        if not options:
            return None
        if "command" in options and "schedule" in options:
            raise ValueError("reset options 'command' and 'schedule': give one, not both")
        if "command" in options:
            value = options["command"]
            if not isinstance(value, Sequence) and not isinstance(value, np.ndarray) or \
                    len(value) != 2:
                raise ValueError(f"options['command'] = {value!r}: must be (forward speed m/s, "
                                 "yaw rate rad/s)")
            return np.array([[0.0, *self._check_command("options['command']", *value)]])
        entries = self._schedule_entries(options["schedule"])
        if not entries:
            raise ValueError("options['schedule']: must have at least one entry")
        rows = []
        for j, entry in enumerate(entries):
            key = f"options['schedule'][{j}]"
            if len(entry) != 3:
                raise ValueError(f"{key} = {entry!r}: must be (time s, forward speed m/s, "
                                 "yaw rate rad/s)")
            t = finite_real(f"{key} time", entry[0])
            if t > MAX_SCHEDULE_TIME:
                raise ValueError(f"{key}: time = {t!r} s: must be at most {MAX_SCHEDULE_TIME} s "
                                 "(a year)")
            step = round(t / self.dt)
            if j == 0 and step != 0:
                raise ValueError(f"{key}: time = {t!r} s: the first entry must be at time 0")
            if j > 0 and step <= rows[-1][0]:
                raise ValueError(f"{key}: time = {t!r} s: must be at least one control step "
                                 f"(dt = {self.dt!r} s) after the previous entry's")
            rows.append((float(step), *self._check_command(key, entry[1], entry[2])))
        return np.array(rows)

    def draw_command(self, rng: np.random.Generator) -> tuple[float, float]:
        """A random command (m/s, rad/s); draws: the kind, then its values (see
        :class:`CommandEnv`, "Starting State")."""
        kind = rng.random()
        v_max, w_max = self.max_forward_speed, self.max_yaw_rate
        if kind < self.zero_command_prob:
            return 0.0, 0.0
        kind -= self.zero_command_prob
        if kind < self.turn_command_prob:
            w = rng.uniform(0.1 * w_max, w_max) * (-1.0 if rng.random() < 0.5 else 1.0)
            return self.min_turn_radius * abs(w), w
        kind -= self.turn_command_prob
        if kind < self.straight_command_prob:
            return rng.uniform(0.0, v_max), 0.0
        while True:  # uniform over the region, by rejection from its bounding box
            v = rng.uniform(0.0, v_max)
            w = rng.uniform(-w_max, w_max)
            if in_region(v, w, self.region):
                return v, w

    def _interval_steps(self, rng: np.random.Generator) -> int:
        return max(1, round(rng.exponential(self.mean_command_interval) / self.dt))

    def _grow_schedule(self, size: int) -> None:
        if size > self.schedule.shape[1]:
            grown = np.zeros((self.num_robots, size, 3))
            grown[:, :self.schedule.shape[1]] = self.schedule
            self.schedule = grown

    def _advance_schedule(self, i: int) -> None:
        """Robot i's next schedule entry comes into force."""
        j = self.schedule_next[i]
        self.command[i] = self.schedule[i, j, 1:]
        self.schedule_next[i] = j + 1
        self.next_change[i] = int(self.schedule[i, j + 1, 0]) if j + 1 < self.schedule_len[i] \
            else _NEVER

    # ----------------------------------------------------------------- Task API
    def _check_floor(self, robots: RobotBatch) -> None:
        if self.energy_cost == "excess" and robots.plate_friction is not None:
            raise ValueError("energy_cost = 'excess' needs a uniform floor: its friction floor "
                             "xi_min M g per metre is no bound on a friction field (terrain)")

    def check_options(self, robots: RobotBatch, options: Mapping[str, Any]) -> Mapping[str, Any]:
        self._check_floor(robots)
        if "schedule" in options:  # read once: it may be an iterator, of iterators
            options = {**options, "schedule": self._schedule_entries(options["schedule"])}
        self._schedule_from(options)
        return options

    def reset(self, robots: RobotBatch, idx: np.ndarray, options: Mapping[str, Any] | None) -> None:
        """A random command and the step of its change (draws: the seed of the episode's
        command generator; from that generator the interval, then the command), or
        ``options={"command": (v, w)}`` (held all episode) or
        ``options={"schedule": [(t, v, w), ...]}`` (no draws)."""
        self._check_floor(robots)
        rows = self._schedule_from(options)
        for i in idx:
            self.changes[i] = 0
            if rows is not None:
                self._grow_schedule(len(rows))
                self.scheduled[i] = True
                self.schedule[i, :len(rows)] = rows
                self.schedule_len[i] = len(rows)
                self.schedule_next[i] = 0
                self._advance_schedule(i)
                continue
            # the episode's commands come from a generator of their own, seeded from the
            # robot's: a vector environment steps a robot whose episode ended once more
            # before resetting it, and a command drawn then must not shift the robot's draws
            rng = np.random.default_rng(int(robots.rngs[i].integers(2**63 - 1)))
            self._rngs[i] = rng
            self.scheduled[i] = False
            self.next_change[i] = self._interval_steps(rng)
            self.command[i] = self.draw_command(rng)
        command_refresh(idx, True, robots.body, robots.head, robots.beta, self._prev_xy,
                        self._heading, self._window, self._window_pos, self._mean,
                        self._step_v, self.command, self.changes, self._integral,
                        self._drift, self._constants[6], self.goal_obs, self.info_values)

    def step(self, robots: RobotBatch, terms: np.ndarray, terminated: np.ndarray) -> None:
        command_step(robots.body, robots.head, robots.beta, robots.dissipation, robots.phys,
                     self._prev_xy, self._heading, self._window, self._window_pos, self._mean,
                     self._step_v,
                     self.command, self.changes, self._integral, self._drift, self._constants,
                     terms, terminated, self.goal_obs, self.info_values)
        due = np.flatnonzero(robots.steps >= self.next_change)
        if len(due):
            for i in due:
                if self.scheduled[i]:
                    self._advance_schedule(i)
                else:
                    rng = self._rngs[i]
                    self.next_change[i] = robots.steps[i] + self._interval_steps(rng)
                    self.command[i] = self.draw_command(rng)
                self.changes[i] += 1
            command_refresh(due, False, robots.body, robots.head, robots.beta, self._prev_xy,
                            self._heading, self._window, self._window_pos, self._mean,
                            self._step_v, self.command, self.changes, self._integral,
                            self._drift, self._constants[6], self.goal_obs, self.info_values)

    def render_goal(self, robots: RobotBatch, i: int) -> dict[str, Any]:
        v, w = self.command[i]
        mv, mw = self._mean[i, :2]
        return {"velocity": {
            "origin": robots.body[i, 0:2].copy(), "heading": float(self._heading[i]),
            "command": (float(v), float(w)), "measured": (float(mv), float(mw)),
            "label": f"command {1e3 * v:.0f} mm/s {math.degrees(w):+.1f} deg/s   "
                     f"measured {1e3 * mv:.0f} mm/s {math.degrees(mw):+.1f} deg/s"}}


class CommandEnv(EarthwormEnv):
    __doc__ = r"""
    ## Description
    Command following with the planar metameric earthworm-like robot (docs/model.md).
    The robot is driven: it is given a forward speed and a yaw rate of its body, which
    change at random times during the episode, and must move at them. The body's forward
    speed is that of the centre of mass along the plates' mean heading `theta_bar`
    (Turn-v1's body heading), its yaw rate the rate of `theta_bar`; both are measured per
    step and averaged over the last `window_s` seconds (2.4 s: one period of the slowest
    gaits of the hand-designed `CommandController`'s library, several of the faster ones,
    so that a gait's oscillation within its period averages out).

    The commands come from a region the hand-designed gaits reach (measured by
    benchmarks/command_gaits.py; docs/environments.md, "Command-v0"): forward speeds 0 to
    `max_forward_speed`, yaw rates up to `max_yaw_rate` either side, and, since the robot
    cannot turn in place (every gait that turns moves forward, on a radius of at least
    about 0.2 m), `v >= min_turn_radius |w|`; at the fast edge
    `v <= max_forward_speed - speed_per_yaw_rate |w|`.
""" + COMMON_DOC + r"""
    ## Task Observation (indices 5n+3 .. 5n+8, i.e. 33 .. 38 with n = 6)

    | Index | Observation | Range | Unit |
    |---|---|---|---|
    | 5n+3 | `command_forward_speed`: commanded forward speed / body length | [0, Inf) | body lengths/s |
    | 5n+4 | `command_yaw_rate`: commanded yaw rate (> 0: left) | R | rad/s |
    | 5n+5 | `mean_forward_speed`: measured forward speed, window mean / body length | R | body lengths/s |
    | 5n+6 | `mean_yaw_rate`: measured yaw rate, window mean | R | rad/s |
    | 5n+7 | `target_forward_speed`: commanded forward speed, window mean / body length | [0, Inf) | body lengths/s |
    | 5n+8 | `target_yaw_rate`: commanded yaw rate, window mean | R | rad/s |
    | 5n+9 | `speed_error_integral` (with `error_integral_time`): see below / body length | R | body lengths |
    | 5n+10 | `yaw_rate_error_integral` (with `error_integral_time`): see below | R | rad |
    | 5n+9 (5n+11 with the integrals) | `heading_drift` (with `heading_drift_time`): see below | R | rad |

    With `error_integral_time = tau` the robot also observes how far it has fallen behind
    or run ahead of its commands: per step `I <- exp(-dt / tau) I + dt (x_t - x_c)`, with
    `x_t` the step's body forward speed or yaw rate (`body_forward_speed`,
    `body_yaw_rate` in `info`) and `x_c` the command in force during the step, zeroed at
    reset: the distance and the heading the body is ahead of the commanded motion,
    forgetting what lies more than about `tau` seconds back. The window means show a
    policy its present error; a bias too small to cost much reward per step (a slow
    heading drift) adds up in the integral, which a feed-forward policy can then correct
    as a controller's integral feedback does (`CommandController`).

    With `heading_drift_time = tau_d` the robot observes, and is rewarded on, its heading
    drift: per step `D <- exp(-dt / tau_d) D + dt (w_bar - w_t)`, the leaky integral of
    the yaw-rate error the task scores (window mean against target, below), zeroed at
    reset: the heading a persistent yaw-rate bias has turned the body away from its
    command over about the last `tau_d` seconds. Unlike `yaw_rate_error_integral` it does
    not charge the window's lag after a command change (both sides are window means), so
    a policy cannot lower it by overshooting the new command; a bias `b` held tends to
    `b tau_d` (0.3 deg/s: 1.5 degrees at `tau_d` = 5 s; 0.95 degrees after 5 s). The
    drift term's weight and sigma act only with `heading_drift_time`.

    ## Rewards
    `reward = reward_speed + reward_yaw_rate + reward_energy (+ reward_heading_drift) +
    reward_ctrl`, with `v_bar`,
    `w_bar` the window means of the measured speeds after the step and `v_t`, `w_t` the
    target: the window means, over the same steps, of the command in force during each
    step (the one observed before it). The target is what a robot that moved at every
    command from the step it was given would measure: comparing the measured means with
    the command itself would charge every policy for the window's lag after a change (for
    the 20 evaluation schedules, 17.9 mm/s RMS of speed for a robot that tracked each
    command at once) and reward overshooting to make the mean catch up; comparing like
    with like charges only what the robot does.
    - `reward_speed = speed_reward_weight * exp(-(v_bar - v_t)^2 / speed_sigma)` (m/s);
    - `reward_yaw_rate = yaw_rate_reward_weight * exp(-(w_bar - w_t)^2 / yaw_rate_sigma)`
      (rad/s);
    - `reward_energy = -energy_cost_weight * dissipation / (M g L)`, the friction energy of
      the step (J; the actuators' work ends up there) over the robot's weight `M g` times
      its body length `L` (the fastest gait costs about 0.05 a step at the default weight);
      with `energy_cost="excess"`, only the part above the floor that any motion of the
      centre of mass costs: `max(0, dissipation - xi_min M g |delta c|)`, with `delta c`
      the step's displacement of the centre of mass (m) and `xi_min` the smallest friction
      coefficient (a sliding plate dissipates at least `xi_min m g` per metre, so the
      floor is a lower bound of the dissipation: what is charged is the work of plates
      sliding backward, or sideways or forward beyond the centre of mass's own travel,
      without the charge for the travel itself, which grows with speed). The floor is
      each robot's own (its coefficients and mass as randomised); `|delta c|` counts
      travel in any direction, so a body sliding sideways as a whole is charged only
      `xi_n - xi_min` of it. Not with a terrain (a friction field has no such floor);
    - with `heading_drift_time`: `reward_heading_drift = heading_drift_reward_weight *
      exp(-D^2 / heading_drift_sigma)` (rad);
    - `reward_ctrl`, the action-rate cost: see above (`ctrl_cost_weight`).

    A robot at rest under a zero command gets the full tracking reward
    (`speed_reward_weight + yaw_rate_reward_weight`, + `heading_drift_reward_weight` with
    the drift) and no energy cost.

    Task `info` keys: `command_forward_speed` (m/s), `command_yaw_rate` (rad/s),
    `mean_forward_speed` (m/s), `mean_yaw_rate` (rad/s) (the window means),
    `target_forward_speed` (m/s), `target_yaw_rate` (rad/s) (the command's window means),
    `body_forward_speed` (m/s), `body_yaw_rate` (rad/s) (the step's), `body_heading` (rad,
    `theta_bar`, unwrapped), `command_changes` (int, commands changed this episode).

    ## Starting State
    As every task; then the seed of the episode's command generator (one integer from the
    environment's `np_random`), and from that generator a command and its duration, in
    this order: the duration, exponential with mean `mean_command_interval` s (rounded to
    whole steps, at least one); the command's kind, uniform: zero (hold still) with
    probability `zero_command_prob`, a pure turn with `turn_command_prob` (the smallest
    forward speed with the turn: `|w|` uniform in [0.1, 1] `max_yaw_rate`, the side at
    random, `v = min_turn_radius |w|`), straight with `straight_command_prob` (`w = 0`,
    `v` uniform in [0, `max_forward_speed`]), else uniform over the region (by rejection
    from its bounding box). When a command's time is up, the next duration and command are
    drawn the same way (the new command is observed from that step on).

    Reset `options`: `{"command": (v, w)}` holds one command all episode;
    `{"schedule": [(t, v, w), ...]}` (time s from the episode's start, the first at 0, at
    least a step apart, at most a year; m/s; rad/s) switches to each entry at step `round(t / dt)` and
    holds the last one. Either draws nothing; a speed outside [0, `max_forward_speed`] or
    a yaw rate outside [-`max_yaw_rate`, `max_yaw_rate`] raises `ValueError` naming the
    entry and the range (the region's other edges only bound the random draws).

    ## Episode End
    Never terminates. `gym.make("earthworm_gym/Command-v0")` truncates after 600 steps
    (60 s at dt = 0.1 s).

    ## Task Arguments

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `max_forward_speed` | float | `0.14` | fastest commanded forward speed, m/s |
    | `max_yaw_rate` | float | `0.175` | fastest commanded yaw rate, rad/s (10 deg/s) |
    | `min_turn_radius` | float | `0.3` | drawn commands have `v >= min_turn_radius |w|`, m |
    | `speed_per_yaw_rate` | float | `0.4` | drawn commands have `v <= max_forward_speed - (this) |w|`, m/rad |
    | `mean_command_interval` | float | `5.0` | mean time between command changes, s |
    | `zero_command_prob` | float | `0.1` | share of zero commands |
    | `turn_command_prob` | float | `0.1` | share of pure turns |
    | `straight_command_prob` | float | `0.1` | share of straight commands |
    | `window_s` | float | `2.4` | averaging window of the measured speeds, s (rounded to steps) |
    | `speed_reward_weight` | float | `1.0` | weight of `reward_speed` |
    | `speed_sigma` | float | `1e-3` | its sigma, (m/s)^2 |
    | `yaw_rate_reward_weight` | float | `0.5` | weight of `reward_yaw_rate` |
    | `yaw_rate_sigma` | float | `2.5e-3` | its sigma, (rad/s)^2 |
    | `energy_cost_weight` | float | `10.0` | weight of `reward_energy` |
    | `energy_cost` | str | `"dissipation"` | `reward_energy` charges the friction energy, or its `"excess"` |
    | `error_integral_time` | float or None | `None` | observed error integrals' time constant, s |
    | `heading_drift_time` | float or None | `None` | heading drift's time constant, s: observed and rewarded |
    | `heading_drift_reward_weight` | float | `0.5` | weight of `reward_heading_drift` |
    | `heading_drift_sigma` | float | `1e-3` | its sigma, rad^2 (1.8 degrees of drift give exp(-1)) |
    """
    task_class = CommandTask
