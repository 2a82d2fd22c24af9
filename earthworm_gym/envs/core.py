"""Batched robot core shared by the single and the vector environments.

:class:`RobotBatch` owns the plain arrays of ``B`` robots (packed parameter rows,
body states, actuator plans, last actions, per-robot random generators, step
counters, head trails) and a :class:`Task` that holds the goals of the same ``B``
robots. One :meth:`RobotBatch.step` is four Numba calls for the whole batch:
:func:`earthworm_gym.physics.actuator.command_targets` (actions to actuator targets,
after checking they are finite), the physics kernel
:func:`earthworm_gym.physics.dynamics.step_batch` (for one robot its serial twin
``step_serial``, which skips the parallel launch), the task's step kernel (reward terms,
terminations, goal columns, task info) and :func:`earthworm_gym.envs.kernels.assemble`
(observations, rewards, info rows). Python only checks the action's shape and turns the
info rows into the dicts Gymnasium expects.

The single environment (:class:`earthworm_gym.envs.base.EarthwormEnv`) is a
``RobotBatch`` with ``B = 1``; the vector environment
(:class:`earthworm_gym.envs.vector.EarthwormVectorEnv`) is one with
``B = num_envs``. Every per-robot computation is elementwise (or a reduction over one
robot's own row), and the kernels are bit-identical for any batch size, so robot ``i``
of a batch evolves bit for bit like a single robot with the same seed.

Conventions (docs/model.md): ``n`` segments, ``N = n + 1`` plates, plate 1
the head; actuator order ``(a_1, b_1, ..., a_n, b_n)`` (left, right of each segment);
SI units; angles in rad, counter-clockwise positive.
"""

from __future__ import annotations

import abc
import copy
import decimal
import math
import numbers
import re
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from .. import checks
from ..faults import INFO_COLUMNS as FAULT_INFO_COLUMNS
from ..faults import ActuatorFault, fault_from_spec
from ..params import P_INERTIA, P_MASS, P_V_MAX, P_XI_N, P_XI_TN, P_XI_TP, RobotParams
from ..physics.actuator import command_targets
from ..physics.dynamics import (
    STEP_KERNELS,
    finish_deferred,
    make_contact_state,
    observe_batch,
)
from ..physics.terrain import flat_floor, plate_factors
from ..simulate import relaxed_state
from ..terrain import FieldDraw, FrictionField
from .kernels import INFO_POSE, assemble
from .options import EnvOptions, resolve_params

__all__ = [
    "InfoColumn",
    "ObsColumn",
    "RobotBatch",
    "RobotState",
    "Task",
    "check_actions",
    "check_reset_options",
    "nonfinite_action_error",
    "render_fps_for",
    "resolve_params",
    "seeds_for",
    "wrap_angle",
]

#: Observation column: (name, low, high). Bounds are finite only where provable.
ObsColumn = tuple[str, float, float]

#: Sign of each robot column of the observation under the left-right mirror (the reflection
#: of the robot and the world in the body's long axis): lengths and rates swap their a and b
#: actuators (:func:`mirrored_column`) and keep their sign; bends, the head's leftward
#: velocity and yaw rate change sign; the gait clock and the floor's friction factors (the
#: mirrored robot on the mirrored floor feels the same) keep theirs. Pose columns: x and
#: cos(heading) keep, y and sin(heading) change.
ROBOT_MIRROR_SIGNS: Mapping[str, float] = {
    "head_forward_velocity": 1.0, "head_lateral_velocity": -1.0, "yaw_rate": -1.0,
    "clock_sin": 1.0, "clock_cos": 1.0,
    "head_x": 1.0, "head_y": -1.0, "heading_sin": -1.0, "heading_cos": 1.0}
_SIDE_SWAPPED = re.compile(r"^(length|rate)_([ab])(\d+)$")
_PER_INDEX_SIGN = {"bend": -1.0, "floor": 1.0}


def mirrored_column(name: str, task_signs: Mapping[str, float]) -> tuple[str, float]:
    """The column of one observation frame that column ``name`` becomes under the
    left-right mirror, and the sign it takes: ``length_a3`` -> (``length_b3``, 1),
    ``bend_2`` -> (``bend_2``, -1). ``task_signs``: the task's goal columns' signs
    (:attr:`Task.obs_mirror_signs`). A column whose mirror is not declared raises
    ``ValueError`` naming it."""
    side = _SIDE_SWAPPED.match(name)
    if side:
        kind, ab, j = side.groups()
        return f"{kind}_{'b' if ab == 'a' else 'a'}{j}", 1.0
    head, _, index = name.rpartition("_")
    if head in _PER_INDEX_SIGN and index.isdigit():
        return name, _PER_INDEX_SIGN[head]
    sign = ROBOT_MIRROR_SIGNS.get(name, task_signs.get(name))
    if sign is None:
        raise ValueError(f"observation column {name!r}: its left-right mirror is not declared "
                         "(the task's obs_mirror_signs)")
    return name, sign


_FRICTION_COLUMNS = {"xi_tp": P_XI_TP, "xi_tn": P_XI_TN, "xi_n": P_XI_N}

# ----------------------------------------------------------------------------- helpers

_PI = np.array(math.pi)
_TWO_PI = np.array(2.0 * math.pi)


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles (rad, any shape) wrapped to ``[-pi, pi)`` (elementwise, so batch-size independent)."""
    return np.mod(angle + _PI, _TWO_PI) - _PI


def dict_display(keys: Sequence[str], kinds: Mapping[str, type]) -> Callable[[list], dict]:
    """A function ``values -> {keys[j]: values[j]}`` (``kinds[key](values[j])`` for the
    keys in ``kinds``), written as one dict display: the single environment builds its
    info dict with it each step, about twice as fast as ``dict(zip(keys, values))``.
    Generated with ``eval`` as ``collections.namedtuple`` does: the keys enter as their
    reprs, the kinds must be ``int``, ``bool`` or ``float`` (checked)."""
    if not all(isinstance(key, str) for key in keys) or len(set(keys)) != len(keys):
        raise ValueError(f"info keys must be distinct strings, got {list(keys)}")
    if not set(kinds.values()) <= {int, bool, float}:
        raise ValueError(f"info value kinds must be int, bool or float, got {kinds}")
    items = []
    for j, key in enumerate(keys):
        value = f"v[{j}]" if key not in kinds else f"{kinds[key].__name__}(v[{j}])"
        items.append(f"{key!r}: {value}")
    return eval(f"lambda v: {{{', '.join(items)}}}", {"int": int, "bool": bool, "float": float})


def render_fps_for(dt: float) -> int | float:
    """``metadata["render_fps"]`` for a control period ``dt`` s: ``1 / dt`` (an int when whole)."""
    fps = 1.0 / dt
    return int(round(fps)) if abs(fps - round(fps)) < 1e-9 * max(1.0, fps) else fps


def check_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``actions`` as a float64 array of ``shape``; ``ValueError`` on a wrong shape or on
    values that are not real numbers (text, bools, complex numbers, objects).

    NaN and infinite entries are caught by :meth:`RobotBatch.advance` (in the kernel that
    maps actions to targets, before it writes anything), which raises
    :func:`nonfinite_action_error` and changes nothing.
    """
    try:
        arr = np.asarray(actions)
    except (TypeError, ValueError) as err:  # ragged
        raise ValueError(f"action must be a numeric array of shape {shape}: {err}") from None
    if arr.dtype.kind not in "iuf" and not (  # objects: each a real number (a Decimal too)
            arr.dtype.kind == "O" and all(isinstance(x, (numbers.Real, decimal.Decimal))
                                          and not isinstance(x, bool) for x in arr.flat)):
        raise ValueError(f"action must be an array of real numbers of shape {shape}, got dtype "
                         f"{arr.dtype}")
    arr = np.asarray(arr, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {arr.shape}")
    return arr


def nonfinite_action_error(actions: np.ndarray) -> ValueError:
    """The error for an action array with NaN or infinite entries (naming their indices)."""
    bad = np.argwhere(~np.isfinite(actions))
    return ValueError(
        f"action contains NaN or infinite values at index {[tuple(map(int, b)) for b in bad]}"
        " (the environment's state is unchanged)"
    )


def check_reset_options(options: Mapping[str, Any] | None, allowed: Sequence[str]
                        ) -> dict[str, Any]:
    """The ``options`` of a ``reset`` as a fresh dict (``None`` gives ``{}``).

    ``allowed``: the keys the environment reads (its task's :attr:`Task.reset_options`,
    plus ``reset_mask`` for a vector environment). A key outside them, or ``options``
    that is not a mapping, raises ``ValueError`` naming the key and the allowed ones.
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict or None, got {type(options).__name__}; "
                         f"allowed keys: {list(allowed)}")
    unknown = [key for key in options if key not in allowed]
    if unknown:
        raise ValueError(f"reset options {unknown} unknown: the allowed keys are {list(allowed)}")
    return dict(options)


# ----------------------------------------------------------------------------- tasks
#: Info value of a task: (key, Python type of its value: float, int or bool).
InfoColumn = tuple[str, type]


class Task(abc.ABC):
    """Goals, goal observations, rewards and terminations of ``B`` robots.

    A task keeps per-robot goal arrays of length ``B`` and advances them with a Numba
    kernel of its own (one call per step for the whole batch). Besides its goal state
    it keeps two output arrays that the environment reads after :meth:`reset` and
    :meth:`step`:

    * :attr:`goal_obs` ``(B, m)`` float64, the goal columns of the observation
      (:attr:`obs_columns`, in order);
    * :attr:`info_values` ``(B, K)`` float64, the task's info values
      (:attr:`info_columns`, in order; ints and bools stored exactly as floats).

    Subclasses set :attr:`obs_columns`, :attr:`reward_terms` (the info keys of their
    reward terms, in summation order), :attr:`info_columns` and :attr:`reset_options`
    (the keys :meth:`reset` reads from ``options``; the environments refuse any other key,
    :func:`check_reset_options`, and any value :meth:`check_options` refuses, before
    anything changes) and :attr:`state_fields` (the attributes that hold robot
    i's goal state in row or item i: arrays of first axis ``B`` and lists of length ``B``,
    what :meth:`robot_state` copies), and implement the abstract methods.
    """

    obs_columns: ClassVar[tuple[ObsColumn, ...]] = ()
    reward_terms: ClassVar[tuple[str, ...]] = ()
    info_columns: ClassVar[tuple[InfoColumn, ...]] = ()
    reset_options: ClassVar[tuple[str, ...]] = ()
    state_fields: ClassVar[tuple[str, ...]] = ()
    #: Of :attr:`state_fields`, those whose rows may differ in length along their first axis
    #: between two tasks of the same class (a subclass trims and grows them).
    variable_length_fields: ClassVar[tuple[str, ...]] = ()
    #: Sign of each goal column under the left-right mirror (:func:`mirrored_column`), for a
    #: task whose episodes are as likely mirrored as not; empty: not declared symmetric.
    obs_mirror_signs: ClassVar[Mapping[str, float]] = {}

    def __init__(self, num_robots: int, params: RobotParams, dt: float) -> None:
        self.num_robots = B = int(num_robots)
        self.params = params
        self.dt = float(dt)
        self.body_length = params.body_length
        self.goal_obs = np.zeros((B, len(self.obs_columns)))
        self.info_values = np.zeros((B, len(self.info_columns)))

    def check_options(self, robots: RobotBatch, options: Mapping[str, Any]) -> Mapping[str, Any]:
        """``ValueError`` for reset ``options`` (keys of :attr:`reset_options`) whose values
        :meth:`reset` cannot take; else the options :meth:`reset` is to read: ``options``
        itself, or a copy whose one-shot values (an iterator) are read into lists. The
        environments call it before they seed or change anything, so that a refused reset
        leaves the robots as they were. Here: a task without reset options (their keys are
        checked by :func:`check_reset_options`)."""
        return options

    @abc.abstractmethod
    def reset(self, robots: RobotBatch, idx: np.ndarray, options: Mapping[str, Any] | None) -> None:
        """New goals for robots ``idx`` (already placed at rest, their observables
        current), and their rows of :attr:`goal_obs` and :attr:`info_values`.

        Draws, if any, use ``robots.rngs[i]`` robot by robot in a fixed order.
        """

    @abc.abstractmethod
    def step(self, robots: RobotBatch, terms: np.ndarray, terminated: np.ndarray) -> None:
        """After a physics step of all ``B`` robots: write the reward terms ``terms``
        ``(B, T)`` (columns :attr:`reward_terms`, signed so that they add up to the
        reward) and ``terminated`` ``(B,)`` bool, update the task's per-robot state, and
        :attr:`goal_obs` and :attr:`info_values`.

        Read the robots through ``robots.head`` ``(B, 6)`` (head x, y (m), heading (rad),
        forward, lateral velocity (m/s), yaw rate (rad/s)) and ``robots.body`` ``(B, 6)``
        (centre of mass x, y (m), heading (rad), vx, vy (m/s), yaw rate (rad/s)).
        """

    @abc.abstractmethod
    def render_goal(self, robots: RobotBatch, i: int) -> dict[str, Any]:
        """The goal of robot ``i`` in :meth:`RobotRenderer.draw`'s ``goal`` format."""

    def robot_state(self, i: int) -> dict[str, Any]:
        """Copies of robot ``i``'s rows of ``goal_obs``, ``info_values`` and the
        :attr:`state_fields` (list items deep-copied: a generator keeps its state)."""
        return {name: _row_copy(target, i) for name, target in self._state_targets().items()}

    def _state_targets(self) -> dict[str, np.ndarray | list]:
        return {name: getattr(self, name) for name in
                ("goal_obs", "info_values", *self.state_fields)}

    def set_robot_state(self, i: int, values: Mapping[str, Any]) -> None:
        """Robot ``i``'s task state becomes ``values`` (from :meth:`robot_state` of a task
        of the same class and arguments' shapes; checked by
        :meth:`RobotBatch.set_robot_state` before anything is written). A
        :attr:`variable_length_fields` array grows along its second axis to hold a longer
        row; a shorter one is padded with zeros."""
        for name, value in values.items():
            target = getattr(self, name)
            if name in self.variable_length_fields:
                if len(value) > target.shape[1]:
                    grown = np.zeros((target.shape[0], len(value), *target.shape[2:]),
                                     dtype=target.dtype)
                    grown[:, :target.shape[1]] = target
                    setattr(self, name, grown)
                    target = grown
                target[i] = 0
                target[i, :len(value)] = value
            else:
                _set_row(target, i, value)

    def check_robot_state(self, values: Mapping[str, Any]) -> None:
        """``ValueError`` naming the first field of ``values`` that robot rows of this task
        cannot hold (a missing or extra field, an array of another shape or dtype; the
        items of list fields are taken as they are)."""
        _check_rows("task", self._state_targets(), values,
                    free_length=self.variable_length_fields)


def _row_copy(source: np.ndarray | list, i: int) -> Any:
    """A copy of row or item ``i`` of a per-robot array (an array, 0-d for a scalar row) or
    list (deep: a generator keeps its state)."""
    if isinstance(source, list):
        return copy.deepcopy(source[i])
    return np.array(source[i])


def _set_row(target: np.ndarray | list, i: int, value: Any) -> None:
    """Row or item ``i`` of a per-robot array or list becomes ``value`` (a list item is
    deep-copied, so that a state restored twice gives the same draws twice)."""
    if isinstance(target, list):
        target[i] = copy.deepcopy(value)
    else:
        target[i] = value


def _check_rows(owner: str, targets: Mapping[str, np.ndarray | list], values: Mapping[str, Any],
                free_length: Sequence[str] = ()) -> None:
    """``ValueError`` naming the first field of ``values`` that is missing from
    ``targets``, extra, or not a row of its target (an array of the target's row shape and
    dtype; for ``free_length`` fields any length along the row's first axis; a list
    target's item is not checked)."""
    missing = [name for name in targets if name not in values]
    extra = [name for name in values if name not in targets]
    if missing or extra:
        raise ValueError(f"{owner} state: fields {missing} missing and {extra} unknown; "
                         f"expected {list(targets)} (a state of a robot whose environment "
                         "was built with the same arguments)")
    for name, target in targets.items():
        if isinstance(target, list):
            continue
        value = values[name]
        row = target.shape[1:]
        if not isinstance(value, np.ndarray) or value.dtype != target.dtype or (
                value.shape[1:] != row[1:] if name in free_length else value.shape != row):
            got = f"{value.dtype} array of shape {value.shape}" \
                if isinstance(value, np.ndarray) else type(value).__name__
            raise ValueError(
                f"{owner} state field {name!r}: {got}, expected a {target.dtype} array of "
                f"shape {row} (a state of a robot whose environment was built with the "
                "same arguments)")


@dataclass(frozen=True, eq=False)
class RobotState:
    """Everything robot ``i`` of a :class:`RobotBatch` carries from one step to the next,
    copied (:meth:`RobotBatch.robot_state`): restored into any robot of an environment
    built with the same arguments (:meth:`RobotBatch.set_robot_state`), that robot then
    continues bit for bit as the original would, the same actions giving the same
    observations, rewards, infos and random draws (its domain-randomisation draws, floor
    and fault included). Not part of it: wrappers' state (``TimeLimit``'s step count). The
    head trail kept for rendering is restored only into an environment that keeps a trail
    of the same length (else that one's restarts at the head).

    Attributes
    ----------
    task : the task's class name. steps : control steps into the episode.
    built_with : what the state's physics depends on and a restore checks: ``params`` (the
        :class:`RobotParams`), ``dt`` (s), ``model`` and ``floor`` (flat, a fixed field's
        fingerprint, or a generator's).
    arrays : the robot's rows of :data:`RobotBatch.STATE_ARRAYS` (those the batch has).
    task_state : :meth:`Task.robot_state`'s fields.
    rng : the robot's random generator (its state: the draws of its next reset).
    fault : its actuator fault (None: sound). floor : its floor draw (a terrain
        generator's; None with a fixed or flat floor).
    trail : the head trail (positions, count, next slot) or None.
    """

    task: str
    steps: int
    built_with: Mapping[str, Any]
    arrays: Mapping[str, np.ndarray]
    task_state: Mapping[str, Any]
    rng: np.random.Generator | None
    fault: ActuatorFault | None
    floor: FieldDraw | None
    trail: tuple[np.ndarray, int, int] | None


# ----------------------------------------------------------------------------- robots
class RobotBatch:
    """``B`` robots doing one :class:`Task`, on plain arrays.

    Parameters
    ----------
    num_robots : B >= 1.
    task : the task, built for the same B, ``options.params`` and ``options.dt``.
    options : the validated :class:`~earthworm_gym.envs.options.EnvOptions` (robot,
        control period, model, domain randomisation, observation extras, trail). Each step
        of robot i is ``n_sub[i]`` physics steps of ``h[i] = dt / n_sub[i]`` (``n_sub[i] =
        params.substeps(dt)``, or drawn per episode with ``randomize_physics_dt``); the
        head trail is kept only when ``options.render_mode`` is set.

    Per-episode draws of robot i, in this order, from ``rngs[i]``: the friction
    coefficients (xi_tp, xi_tn, xi_n, those randomised), the mass factor, the actuator-speed
    factor, the physics-step factor, the start heading, the terrain (a generator's field),
    the actuator fault (a generator's, :class:`~earthworm_gym.faults.FaultGenerator`), then
    the task's goal draws.

    State arrays (row i = robot i): ``phys`` (B, N_PARAMS) parameter rows, ``body`` (B, 6)
    and ``plan`` (B, 2n, .) kernel states, ``last_action`` (B, 2n) clipped actions of the
    last step, ``targets`` (B, 2n) m, ``dissipation`` (B,) J of the last step; observables
    of the current instant ``s``, ``sdot`` (B, 2n), ``beta`` (B, N), ``plate_xy``
    (B, N, 2), ``head`` (B, 6) (see ``observe_batch``). The floor: :meth:`floor_of`
    robot i's (a fixed :class:`~earthworm_gym.terrain.FrictionField`, shared by all, or a
    generator's draw, a :class:`~earthworm_gym.terrain.FieldDraw` per robot; None: flat),
    as the kernels' ``grids``, ``geoms``, ``field_of`` (:mod:`earthworm_gym.physics.terrain`;
    ``grids = geoms = None`` on the flat floor; a draw is its header and payload, never a
    grid: a robot's floor costs ``FieldDraw.nbytes``), and ``plate_friction`` (B, N) the factors under the plates
    (with a terrain only).
    """

    def __init__(self, num_robots: int, task: Task, options: EnvOptions) -> None:
        self.num_robots = B = checks.integer("num_envs", num_robots, low=1)
        self._serial = B == 1
        if task.num_robots != B:
            raise ValueError(f"task is built for {task.num_robots} robots, not {B}")
        self.task = task
        self.options = options
        self.params = params = options.params
        self.dt = options.dt
        # each robot's physics step: n_sub[i] steps of h[i] = dt / n_sub[i] per control
        # period, params.substeps(dt) unless randomize_physics_dt draws it per episode
        self.n_sub_nominal = params.substeps(self.dt)
        self.n_sub = np.full(B, self.n_sub_nominal, dtype=np.int64)
        self.h = np.full(B, self.dt / self.n_sub_nominal)
        self._physics_dt = options.randomize_physics_dt
        self.model = options.model
        self.start_heading = options.start_heading
        self._friction = [(_FRICTION_COLUMNS[name], lo, hi, is_factor)
                          for name, lo, hi, is_factor in options.friction_ranges]
        self._mass = options.randomize_mass
        self._actuator_speed = options.randomize_actuator_speed
        self.ctrl_cost_weight = options.ctrl_cost_weight
        self.gait_clock_period = options.gait_clock_period
        self.include_pose = options.include_pose
        self.observe_floor = options.observe_floor
        self.history = options.observation_history
        self.trail_length = options.drawn_trail_length

        n = params.n_segments
        self.n_segments = n
        self.n_actuators = 2 * n
        self.l_min = params.length_contracted
        self.l_max = params.length_relaxed
        # scales of the observation and the control cost (kernels.assemble): length
        # 2 (l - l_min) / stroke - 1, rate / v_max, velocity / body length, and
        # reward_ctrl = -w mean_k (change_k / 2)^2 = (change . change) * (-w / (4 * 2n))
        self._scales = np.array([
            2.0 / params.stroke, -self.l_min * (2.0 / params.stroke) - 1.0,
            1.0 / params.actuator_speed, 1.0 / params.body_length,
            -self.ctrl_cost_weight / (8.0 * n),
        ])
        self._clock_factor = 0.0 if self.gait_clock_period is None else \
            2.0 * math.pi * self.dt / self.gait_clock_period

        # state (filled by reset)
        self.phys_nominal = params.to_array()
        self.phys = np.tile(self.phys_nominal, (B, 1))
        body0, plan0 = relaxed_state(params)  # shapes of the kernels' state arrays
        self.body = np.tile(body0, (B, 1))
        self.plan = np.tile(plan0, (B, 1, 1))
        # friction active set and multipliers of the last physics step (warm start)
        self.contact = make_contact_state(B, n)
        self.last_action = np.ones((B, 2 * n))  # clipped action of the last step; +1 = relaxed
        self._action = np.ones((B, 2 * n))  # spare buffer, swapped with last_action
        self.targets = np.full((B, 2 * n), self.l_max)
        # actuator faults (earthworm_gym.faults): each actuator's speed-limit fraction, and
        # the stuck actuators with the targets they hold; fault_of[i] is robot i's fault
        self.faults = faults = options.actuator_faults
        self.speed = np.ones((B, 2 * n))
        self.fault_of: list[ActuatorFault | None] = [None] * B
        if faults is not None:
            self._stuck = np.zeros((B, 2 * n), dtype=bool)
            self._stuck_targets = np.full((B, 2 * n), self.l_max)
            self._fault_info = np.zeros((B, len(FAULT_INFO_COLUMNS)))
        self.dissipation = np.zeros(B)
        self._change_sq = np.zeros(B)  # squared command change of the last step
        self._terms = np.zeros((B, len(task.reward_terms)))  # the task's reward terms
        self._terminated = np.zeros(B, dtype=bool)
        self.smoothed_steps = np.zeros(B, dtype=np.int64)
        self._deferred = np.zeros(B, dtype=np.int64)  # robots the fast kernel left to finish
        self.rngs: list[np.random.Generator | None] = [None] * B
        # the floor: one field for all (flat or fixed), or one draw per robot (a
        # generator): its header row in geoms and its payload in grids[i, :, 0], no grid
        self.terrain = terrain = options.terrain
        self._terrain_generator = terrain is not None and not isinstance(terrain, FrictionField)
        if terrain is None:  # the flat floor: kernels compiled without the field lookup
            self.grids = self.geoms = None
        elif isinstance(terrain, FrictionField):
            self.grids, self.geoms = np.array(terrain.grid)[None], np.array(terrain.geom)[None]
        else:  # flat until each robot's first reset draws its field
            self.grids = np.ones((B, 1, 1))
            self.geoms = np.tile(flat_floor()[1][0], (B, 1))
        self.field_of = np.arange(B) if self._terrain_generator else np.zeros(B, dtype=np.int64)
        self._floor_draws: list[FieldDraw | None] = [None] * B
        # what a saved state's physics depends on beyond its own arrays (RobotState.built_with)
        if terrain is None:
            floor_key: Any = "flat"
        elif isinstance(terrain, FrictionField):
            floor_key = ("field", zlib.crc32(np.ascontiguousarray(self.grids).tobytes()),
                         tuple(self.geoms[0].tolist()))
        else:
            floor_key = "generator"
        self._built_with = {"params": params, "dt": self.dt, "model": self.model,
                            "floor": floor_key}
        self.plate_friction = np.ones((B, n + 1)) if terrain is not None else None
        # kernels.assemble's task_info: the task's values, then the plates' friction factors
        # (with a terrain), then the fault (with faults)
        extra = (n + 1 if terrain is not None else 0) + \
            (len(FAULT_INFO_COLUMNS) if faults is not None else 0)
        self._task_info_full = np.empty((B, task.info_values.shape[1] + extra)) \
            if extra else None
        self.is_reset = np.zeros(B, dtype=bool)
        self._ready = False  # all robots reset at least once
        # step counting: robot i is steps[i] = global_step - episode_start[i] into its episode
        self.global_step = 0
        self.episode_start = np.zeros(B, dtype=np.int64)
        # observables of the current instant (observe_batch outputs) and views of them
        self.s = np.zeros((B, 2 * n))
        self.sdot = np.zeros((B, 2 * n))
        self.beta = np.zeros((B, n + 1))
        self.plate_xy = np.zeros((B, n + 1, 2))
        self.head = np.zeros((B, 6))
        # head trail ring buffers
        self.trail = np.zeros((B, self.trail_length, 2))
        self.trail_count = np.zeros(B, dtype=np.int64)
        self.trail_next = np.zeros(B, dtype=np.int64)
        self._all = np.arange(B)

        self.obs_columns = self._make_obs_columns()  # one frame's
        self._obs_dim = len(self.obs_columns)
        k = self.history
        low = np.tile(np.array([c[1] for c in self.obs_columns], dtype=np.float32), k)
        high = np.tile(np.array([c[2] for c in self.obs_columns], dtype=np.float32), k)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2 * n,), dtype=np.float32)
        # observation_history: the last k frames of each robot, oldest first
        self._frames = np.zeros((B, k, self._obs_dim), dtype=np.float32) if k > 1 else None
        # info keys in order (kernels.assemble's columns) and those of a reset's info
        # (pose and task state); ints and bools are converted from the float64 row
        task_keys = [name for name, _ in task.info_columns]
        if terrain is not None:
            task_keys += [f"friction_factor_{i}" for i in range(1, n + 2)]
        if faults is not None:
            task_keys += [name for name, _ in FAULT_INFO_COLUMNS]
        self.info_keys: tuple[str, ...] = (
            ("reward_ctrl", *task.reward_terms, *INFO_POSE, "dissipation", *task_keys))
        first_task = len(self.info_keys) - len(task_keys)
        self._reset_columns = np.array(
            [self.info_keys.index(k) for k in INFO_POSE] + list(range(first_task,
                                                                      len(self.info_keys))))
        self._typed_info = tuple(
            (name, kind) for name, kind in (*task.info_columns,
                                            *(FAULT_INFO_COLUMNS if faults is not None else ()))
            if kind is not float)
        self._make_info_display()

    # The info builder is generated code (a function), which does not pickle: it is dropped
    # from the pickled state and rebuilt.
    def _make_info_display(self) -> None:
        self._info_display = dict_display(self.info_keys, dict(self._typed_info))

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_info_display"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._make_info_display()

    @property
    def steps(self) -> np.ndarray:
        """(B,) int64 steps of each robot's current episode (a fresh array)."""
        return self.global_step - self.episode_start

    # ----------------------------------------------------------------- observation
    def _make_obs_columns(self) -> tuple[ObsColumn, ...]:
        n = self.n_segments
        inf = math.inf
        cols: list[ObsColumn] = []
        # rates are divided by the nominal v_max: a faster randomised actuator exceeds 1
        rate = 1.0 if self._actuator_speed is None else max(1.0, self._actuator_speed[1])
        for kind, (lo, hi) in (("length", (-1.0, 1.0)), ("rate", (-rate, rate))):
            for j in range(1, n + 1):
                cols += [(f"{kind}_a{j}", lo, hi), (f"{kind}_b{j}", lo, hi)]
        cols += [(f"bend_{j}", -math.pi, math.pi) for j in range(1, n + 1)]
        cols += [("head_forward_velocity", -inf, inf), ("head_lateral_velocity", -inf, inf),
                 ("yaw_rate", -inf, inf)]
        cols += list(self.task.obs_columns)
        if self.gait_clock_period is not None:
            cols += [("clock_sin", -1.0, 1.0), ("clock_cos", -1.0, 1.0)]
        if self.include_pose:
            cols += [("head_x", -inf, inf), ("head_y", -inf, inf), ("heading_sin", -1.0, 1.0),
                     ("heading_cos", -1.0, 1.0)]
        if self.observe_floor:
            cols += [(f"floor_{i}", 0.0, inf) for i in range(1, n + 2)]
        return tuple(cols)

    @property
    def observation_names(self) -> tuple[str, ...]:
        """Names of the observation columns, in order (with ``observation_history = k``:
        the frame j steps back, ``j = k - 1 .. 1``, named ``<name>_prev<j>``, then the
        newest frame's plain names)."""
        names = tuple(c[0] for c in self.obs_columns)
        return tuple(f"{name}_prev{j}" for j in range(self.history - 1, 0, -1)
                     for name in names) + names

    def observation_mirror(self) -> tuple[np.ndarray, np.ndarray]:
        """The left-right mirror of an observation ``o`` (D,): ``sign * o[perm]``, as
        ``perm`` (D,) int64 and ``sign`` (D,) float64 (each +-1; the mirror is its own
        inverse), frame by frame with ``observation_history``. ``ValueError`` when a
        column's mirror is not declared (the task's :attr:`Task.obs_mirror_signs`) or its
        partner is not observed."""
        names = [c[0] for c in self.obs_columns]  # one frame's
        where = {name: i for i, name in enumerate(names)}
        perm = np.empty(len(names), dtype=np.int64)
        sign = np.empty(len(names))
        for i, name in enumerate(names):
            other, sign[i] = mirrored_column(name, self.task.obs_mirror_signs)
            if other not in where:
                raise ValueError(f"observation column {name!r}: its mirror {other!r} is not "
                                 "observed")
            perm[i] = where[other]
        frames = np.arange(self.history)[:, None] * len(names)
        return (perm[None, :] + frames).reshape(-1), np.tile(sign, self.history)

    def action_mirror(self) -> np.ndarray:
        """The left-right mirror of an action ``a`` (2n,): ``a[perm]``, each segment's
        actuators a and b swapped (``perm`` (2n,) int64)."""
        return np.arange(2 * self.n_segments).reshape(-1, 2)[:, ::-1].reshape(-1).copy()

    def _stack(self, obs: np.ndarray, rows: np.ndarray, reset: bool) -> np.ndarray:
        """The observations ``(k_rows, k D)`` of robots ``rows`` whose newest frames are
        ``obs`` (``(k_rows, D)``, from :meth:`_assemble`): at a reset every frame of the
        history is the reset frame, at a step the history moves on by one. Without a
        history (``k = 1``) ``obs`` itself."""
        frames = self._frames
        if frames is None:
            return obs
        if reset:
            frames[rows] = obs[:, None, :]
        else:
            frames[rows, :-1] = frames[rows, 1:]
            frames[rows, -1] = obs
        return frames[rows].reshape(len(rows), -1)

    def _assemble(self, rows: np.ndarray, info: np.ndarray | None = None,
                  reward: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Observations ``(k, D)`` float32, info rows ``(k, len(info_keys))`` float64 and
        rewards ``(k,)`` of robots ``rows`` (``(k,)`` int64), in one call of
        :func:`earthworm_gym.envs.kernels.assemble`. The observations are a fresh array;
        ``info`` and ``reward`` are written into when given, else fresh. After a reset only
        the observation and the pose and task columns of the info are meaningful."""
        k = len(rows)
        n_floor = self.n_segments + 1 if self.observe_floor else 0  # appended below
        obs = np.empty((k, self._obs_dim - n_floor), dtype=np.float32)
        if info is None:
            info = np.empty((k, len(self.info_keys)))
        if reward is None:
            reward = np.empty(k)
        task = self.task
        task_info = task.info_values
        if self._task_info_full is not None:  # the task's values, plate factors, fault
            task_info = self._task_info_full
            k = task.info_values.shape[1]
            task_info[:, :k] = task.info_values
            if self.plate_friction is not None:
                task_info[:, k:k + self.n_segments + 1] = self.plate_friction
                k += self.n_segments + 1
            if self.faults is not None:
                task_info[:, k:] = self._fault_info
        assemble(rows, self.s, self.sdot, self.beta, self.head, self.body, self.dissipation,
                 self._change_sq, self.global_step, self.episode_start, self._terms,
                 task.goal_obs, task_info, self._scales, self._clock_factor,
                 self.gait_clock_period is not None, self.include_pose, obs, info, reward)
        if n_floor:  # the factors under the plates, as read after the step (1: flat floor)
            floor = np.ones((len(rows), n_floor), dtype=np.float32) \
                if self.plate_friction is None else self.plate_friction[rows].astype(np.float32)
            obs = np.concatenate([obs, floor], axis=1)
        return obs, info, reward

    def _info_arrays(self, info: np.ndarray, columns: np.ndarray | None = None
                     ) -> dict[str, np.ndarray]:
        """Info rows ``(k, len(info_keys))`` as ``{key: (k,)}`` fresh arrays (the task's
        int and bool values converted), for the keys of ``columns`` (default: all)."""
        cols = info.T.copy() if columns is None else info[:, columns].T.copy()
        keys = self.info_keys if columns is None else [self.info_keys[j] for j in columns]
        out = dict(zip(keys, cols, strict=False))  # same lengths by construction
        for name, kind in self._typed_info:
            out[name] = out[name].astype(np.int64 if kind is int else np.bool_)
        return out

    def info_scalars(self, info_row: np.ndarray) -> dict[str, Any]:
        """One robot's info row ``(len(info_keys),)`` as ``{key: Python scalar}``."""
        return self._info_display(info_row.tolist())

    def _observe(self, rows: slice | np.ndarray) -> None:
        """Update the observables (s, sdot, beta, plate_xy, head) of robots ``rows``."""
        if isinstance(rows, slice):
            observe_batch(self.phys, self.body, self.plan, self.s, self.sdot, self.beta,
                          self.plate_xy, self.head)
            return
        k = len(rows)
        n = self.n_segments
        s = np.empty((k, 2 * n))
        sdot = np.empty((k, 2 * n))
        beta = np.empty((k, n + 1))
        plate_xy = np.empty((k, n + 1, 2))
        head = np.empty((k, 6))
        observe_batch(self.phys[rows], self.body[rows], self.plan[rows], s, sdot, beta,
                      plate_xy, head)
        self.s[rows] = s
        self.sdot[rows] = sdot
        self.beta[rows] = beta
        self.plate_xy[rows] = plate_xy
        self.head[rows] = head

    def _read_floor(self) -> None:
        """``plate_friction``: the factors under every robot's plates (with a terrain)."""
        if self.plate_friction is not None:
            plate_factors(self.grids, self.geoms, self.field_of, self.plate_xy,
                          self.plate_friction)

    def _push_trail(self, rows: np.ndarray) -> None:
        self.trail[rows, self.trail_next[rows]] = self.head[rows, 0:2]
        self.trail_next[rows] = (self.trail_next[rows] + 1) % self.trail_length
        self.trail_count[rows] = np.minimum(self.trail_count[rows] + 1, self.trail_length)

    def trail_of(self, i: int) -> np.ndarray:
        """Past head positions of robot ``i``, oldest first, ``(K, 2)`` m."""
        k = int(self.trail_count[i])
        if k == 0:
            return np.zeros((0, 2))
        return np.roll(self.trail[i], -int(self.trail_next[i]), axis=0)[self.trail_length - k:]

    # ----------------------------------------------------------------- reset
    def check_options(self, options: Mapping[str, Any]) -> Mapping[str, Any]:
        """``ValueError`` for reset ``options`` whose values :meth:`reset` cannot take (a
        fault this robot cannot have, the task's :meth:`Task.check_options`), before
        anything is seeded or changed; else the options for :meth:`reset` (the task's)."""
        if "actuator_fault" in options:
            self._given_fault(options)
        return self.task.check_options(self, options)

    def _given_fault(self, options: Mapping[str, Any]) -> ActuatorFault | None:
        """``options['actuator_fault']`` as a fault this robot can have (None: sound)."""
        fault = fault_from_spec("options['actuator_fault']", options["actuator_fault"])
        if fault is not None:
            fault.check_segments(self.n_segments)
        return fault

    def reset(self, idx: np.ndarray, options: Mapping[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Start a new episode for robots ``idx`` (their ``rngs`` must be set).

        Each robot is placed at rest, every actuator relaxed, head plate at the origin
        with the start heading; its parameter row is re-drawn (domain randomisation)
        and the task draws its goal.

        Returns the observations ``(len(idx), D)`` float32 and the reset infos
        ``{key: (len(idx),)}`` (pose and task state).
        """
        idx = np.asarray(idx, dtype=np.int64)
        # a fault given in the options replaces the draws (the same for every robot reset)
        given_fault = options is not None and "actuator_fault" in options
        if given_fault:
            fault = self._given_fault(options)
        for i in idx:
            rng = self.rngs[i]
            if rng is None:
                raise RuntimeError(f"robot {i} has no random generator: seed it before reset")
            row = self.phys_nominal.copy()
            for col, lo, hi, is_factor in self._friction:
                draw = rng.uniform(lo, hi)
                row[col] = row[col] * draw if is_factor else draw
            if self._mass is not None:
                factor = rng.uniform(*self._mass)
                row[P_MASS] *= factor
                row[P_INERTIA] *= factor
            if self._actuator_speed is not None:
                row[P_V_MAX] *= rng.uniform(*self._actuator_speed)
            if self._physics_dt is not None:
                n_sub = self.params.replace(
                    physics_dt=self.params.physics_dt * rng.uniform(*self._physics_dt)
                ).substeps(self.dt)
                self.n_sub[i] = n_sub
                self.h[i] = self.dt / n_sub
            heading = self.start_heading if self.start_heading is not None \
                else rng.uniform(-math.pi, math.pi)
            if self._terrain_generator:
                self._set_floor(i, self.terrain.draw(rng, heading))
            if self.faults is not None:
                if not given_fault:
                    fault = self.faults if isinstance(self.faults, ActuatorFault) else \
                        self.faults.draw(rng, self.n_segments)
                self._set_fault(i, fault)
            body, plan = relaxed_state(self.params, (0.0, 0.0, heading))
            self.phys[i] = row
            self.body[i] = body
            self.plan[i] = plan
        self.contact[idx] = make_contact_state(1, self.n_segments)
        self.last_action[idx] = 1.0
        self.targets[idx] = self.l_max
        self.episode_start[idx] = self.global_step
        self.dissipation[idx] = 0.0
        self.smoothed_steps[idx] = 0
        self._terminated[idx] = False  # a fresh episode (read only by get_state before a step)
        self.is_reset[idx] = True
        self._ready = bool(self.is_reset.all())
        rows: slice | np.ndarray = slice(None) if len(idx) == self.num_robots and \
            np.array_equal(idx, self._all) else idx
        self._observe(rows)
        self._read_floor()
        self.task.reset(self, idx, options)
        if self.trail_length:
            self.trail_count[idx] = 0
            self.trail_next[idx] = 0
            self._push_trail(idx)
        obs, info, _ = self._assemble(idx)
        return self._stack(obs, idx, reset=True), self._info_arrays(info, self._reset_columns)

    def _set_floor(self, i: int, draw: FieldDraw) -> None:
        """Robot i's floor becomes ``draw``: its header in ``geoms[i]``, its payload in
        ``grids[i, :, 0]`` (``grids`` grown to the longest payload drawn so far)."""
        size = draw.payload.shape[0]
        if size > self.grids.shape[1]:
            grids = np.ones((self.num_robots, size, 1))
            grids[:, :self.grids.shape[1]] = self.grids
            self.grids = grids
        self.grids[i, :size, 0] = draw.payload
        self.geoms[i] = draw.geom
        self._floor_draws[i] = draw

    @property
    def reset_options(self) -> tuple[str, ...]:
        """The reset options the robots read (besides the task's): ``actuator_fault`` when
        built with ``actuator_faults``."""
        return ("actuator_fault",) if self.faults is not None else ()

    def _set_fault(self, i: int, fault: ActuatorFault | None) -> None:
        """Robot i's fault for its episode (None: sound): the speed fractions, the stuck
        actuators with the targets of their held commands (mapped as ``command_targets``
        maps commands), and the info values."""
        self.fault_of[i] = fault
        self.speed[i] = 1.0
        self._stuck[i] = False
        if fault is None:
            self._fault_info[i] = 0.0
            return
        self._fault_info[i] = fault.info_values
        for k in fault.actuators:
            if fault.kind == "slow":
                self.speed[i, k] = fault.value
            else:
                t = self.l_max - (1.0 - fault.value) * (0.5 * (self.l_max - self.l_min))
                self._stuck[i, k] = True
                self._stuck_targets[i, k] = t if t > self.l_min else self.l_min

    def floor_of(self, i: int) -> FrictionField | FieldDraw | None:
        """The floor under robot i: the fixed field, the draw of its episode (a
        generator's; :meth:`FieldDraw.field` builds its grid) or None (flat)."""
        if self._terrain_generator:
            return self._floor_draws[i]
        return self.terrain

    # ----------------------------------------------------------------- state
    #: The per-robot arrays (row i = robot i) of a robot's :class:`RobotState`; the
    #: option that adds those a batch has only with it. The others are the robots' index
    #: arrays, the floor's (restored from the floor draw), scratch and output buffers.
    STATE_ARRAYS: ClassVar[tuple[str, ...]] = (
        "phys", "body", "plan", "contact", "last_action", "targets", "speed", "n_sub", "h",
        "dissipation", "smoothed_steps", "_change_sq", "_terms", "_terminated",
        "s", "sdot", "beta", "plate_xy", "head", "plate_friction", "_stuck", "_stuck_targets",
        "_fault_info", "_frames")
    #: The other per-robot attributes: taken apart into the :class:`RobotState`
    #: (``episode_start`` as ``steps``, ``rngs``, ``fault_of``, the floor draw with its
    #: ``grids`` and ``geoms`` rows, the trail), constant (``_all``, ``field_of``,
    #: ``is_reset``: True in every state) or scratch written before it is read.
    STATE_APART: ClassVar[tuple[str, ...]] = (
        "episode_start", "rngs", "fault_of", "_floor_draws", "grids", "geoms", "trail",
        "trail_count", "trail_next", "_all", "field_of", "is_reset", "_action", "_deferred",
        "_task_info_full")
    _STATE_OPTION: ClassVar[dict[str, str]] = {
        "plate_friction": "terrain", "_stuck": "actuator_faults",
        "_stuck_targets": "actuator_faults", "_fault_info": "actuator_faults",
        "_frames": "observation_history > 1"}

    def _state_arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in self.STATE_ARRAYS
                if getattr(self, name, None) is not None}

    def robot_state(self, i: int) -> RobotState:
        """A copy of robot ``i``'s state (:class:`RobotState`); it must have been reset."""
        i = checks.integer("robot index", i, low=0, high=self.num_robots - 1)
        if not self.is_reset[i]:
            raise ResetNeeded(f"robot {i} has not been reset: it has no state to take")
        trail = None
        if self.trail_length:
            trail = (self.trail[i].copy(), int(self.trail_count[i]), int(self.trail_next[i]))
        return RobotState(
            task=type(self.task).__name__, steps=int(self.global_step - self.episode_start[i]),
            built_with=dict(self._built_with),
            arrays={name: _row_copy(a, i) for name, a in self._state_arrays().items()},
            task_state=self.task.robot_state(i), rng=copy.deepcopy(self.rngs[i]),
            fault=self.fault_of[i], floor=self._floor_draws[i], trail=trail)

    def check_state(self, state: Any) -> None:
        """Raise unless ``state`` is a :class:`RobotState` a robot of this batch can take:
        ``TypeError`` for another object, ``ValueError`` naming the first field that does
        not fit (another task, robot parameters, control period, model or floor; arrays of
        other shapes or dtypes, as another number of segments, waypoints or frames gives;
        a floor draw, fault or frame history where this batch has none, or the reverse)."""
        if not isinstance(state, RobotState):
            raise TypeError(f"state must be a RobotState (from get_state()), got "
                            f"{type(state).__name__}")
        if state.task != type(self.task).__name__:
            raise ValueError(f"state.task = {state.task!r}: this environment's task is "
                             f"{type(self.task).__name__!r}")
        for key, value in self._built_with.items():
            if state.built_with.get(key) != value:
                raise ValueError(f"state.built_with[{key!r}] = {state.built_with.get(key)!r}: "
                                 f"this environment's is {value!r} (a state goes with an "
                                 "environment of the same robot, control period, model and "
                                 "floor)")
        checks.integer("state.steps", state.steps, low=0)
        if not isinstance(state.rng, np.random.Generator):
            raise ValueError(f"state.rng: a numpy Generator, got {type(state.rng).__name__}")
        arrays = self._state_arrays()
        for name in self._STATE_OPTION:
            if (name in arrays) != (name in state.arrays):
                has, lacks = ("this environment", "the state") if name in arrays else \
                    ("the state", "this environment")
                raise ValueError(f"state field {name!r}: {has} has it and {lacks} does not "
                                 f"(built with another {self._STATE_OPTION[name]})")
        _check_rows("robot", arrays, state.arrays)
        for name, value in state.arrays.items():  # a robot the physics reached has no NaN
            if value.dtype.kind == "f" and not np.isfinite(value).all():
                raise ValueError(f"robot state field {name!r}: NaN or infinite values at "
                                 f"{np.argwhere(~np.isfinite(value)).tolist()}")
        self.task.check_robot_state(state.task_state)
        if state.fault is not None and not isinstance(state.fault, ActuatorFault):
            raise ValueError(f"state.fault: an ActuatorFault or None, got "
                             f"{type(state.fault).__name__}")
        if self._terrain_generator:
            draw = state.floor
            if not isinstance(draw, FieldDraw) or draw.geom.shape != self.geoms.shape[1:] \
                    or draw.payload.ndim != 1:
                raise ValueError(f"state.floor: a FieldDraw with a header of shape "
                                 f"{self.geoms.shape[1:]} (a terrain generator's draw), got "
                                 f"{type(draw).__name__}")
        elif state.floor is not None:
            raise ValueError("state.floor: a terrain generator's draw, and this environment "
                             "has no terrain generator")
        if state.trail is not None:
            positions, count, slot = state.trail
            if not isinstance(positions, np.ndarray) or positions.ndim != 2 or \
                    positions.shape[1] != 2 or not 0 <= count <= len(positions) or \
                    not 0 <= slot < max(len(positions), 1):
                raise ValueError("state.trail: (positions (L, 2), count in [0, L], next slot "
                                 "in [0, L)) expected")

    def set_robot_state(self, i: int, state: RobotState) -> np.ndarray:
        """Robot ``i`` takes ``state`` (from :meth:`robot_state` of a robot of an
        environment built with the same arguments) and continues from it bit for bit.
        Everything is checked first (:meth:`check_state`), so that a state this batch
        cannot hold changes nothing. Returns robot i's observation at that state (the one
        its last step or reset returned), ``(D,)`` float32."""
        i = checks.integer("robot index", i, low=0, high=self.num_robots - 1)
        self.check_state(state)
        return self._write_state(i, state)

    def _write_state(self, i: int, state: RobotState) -> np.ndarray:
        """:meth:`set_robot_state` after :meth:`check_state` passed."""
        for name, a in self._state_arrays().items():
            a[i] = state.arrays[name]
        self.task.set_robot_state(i, state.task_state)
        self.rngs[i] = copy.deepcopy(state.rng)
        self.fault_of[i] = state.fault
        if state.floor is not None:
            self._set_floor(i, state.floor)
        self.episode_start[i] = self.global_step - state.steps
        self.is_reset[i] = True
        self._ready = bool(self.is_reset.all())
        if self.trail_length:  # the trail of a state that kept the same one, else restarted
            if state.trail is not None and state.trail[0].shape == self.trail[i].shape:
                self.trail[i], self.trail_count[i], self.trail_next[i] = state.trail
            else:
                self.trail_count[i] = 0
                self.trail_next[i] = 0
                self._push_trail(np.array([i]))
        if self._frames is not None:
            return self._frames[i].reshape(-1).copy()
        return self._assemble(np.array([i], dtype=np.int64))[0][0]

    # ----------------------------------------------------------------- step
    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, np.ndarray]]:
        """Advance all robots by one control period.

        Parameters
        ----------
        actions : ``(B, 2n)`` in ``[-1, 1]``, order ``(a_1, b_1, ..., a_n, b_n)``. Values
            outside ``[-1, 1]`` are clipped (a clipped action behaves exactly like its
            clipped value); NaN, inf or a wrong shape raise ``ValueError`` before any
            state changes. Action ``u`` commands the target length
            ``l_max - (1 - u) (l_max - l_min) / 2`` (exactly ``l_max`` at +1, at least
            ``l_min``): -1 fully contracted, +1 relaxed; the actuators follow it under their
            speed and acceleration limits.

        Returns
        -------
        obs : ``(B, D)`` float32. reward : ``(B,)`` float64, the sum of the reward terms
        in ``info`` (``reward_ctrl = -ctrl_cost_weight * mean_k ((u_k - u_k,prev) / 2)^2``,
        the mean squared change of the commanded targets in strokes, with the previous
        action of an episode's first step +1, relaxed, plus the task's terms).
        terminated : ``(B,)`` bool. info : ``{key: (B,)}`` reward terms, pose,
        ``dissipation`` (friction energy of the step, J) and task state.
        """
        actions = check_actions(actions, (self.num_robots, self.n_actuators))
        self.advance(actions)
        obs, info, reward = self._assemble(self._all)
        return (self._stack(obs, self._all, reset=False), reward, self._terminated.copy(),
                self._info_arrays(info))

    def kernel_args(self) -> tuple:
        """The arguments of the step kernels (``physics.dynamics.STEP_KERNELS``) and of
        ``finish_deferred`` for this batch, in their order: its own arrays, written in
        place (the floor's arrays as they are now: a terrain draw may replace them)."""
        return (self.phys, self.body, self.plan, self.targets, self.speed, self.h, self.n_sub,
                self.dissipation, self.smoothed_steps, self.contact,
                self.s, self.sdot, self.beta, self.plate_xy, self.head, self.grids,
                self.geoms, self.field_of, self._deferred)

    def advance(self, actions: np.ndarray, shown_shape: tuple[int, ...] | None = None) -> None:
        """The state update of :meth:`step`: maps the ``(B, 2n)`` float64 ``actions`` (as
        from :func:`check_actions`) to targets, advances the physics and the task.

        An action that is NaN or infinite raises ``ValueError`` (its indices given in
        ``shown_shape``, the shape the caller was given; default ``actions.shape``) and
        changes nothing. Afterwards the observables (``s``, ``head``, ...), the task state
        and the step's reward terms and terminations (read by :meth:`_assemble`) are those
        after the step.
        """
        if not self._ready:
            raise ResetNeeded("call reset() before step()")
        a = self._action  # spare buffer; becomes last_action below
        # clip, map to target lengths and sum the squared command changes, in one call
        # that first checks every action is finite (and then writes nothing if not)
        if not command_targets(actions, self.last_action, a, self.targets, self._change_sq,
                               self.l_min, self.l_max):
            raise nonfinite_action_error(actions.reshape(shown_shape or actions.shape))
        self._action, self.last_action = self.last_action, a
        if self.faults is not None:  # stuck actuators hold their lengths, whatever commanded
            np.copyto(self.targets, self._stuck_targets, where=self._stuck)

        # the physics, then the observables (s, sdot, beta, plate_xy, head), in one call:
        # one robot on this thread (no parallel launch, bit-identical), a batch in parallel
        # (a robot whose interval needs the friction solve's rare stages is left to
        # finish_deferred, which compiles on its first use: few runs ever need it)
        args = self.kernel_args()
        if STEP_KERNELS[self.model][1 if self._serial else 0](*args):
            finish_deferred(*args)
        self._read_floor()
        self.global_step += 1
        if self.trail_length:
            self._push_trail(self._all)
        self.task.step(self, self._terms, self._terminated)

    # ----------------------------------------------------------------- rendering
    def frame_arrays(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Plate centres ``(N, 2)`` m, plate headings ``(N,)`` rad and actuator lengths
        ``(n, 2)`` m of robot ``i`` (copies)."""
        return (self.plate_xy[i].copy(), self.body[i, 2] + self.beta[i],
                self.s[i].reshape(self.n_segments, 2).copy())


def seeds_for(seed: int | Sequence[int | None] | None, num: int) -> list[int | None]:
    """Per-robot seeds as ``SyncVectorEnv`` makes them: ``None`` -> all None, an int ``s``
    -> ``s, s + 1, ...``, any other iterable (a list, a 1-d array) -> its items; each checked
    (:func:`checks.seed`) and the length too, before any robot is seeded."""
    if seed is None:
        return [None] * num
    if checks.is_integer(seed):
        first = checks.seed("seed", seed)
        return [first + i for i in range(num)]
    message = (f"seed = {seed!r}: must be None, an integer >= 0, or a list of num_envs = {num} "
               "of them (each None or an integer >= 0)")
    if isinstance(seed, (str, bytes, Mapping)):
        raise ValueError(message)
    try:
        seeds = list(seed)
    except TypeError:
        raise ValueError(message) from None
    if len(seeds) != num:
        raise ValueError(f"seed list must have length num_envs = {num}, got {len(seeds)}")
    return [checks.seed(f"seed[{k}]", s) for k, s in enumerate(seeds)]
