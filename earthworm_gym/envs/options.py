"""The environments' constructor contract: :class:`EnvOptions`, validated once.

``StraightEnv(**kwargs)``, ``gym.make(id, **kwargs)`` and their vector twins split their
keyword arguments into the common options below (an :class:`EnvOptions`) and the task's
own arguments (documented with each task). :class:`~earthworm_gym.envs.core.RobotBatch`
takes the same object, so the single environment, the vector environment and the batch
share one signature, one validation and one table (:func:`options_table`, included in
every environment's docstring).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from .. import checks
from ..faults import faults_from_spec
from ..params import RobotParams
from ..physics.dynamics import MODELS
from ..terrain import terrain_from_spec, terrain_model_error

__all__ = ["EnvOptions", "FRICTION_COEFFICIENTS", "options_table", "resolve_params"]

#: Friction coefficients that ``randomize_friction`` may name.
FRICTION_COEFFICIENTS = ("xi_tp", "xi_tn", "xi_n")


def _doc(type_: str, text: str) -> dict[str, str]:
    return {"type": type_, "doc": text}


def resolve_params(params: RobotParams | Mapping[str, Any] | None) -> RobotParams:
    """``params`` as a validated :class:`RobotParams`: ``None`` gives
    ``RobotParams.default()``, a mapping the defaults with those fields overridden."""
    if params is None:
        return RobotParams.default()
    if isinstance(params, RobotParams):
        return params
    if isinstance(params, Mapping):
        return RobotParams.default().replace(**dict(params))
    raise ValueError(
        f"params must be a RobotParams, a dict of overrides or None, got {type(params).__name__}"
    )


def _friction_ranges(spec: Any) -> tuple[tuple[str, float, float, bool], ...]:
    """``randomize_friction`` as ``((coefficient, low, high, is_factor), ...)`` in draw order."""
    if spec is None:
        return ()
    if isinstance(spec, Mapping):
        unknown = sorted(set(spec) - set(FRICTION_COEFFICIENTS))
        if unknown:
            raise ValueError(f"randomize_friction has unknown key(s) {unknown}; "
                             f"allowed: {list(FRICTION_COEFFICIENTS)}")
        return tuple(
            (name, *checks.real_range(f"randomize_friction[{name!r}]", spec[name],
                                      positive_low=True), False)
            for name in FRICTION_COEFFICIENTS if name in spec)
    lo, hi = checks.real_range("randomize_friction", spec, positive_low=True)
    return tuple((name, lo, hi, True) for name in FRICTION_COEFFICIENTS)


@dataclasses.dataclass(frozen=True)
class EnvOptions:
    """Options common to every environment, validated on construction.

    Each field is a keyword argument of the environments (table below, also in each
    environment's docstring). A bad value raises ``ValueError`` naming the field and
    what it allows. ``params`` is stored resolved (a :class:`RobotParams`), the ranges as
    float pairs; :attr:`friction_ranges` is ``randomize_friction`` parsed.
    """

    params: Any = dataclasses.field(default=None, metadata=_doc(
        "RobotParams, dict, None", "the robot; a dict overrides fields of `RobotParams.default()`"))
    dt: float = dataclasses.field(default=0.1, metadata=_doc(
        "float", "control period, s; the physics runs `params.substeps(dt)` steps of "
                 "`dt / n_sub` per control period"))
    model: str = dataclasses.field(default="dynamic", metadata=_doc(
        "str", '`"dynamic"` or `"kinematic"` (docs/model.md)'))
    start_heading: float | None = dataclasses.field(default=None, metadata=_doc(
        "float or None", "fixed start heading, rad; None: uniform in [-pi, pi)"))
    randomize_friction: Any = dataclasses.field(default=None, metadata=_doc(
        "None, pair, dict", "`(low, high)`: xi_tp, xi_tn and xi_n each times an independent "
                            'factor U(low, high) per episode; `{"xi_tp": (low, high), ...}`: '
                            "absolute ranges for the listed coefficients"))
    randomize_mass: tuple[float, float] | None = dataclasses.field(default=None, metadata=_doc(
        "None or pair", "plate mass and inertia times U(low, high) per episode (friction "
                        "m g xi scales too, so the motion does not change; `dissipation` does)"))
    randomize_actuator_speed: tuple[float, float] | None = dataclasses.field(
        default=None, metadata=_doc(
            "None or pair", "actuator speed limit v_max times U(low, high) per episode, one "
                            "factor per robot; observed rates stay divided by the nominal "
                            "v_max, so their bounds become `+-max(1, high)`"))
    randomize_physics_dt: tuple[float, float] | None = dataclasses.field(
        default=None, metadata=_doc(
            "None or pair", "physics step `params.physics_dt` times U(low, high) per episode "
                            "and robot (then `dt / n_sub` for the integer `n_sub = "
                            "params.substeps(dt)` of that step): robustness to the "
                            "integration error; inside [0.05, 1]: never a step longer than "
                            "the validated one, nor 20 times shorter"))
    terrain: Any = dataclasses.field(default=None, metadata=_doc(
        "None, FrictionField, generator, str, dict",
        "the floor (`earthworm_gym.terrain`, dynamic model only): a fixed friction field, or "
        "a generator drawn per robot and episode from its seeded generator; info then has "
        "`friction_factor_1..N`, the factor under each plate"))
    actuator_faults: Any = dataclasses.field(default=None, metadata=_doc(
        "None, ActuatorFault, FaultGenerator, str, dict",
        "actuator faults (`earthworm_gym.faults`): one fixed fault, or a generator drawn per "
        'robot and episode (`"default"`: one fault in 4 of 5 episodes, stuck or slowed); '
        "`reset(options={'actuator_fault': ...})` fixes an episode's; info then has "
        "`fault_segment`, `fault_side`, `fault_kind`, `fault_value`"))
    ctrl_cost_weight: float = dataclasses.field(default=1e-3, metadata=_doc(
        "float", "weight of `reward_ctrl`, >= 0"))
    gait_clock_period: float | None = dataclasses.field(default=None, metadata=_doc(
        "float or None", "add a gait clock of this period to the observation, s"))
    include_pose: bool = dataclasses.field(default=False, metadata=_doc(
        "bool", "add head x, y and the sin and cos of its heading to the observation"))
    observe_floor: bool = dataclasses.field(default=False, metadata=_doc(
        "bool", "add the friction factor under each plate to the observation (`floor_1..N`, "
                "N = n + 1 plates, head first; 1 on the flat floor): a privileged floor "
                "sensor, what a real robot would have to estimate from its plates' slip"))
    observation_history: int = dataclasses.field(default=1, metadata=_doc(
        "int", "the observation is the last k frames, oldest first (k D columns; an "
               "episode's first frames repeat its reset frame; the newest frame keeps the "
               "plain column names, frame j back adds `_prev<j>`), 1 <= k <= 64"))
    render_mode: str | None = dataclasses.field(default=None, metadata=_doc(
        "str or None", '`"human"` or `"rgb_array"` (vector environments: `"rgb_array"`)'))
    render_width: int = dataclasses.field(default=640, metadata=_doc("int", "frame width, pixels"))
    render_height: int = dataclasses.field(default=480, metadata=_doc("int", "frame height, pixels"))
    trail_length: int = dataclasses.field(default=500, metadata=_doc(
        "int", "head positions kept for the drawn trail (only when rendering)"))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "params", resolve_params(self.params))
        set_(self, "dt", checks.positive("dt", self.dt))
        checks.one_of("model", self.model, sorted(MODELS))
        if self.start_heading is not None:
            set_(self, "start_heading", checks.finite_real("start_heading", self.start_heading))
        set_(self, "_friction", _friction_ranges(self.randomize_friction))
        if self.randomize_physics_dt is not None:
            set_(self, "randomize_physics_dt", checks.real_range(
                "randomize_physics_dt", self.randomize_physics_dt, lo_bound=0.05, hi_bound=1.0))
        for name in ("randomize_mass", "randomize_actuator_speed"):
            value = getattr(self, name)
            if value is not None:
                set_(self, name, checks.real_range(name, value, positive_low=True))
        set_(self, "terrain", terrain_from_spec(self.terrain))
        error = terrain_model_error(self.model, self.terrain)
        if error is not None:
            raise ValueError(error)
        faults = faults_from_spec(self.actuator_faults)
        set_(self, "actuator_faults", None if faults is None else
             faults.check_segments(self.params.n_segments))
        set_(self, "ctrl_cost_weight", checks.non_negative("ctrl_cost_weight",
                                                           self.ctrl_cost_weight))
        if self.gait_clock_period is not None:
            set_(self, "gait_clock_period", checks.positive("gait_clock_period",
                                                            self.gait_clock_period))
        set_(self, "include_pose", checks.boolean("include_pose", self.include_pose))
        set_(self, "observe_floor", checks.boolean("observe_floor", self.observe_floor))
        set_(self, "observation_history", checks.integer(
            "observation_history", self.observation_history, low=1, high=64))
        for name in ("render_width", "render_height"):
            set_(self, name, checks.integer(name, getattr(self, name), low=1))
        set_(self, "trail_length", checks.integer("trail_length", self.trail_length, low=0))

    @property
    def friction_ranges(self) -> tuple[tuple[str, float, float, bool], ...]:
        """``randomize_friction`` as ``((coefficient, low, high, is_factor), ...)``, in the
        order the coefficients are drawn (xi_tp, xi_tn, xi_n)."""
        return self._friction  # type: ignore[attr-defined]

    @property
    def drawn_trail_length(self) -> int:
        """Trail kept per robot: ``trail_length`` when rendering, else 0."""
        return self.trail_length if self.render_mode is not None else 0

    @classmethod
    def split(cls, kwargs: Mapping[str, Any]) -> tuple[EnvOptions, dict[str, Any]]:
        """``(EnvOptions of the common keys, the other keys)``: an environment's keyword
        arguments split into options and the task's arguments."""
        names = {f.name for f in dataclasses.fields(cls)}
        common = {k: v for k, v in kwargs.items() if k in names}
        return cls(**common), {k: v for k, v in kwargs.items() if k not in names}


def options_table() -> str:
    """The Markdown table of :class:`EnvOptions` (parameter, type, default, description)."""
    rows = ["| Parameter | Type | Default | Description |", "|---|---|---|---|"]
    for f in dataclasses.fields(EnvOptions):
        rows.append(f"| `{f.name}` | {f.metadata['type']} | `{f.default!r}` | {f.metadata['doc']} |")
    return "\n".join(rows)


EnvOptions.__doc__ = (EnvOptions.__doc__ or "") + "\n" + "\n".join(
    "    " + line for line in options_table().splitlines()) + "\n"
