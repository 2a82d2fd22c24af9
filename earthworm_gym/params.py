"""The one validated parameter object of the robot: :class:`RobotParams`.

Every physical and numerical number that the physics uses comes from a
``RobotParams``. Its defaults are the package data ``earthworm_gym/data/robot.yaml``
(``configs/robot.yaml`` is the same file, the documented copy to edit), which says for
each number whether it is from the literature or assumed (docs/model.md, "Parameters").
The kernels never see this object: they take the plain float64 array of
:meth:`RobotParams.to_array`, indexed by the ``P_*`` constants below.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .checks import finite_real, positive
from .yaml_files import load_yaml

#: The default robot, package data of ``earthworm_gym`` (``configs/robot.yaml`` in the
#: repository is the same file: a documented copy to edit and pass to :meth:`RobotParams.from_yaml`).
DEFAULT_ROBOT_YAML = Path(str(resources.files("earthworm_gym") / "data" / "robot.yaml"))

#: Largest number of segments the kernels take: they keep their scratch arrays on the
#: stack, with room for this many (earthworm_gym/physics/stack.py). Not a physical limit.
MAX_SEGMENTS = 64

# Layout of the packed per-robot parameter row handed to the Numba kernels.
P_MASS = 0
P_RADIUS = 1
P_INERTIA = 2
P_GRAVITY = 3
P_XI_TP = 4
P_XI_TN = 5
P_XI_N = 6
P_V_MAX = 7
P_A_MAX = 8
P_L_MIN = 9
P_L_MAX = 10
P_SMOOTHING = 11
P_MAX_ITER = 12
P_TOL = 13
P_KIN_FRACTION = 14
P_KIN_W_ANCHOR = 15
P_KIN_W_FORMING = 16
P_KIN_W_FREE = 17
N_PARAMS = 18


@dataclasses.dataclass(frozen=True)
class RobotParams:
    """Parameters of the metameric earthworm-like robot (SI units).

    Build with :meth:`default`, :meth:`from_yaml`, :meth:`from_dict` or
    :meth:`replace`; every constructor validates and raises ``ValueError``
    naming the field, its value and the allowed range.
    """

    n_segments: int
    plate_radius: float  # m, r
    plate_mass: float  # kg, m
    plate_inertia: float | None  # kg m^2, J; None -> m r^2 / 3
    length_relaxed: float  # m, l_max
    length_contracted: float  # m, l_min
    actuator_speed: float  # m/s, v_max
    actuator_accel: float  # m/s^2, a_max
    xi_tp: float
    xi_tn: float
    xi_n: float
    gravity: float  # m/s^2
    gait_state_duration: float  # s
    physics_dt: float  # s, largest physics step
    friction_smoothing: float  # m/s
    solver_max_iter: int
    contact_tolerance: float
    kinematic_contracted_fraction: float
    kinematic_weight_anchor: float
    kinematic_weight_forming: float
    kinematic_weight_free: float

    # ------------------------------------------------------------------ construction
    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "plate_inertia" and v is None:
                continue
            finite_real(f"RobotParams.{f.name}", v)  # the value is kept as given
        for name in ("n_segments", "solver_max_iter"):
            v = getattr(self, name)
            if float(v) != int(v):  # a whole float (6.0, as YAML may give) is accepted
                raise ValueError(f"RobotParams.{name} = {v!r}: must be an integer")
            object.__setattr__(self, name, int(v))
        if not 1 <= self.n_segments <= MAX_SEGMENTS:
            raise ValueError(f"RobotParams.n_segments = {self.n_segments}: must be in "
                             f"[1, {MAX_SEGMENTS}]")
        if self.solver_max_iter < 1:
            raise ValueError(f"RobotParams.solver_max_iter = {self.solver_max_iter}: must be >= 1")
        for name in (
            "plate_radius", "plate_mass", "length_relaxed", "length_contracted",
            "actuator_speed", "actuator_accel", "xi_tp", "xi_tn", "xi_n", "gravity",
            "gait_state_duration", "physics_dt", "friction_smoothing", "contact_tolerance",
            "kinematic_contracted_fraction", "kinematic_weight_anchor",
            "kinematic_weight_forming", "kinematic_weight_free",
        ):
            positive(f"RobotParams.{name}", getattr(self, name))
        if self.plate_inertia is not None:
            positive("RobotParams.plate_inertia", self.plate_inertia)
        if self.length_contracted >= self.length_relaxed:
            raise ValueError(
                f"RobotParams.length_contracted = {self.length_contracted!r}: must be < "
                f"length_relaxed = {self.length_relaxed!r}"
            )
        stroke = self.length_relaxed - self.length_contracted
        if stroke >= 4.0 * self.plate_radius:
            raise ValueError(
                f"RobotParams stroke length_relaxed - length_contracted = {stroke!r} m: must be "
                f"< 4 * plate_radius = {4.0 * self.plate_radius!r} m, or the segment trapezoid "
                "cannot close (docs/model.md, \"Body kinematics\")"
            )
        if self.kinematic_contracted_fraction >= 1.0:
            raise ValueError(
                "RobotParams.kinematic_contracted_fraction = "
                f"{self.kinematic_contracted_fraction!r}: must be in (0, 1)"
            )
        if self.physics_dt > 0.1:
            raise ValueError(f"RobotParams.physics_dt = {self.physics_dt!r} s: must be in (0, 0.1]")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RobotParams:
        """Build from a mapping holding every field (as ``configs/robot.yaml`` does)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"robot parameters must be a mapping, got {type(data).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(map(repr, set(data) - set(names)))  # repr: keys of any type sort
        if unknown:
            raise ValueError(f"unknown robot parameter(s) [{', '.join(unknown)}]; allowed: "
                             f"{names}")
        missing = [k for k in names if k not in data]
        if missing:
            raise ValueError(f"missing robot parameter(s) {missing}")
        return cls(**{k: data[k] for k in names})

    @classmethod
    def from_yaml(cls, path: str | Path = DEFAULT_ROBOT_YAML, **overrides: Any) -> RobotParams:
        """Load a robot YAML file; ``overrides`` replace single fields."""
        path = Path(path)
        data = load_yaml("robot parameter file", path)
        if not isinstance(data, dict):
            raise ValueError(f"robot parameter file {str(path)!r} must hold a mapping")
        merged = dict(data)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ValueError(f"unknown robot parameter override(s) {unknown}; allowed: "
                             f"{sorted(names)}")
        merged.update(overrides)
        return cls.from_dict(merged)

    @classmethod
    def default(cls, **overrides: Any) -> RobotParams:
        """The default robot (:data:`DEFAULT_ROBOT_YAML`), optionally with overrides."""
        return cls.from_yaml(DEFAULT_ROBOT_YAML, **overrides)

    def replace(self, **overrides: Any) -> RobotParams:
        """A validated copy with some fields changed (unknown names raise ``ValueError``)."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ValueError(f"unknown robot parameter(s) {unknown}; allowed: {sorted(names)}")
        return dataclasses.replace(self, **overrides)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    # ------------------------------------------------------------------ derived
    @property
    def n_plates(self) -> int:
        return self.n_segments + 1

    @property
    def inertia(self) -> float:
        """J in kg m^2 (m r^2 / 3 unless set)."""
        if self.plate_inertia is None:
            return self.plate_mass * self.plate_radius**2 / 3.0
        return float(self.plate_inertia)

    @property
    def stroke(self) -> float:
        """l_max - l_min in m."""
        return self.length_relaxed - self.length_contracted

    @property
    def body_length(self) -> float:
        """Relaxed head-to-tail plate distance n * l_max in m (the unit of 'body lengths')."""
        return self.n_segments * self.length_relaxed

    @property
    def total_mass(self) -> float:
        return self.n_plates * self.plate_mass

    @property
    def xi_min(self) -> float:
        """The smallest friction coefficient, ``min(xi_tp, xi_tn, xi_n)``: a sliding plate
        dissipates at least ``xi_min m g`` per metre it slides, so no motion costs less than
        ``xi_min M g`` per metre the centre of mass travels (the floor of the cost of
        transport, docs/results.md, "The energy frontier")."""
        return min(self.xi_tp, self.xi_tn, self.xi_n)

    def to_array(self) -> np.ndarray:
        """Packed float64 row for the Numba kernels (layout: the ``P_*`` constants)."""
        a = np.empty(N_PARAMS, dtype=np.float64)
        a[P_MASS] = self.plate_mass
        a[P_RADIUS] = self.plate_radius
        a[P_INERTIA] = self.inertia
        a[P_GRAVITY] = self.gravity
        a[P_XI_TP] = self.xi_tp
        a[P_XI_TN] = self.xi_tn
        a[P_XI_N] = self.xi_n
        a[P_V_MAX] = self.actuator_speed
        a[P_A_MAX] = self.actuator_accel
        a[P_L_MIN] = self.length_contracted
        a[P_L_MAX] = self.length_relaxed
        a[P_SMOOTHING] = self.friction_smoothing
        a[P_MAX_ITER] = self.solver_max_iter
        a[P_TOL] = self.contact_tolerance
        a[P_KIN_FRACTION] = self.kinematic_contracted_fraction
        a[P_KIN_W_ANCHOR] = self.kinematic_weight_anchor
        a[P_KIN_W_FORMING] = self.kinematic_weight_forming
        a[P_KIN_W_FREE] = self.kinematic_weight_free
        return a

    def substeps(self, dt_control: float) -> int:
        """Number of equal physics steps in a control interval of ``dt_control`` s."""
        positive("dt_control", dt_control)
        return max(1, math.ceil(dt_control / self.physics_dt - 1e-9))
