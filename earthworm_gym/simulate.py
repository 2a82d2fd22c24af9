"""Public simulation API: :func:`simulate` runs one robot through a table of actuator targets."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .checks import integer, one_of, positive
from .params import RobotParams
from .physics.actuator import PLAN_SIZE, advance, plans_at_rest, set_targets, shape_at
from .physics.dynamics import (
    BODY_SIZE,
    explicit_rollout,
    records_to_plates,
    rollout,
    rollout_kinematic,
)
from .physics.friction import STATUS_NAMES, STATUS_SMOOTHED
from .physics.kinematics import head_frame_shape, inertia_and_shape_momentum
from .terrain import FrictionField, terrain_model_error

MODEL_NAMES = ("dynamic", "kinematic", "explicit")


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A recorded run. K records, N = n + 1 plates; SI units; index 0 is the start.

    Attributes
    ----------
    time : (K,) s.
    head_xy : (K, 2) m, head plate centre. head_heading : (K,) rad, unwrapped.
    com_xy : (K, 2) m, centre of mass. com_velocity : (K, 2) m/s.
    angular_velocity : (K,) rad/s of the head plate.
    plate_xy : (K, N, 2) m. plate_heading : (K, N) rad.
    lengths : (K, n, 2) actuator lengths (left, right), m.
    length_rates : (K, n, 2) m/s.
    dissipation : (K,) cumulative friction energy, J.
    smoothed_steps : friction solves that ended on an inexact solution, the solver's last resort (diagnostic).
    friction_endings : physics steps per friction-solve ending, by stage name
        (``earthworm_gym.physics.friction.STATUS_NAMES``; empty for the kinematic model).
    """

    params: RobotParams
    model: str
    dt_control: float
    physics_dt: float
    time: np.ndarray
    head_xy: np.ndarray
    head_heading: np.ndarray
    com_xy: np.ndarray
    com_velocity: np.ndarray
    angular_velocity: np.ndarray
    plate_xy: np.ndarray
    plate_heading: np.ndarray
    lengths: np.ndarray
    length_rates: np.ndarray
    dissipation: np.ndarray
    smoothed_steps: int
    friction_endings: dict[str, int] = dataclasses.field(default_factory=dict)

    def angular_momentum(self) -> np.ndarray:
        """(K,) angular momentum about the centre of mass, ``I(s) w + k(s, sdot)`` (kg m^2/s)."""
        K = len(self.time)
        inertia, k = inertia_terms(self.params, self.lengths.reshape(K, -1),
                                   self.length_rates.reshape(K, -1))
        return inertia * self.angular_velocity + k

    def plate_slides(self) -> tuple[np.ndarray, np.ndarray]:
        """Each plate's displacement between consecutive records in its own frame at the
        earlier one: ``(along, across)``, each (K - 1, N) m, ``along`` positive forward
        along the plate's heading. With every physics step recorded (``record_every=1``),
        Coulomb friction in the plate's frame makes the friction energy ``m g`` times the
        sum of ``xi_tp along`` where positive, ``-xi_tn along`` where negative and ``xi_n
        |across|`` (docs/results.md, "The energy frontier of the hand-designed gaits")."""
        d = np.diff(self.plate_xy, axis=0)
        c, s = np.cos(self.plate_heading[:-1]), np.sin(self.plate_heading[:-1])
        return d[..., 0] * c + d[..., 1] * s, -d[..., 0] * s + d[..., 1] * c


def inertia_terms(params: RobotParams, s: np.ndarray, sdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``I(s)`` (kg m^2) and ``k(s, sdot)`` (kg m^2/s) for K shapes s, sdot of shape (K, 2n)."""
    n = params.n_segments
    cb, sb, bd = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    q, qd = np.empty((n + 1, 2)), np.empty((n + 1, 2))
    inertia = np.empty(len(s))
    k = np.empty(len(s))
    for i in range(len(s)):
        head_frame_shape(s[i], sdot[i], params.plate_radius, cb, sb, bd, q, qd)
        inertia[i], k[i] = inertia_and_shape_momentum(q, qd, bd, params.plate_mass, params.inertia)
    return inertia, k


def validate_targets(params: RobotParams, targets: np.ndarray, name: str = "targets") -> np.ndarray:
    """Check a (T, n, 2) table of target lengths; returns it as C-contiguous float64."""
    n = params.n_segments
    try:
        arr = np.asarray(targets, dtype=np.float64)
    except (TypeError, ValueError):
        hint = " (a gait: pass gait.targets(params, dt, periods))" \
            if hasattr(targets, "targets") else ""
        raise ValueError(f"{name} must be an array of target lengths (m) of shape (T, {n}, 2), "
                         f"got {type(targets).__name__}{hint}") from None
    if arr.ndim != 3 or arr.shape[1:] != (n, 2) or arr.shape[0] < 1:
        raise ValueError(f"{name} must have shape (T, {n}, 2) with T >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    lo, hi = params.length_contracted, params.length_relaxed
    if arr.min() < lo or arr.max() > hi:
        raise ValueError(
            f"{name} must lie in [length_contracted, length_relaxed] = [{lo}, {hi}] m, "
            f"got values in [{arr.min()}, {arr.max()}]"
        )
    return np.ascontiguousarray(arr)


def relaxed_state(params: RobotParams, initial_pose=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Body (6,) and actuator plans (2n, PLAN_SIZE) of a robot at rest, all actuators
    relaxed, head plate at ``initial_pose`` = (x m, y m, heading rad)."""
    pose = np.asarray(initial_pose, dtype=np.float64)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"initial_pose must be three finite numbers (x, y, heading), got {initial_pose!r}")
    n = params.n_segments
    s = np.full(2 * n, params.length_relaxed)
    cb, sb, bd = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    q = np.empty((n + 1, 2))
    qd = np.empty((n + 1, 2))
    head_frame_shape(s, np.zeros(2 * n), params.plate_radius, cb, sb, bd, q, qd)
    c, sn = math.cos(pose[2]), math.sin(pose[2])
    body = np.zeros(BODY_SIZE)
    body[0] = pose[0] - (c * q[0, 0] - sn * q[0, 1])
    body[1] = pose[1] - (sn * q[0, 0] + c * q[0, 1])
    body[2] = pose[2]
    plan = np.zeros((2 * n, PLAN_SIZE))
    plans_at_rest(plan, params.length_relaxed)
    return body, plan


def simulate(
    params: RobotParams,
    targets: np.ndarray,
    dt_control: float,
    *,
    model: str = "dynamic",
    initial_pose=(0.0, 0.0, 0.0),
    record_every: int = 1,
    validation_eps: float = 1e-4,
    terrain: FrictionField | None = None,
    _phys: np.ndarray | None = None,
) -> Trajectory:
    """Simulate one robot driven by a table of actuator targets.

    Parameters
    ----------
    params : the robot.
    targets : (T, n, 2) left and right target lengths (m), in [l_min, l_max]; row t is
        held for ``dt_control`` s and passed through the actuator model.
    dt_control : s, > 0. It is cut into ``params.substeps(dt_control)`` equal physics steps.
    model : ``"dynamic"`` (the paper's model, default), ``"kinematic"`` (docs/model.md,
        "Kinematic model") or ``"explicit"`` (validation only: RK4 with tanh(u /
        validation_eps) friction and a step of eps / (4 g xi_max); records once per control
        interval).
    initial_pose : head (x m, y m, heading rad); the robot starts at rest, relaxed.
    record_every : record every this many physics steps (>= 1).
    terrain : a :class:`earthworm_gym.terrain.FrictionField` under the robot (dynamic
        model only: the field scales friction forces, which the kinematic model does not
        have), or None for the uniform floor of ``params``.

    Returns
    -------
    Trajectory
    """
    if not isinstance(params, RobotParams):
        raise ValueError(f"params must be a RobotParams, got {type(params).__name__}")
    one_of("model", model, MODEL_NAMES)
    integer("record_every", record_every, low=1)
    if terrain is not None:
        if not isinstance(terrain, FrictionField):
            raise ValueError(f"terrain must be a FrictionField or None, got "
                             f"{type(terrain).__name__} (a generator: draw a field with "
                             "its .sample(rng))")
        error = terrain_model_error(model, terrain)
        if error is not None:
            raise ValueError(error)
    tg = validate_targets(params, targets)
    T = tg.shape[0]
    n = params.n_segments
    tg2 = tg.reshape(T, 2 * n)
    p = params.to_array() if _phys is None else np.ascontiguousarray(_phys, dtype=np.float64)
    body, plan = relaxed_state(params, initial_pose)

    if model == "explicit":
        positive("validation_eps", validation_eps)
        xi_max = max(params.xi_tp, params.xi_tn, params.xi_n)
        n_sub = params.substeps(dt_control)  # checks dt_control
        n_sub = max(n_sub, math.ceil(dt_control / (validation_eps / (4.0 * params.gravity * xi_max))))
        h = dt_control / n_sub
        y = np.zeros(7)
        y[:3] = body[:3]
        rec_y = np.empty((T + 1, 7))
        explicit_rollout(p, y, plan, tg2, h, n_sub, validation_eps, n_sub, rec_y)
        K = T + 1
        rec_body = np.zeros((K, BODY_SIZE))
        rec_body[:, :5] = rec_y[:, :5]
        rec_s = np.empty((K, 2 * n))
        # actuator lengths at the control instants, replayed through the same actuator model
        _, plan2 = relaxed_state(params, initial_pose)
        rec_s[0] = params.length_relaxed
        rec_sd = np.zeros_like(rec_s)
        sound = np.ones(2 * n)  # every actuator at its full speed limit
        for t in range(T):
            set_targets(plan2, tg2[t], params.actuator_speed, params.actuator_accel, sound)
            advance(plan2, dt_control)
            shape_at(plan2, 0.0, params.actuator_accel, rec_s[t + 1], rec_sd[t + 1])
        # head angular velocity from the recorded angular momentum: w = (L - k) / I
        inertia, km = inertia_terms(params, rec_s, rec_sd)
        rec_body[:, 5] = (rec_y[:, 5] - km) / inertia
        rec_diss = rec_y[:, 6].copy()
        endings = None
        time = np.arange(K) * dt_control
    else:
        n_sub = params.substeps(dt_control)
        h = dt_control / n_sub
        K = 1 + (T * n_sub) // record_every
        rec_body = np.empty((K, BODY_SIZE))
        rec_s = np.empty((K, 2 * n))
        rec_sd = np.empty((K, 2 * n))
        rec_diss = np.empty(K)
        if terrain is None:  # the flat floor: the kernel compiled without the field lookup
            grid = geom = None
        else:
            grid, geom = np.array(terrain.grid), np.array(terrain.geom)  # writable: one
            # compiled kernel for every caller (Numba types read-only arrays apart)
        endings = np.zeros(len(STATUS_NAMES), dtype=np.int64)  # none on the kinematic model
        if model == "dynamic":
            start = body.copy(), plan.copy()
            # the fast path first; where a step needs the friction solve's rare stages (a
            # few in a million), from the start again with the whole solve (compiled then)
            if rollout(p, body, plan, tg2, h, n_sub, record_every, rec_body, rec_s, rec_sd,
                       rec_diss, grid, geom, endings, None):
                body[:], plan[:] = start
                rollout(p, body, plan, tg2, h, n_sub, record_every, rec_body, rec_s, rec_sd,
                        rec_diss, grid, geom, endings, True)
        else:
            rollout_kinematic(p, body, plan, tg2, h, n_sub, record_every, rec_body, rec_s,
                              rec_sd, rec_diss)
        time = np.arange(K) * (record_every * h)

    plate_xy = np.empty((K, n + 1, 2))
    plate_heading = np.empty((K, n + 1))
    records_to_plates(p, rec_body, rec_s, plate_xy, plate_heading)
    return Trajectory(
        params=params,
        model=model,
        dt_control=float(dt_control),
        physics_dt=float(h),
        time=time,
        head_xy=plate_xy[:, 0, :].copy(),
        head_heading=plate_heading[:, 0].copy(),
        com_xy=rec_body[:, :2].copy(),
        com_velocity=rec_body[:, 3:5].copy(),
        angular_velocity=rec_body[:, 5].copy(),
        plate_xy=plate_xy,
        plate_heading=plate_heading,
        lengths=rec_s.reshape(K, n, 2),
        length_rates=rec_sd.reshape(K, n, 2),
        dissipation=rec_diss,
        smoothed_steps=0 if endings is None else int(endings[STATUS_SMOOTHED]),
        friction_endings={} if endings is None or model != "dynamic"
        else {name: int(c) for name, c in zip(STATUS_NAMES, endings, strict=True)},
    )
