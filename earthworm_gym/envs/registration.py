"""The task registry: one :class:`EnvEntry` per environment id, registered with Gymnasium
when this module is imported (that is on ``import earthworm_gym``).

| id | single environment | vector environment | max_episode_steps |
|---|---|---|---|
| ``earthworm_gym/Straight-v0`` | ``StraightEnv`` | ``StraightVectorEnv`` | 300 (30 s) |
| ``earthworm_gym/Turn-v1`` | ``TurnV1Env`` | ``TurnV1VectorEnv`` | 600 (60 s) |
| ``earthworm_gym/Turn-v0`` | ``TurnEnv`` | ``TurnVectorEnv`` | 600 (60 s) |
| ``earthworm_gym/Waypoint-v0`` | ``WaypointEnv`` | ``WaypointVectorEnv`` | 1000 (100 s) |
| ``earthworm_gym/StraightTerrain-v0`` | ``StraightEnv`` | ``StraightVectorEnv`` | 300 (30 s) |
| ``earthworm_gym/StraightFault-v0`` | ``StraightEnv`` | ``StraightVectorEnv`` | 300 (30 s) |
| ``earthworm_gym/Command-v0`` | ``CommandEnv`` | ``CommandVectorEnv`` | 600 (60 s) |

(seconds at the default dt = 0.1 s.) Turn-v1 scores the body heading (the plates' mean
heading) where Turn-v0 scores the head plate's; v0 stays registered, unchanged, for the
policies trained on it. StraightTerrain-v0 is Straight on random terrain: each episode,
each robot draws a field of friction patches or of stripes across its path
(:data:`STRAIGHT_TERRAIN`, :mod:`earthworm_gym.terrain`), for training robust gaits; its
``terrain`` keyword argument replaces that default. StraightFault-v0 is Straight with
failing actuators: in 4 episodes of 5 one actuator fault, stuck or slowed
(:data:`STRAIGHT_FAULTS`, :mod:`earthworm_gym.faults`), for training control that holds
the line; its ``actuator_faults`` keyword argument replaces that default.
Command-v0 follows a commanded forward
speed and yaw rate of the body that change at random times (or by a schedule given to
``reset``).

A task is its module (Numba kernels, a :class:`~earthworm_gym.envs.core.Task`, an
:class:`~earthworm_gym.envs.base.EarthwormEnv` subclass) plus one :class:`EnvEntry` given
to :func:`register_task`, which

* registers the id with Gymnasium (entry points derived from the classes);
* builds the vector class (:func:`~earthworm_gym.envs.vector.vector_env_class`, e.g.
  ``StraightVectorEnv``, bound in the task's module);
* records the entry in :data:`REGISTRY`, where ``agents`` reads what it evaluates and
  trains by (:class:`Evaluation`: metrics, training metric and its threshold, baselines,
  the goal the plots draw). The package itself never reads ``evaluation``.

``gym.make(id, **kwargs)`` wraps the single environment in ``TimeLimit``;
``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)``
builds the native vector environment, which receives ``max_episode_steps`` (from the
spec, or from the caller's kwargs) and handles truncation itself. docs/environments.md
shows how to add a task.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import gymnasium as gym

from .. import checks
from . import command, straight, turn, waypoint
from .base import EarthwormEnv
from .vector import EarthwormVectorEnv, vector_env_class

__all__ = ["BUILTIN_ENTRIES", "CONTROLLERS", "ENV_IDS", "GOALS", "REGISTRY", "STRAIGHT_TERRAIN",
           "BaselineSpec", "EnvEntry", "Evaluation", "Threshold", "entry_for", "register_envs",
           "register_task"]

#: StraightTerrain-v0's terrain: per episode, random patches (factors 0.2 to 2) or stripes
#: (0.3 and 1.5, 0.3 m wide) across the path, with equal probability.
STRAIGHT_TERRAIN = {"kind": "mixture", "of": [{"kind": "patches"}, {"kind": "stripes"}]}

#: StraightFault-v0's actuator faults: in 4 episodes of 5 one actuator fault
#: (``earthworm_gym.faults.FaultGenerator``'s defaults: any segment, left, right or both
#: sides, stuck at a command uniform in [-1, 1] or slowed to 0.2-0.8 of its speed).
STRAIGHT_FAULTS = {"probability": 0.8}

#: Hand-designed controllers a baseline can use (``earthworm_gym.policies``) -> the number
#: of gaits each takes: ``gait`` (``GaitPolicy``, one open-loop gait), ``turn``
#: (``TurnController``, a left-turning gait and its mirror), ``waypoint``
#: (``WaypointController``, a straight gait, a left-turning gait and its mirror), ``heading``
#: (``HeadingFeedbackController``, a straight gait steered back onto the goal axis),
#: ``command`` (``CommandController``, none: its gait library is package data).
CONTROLLERS = MappingProxyType({"gait": 1, "turn": 1, "waypoint": 2, "heading": 1,
                                "command": 0})
#: Kinds of goal a task sets, as the evaluation's trajectory plot draws them: ``axis``
#: (move along the start heading), ``heading`` (turn to a target heading), ``waypoints``
#: (reach a sequence of waypoints), ``command`` (follow commanded speeds).
GOALS = ("axis", "heading", "waypoints", "command")


@dataclasses.dataclass(frozen=True)
class BaselineSpec:
    """One hand-designed baseline of a task (plain data, read by ``agents``).

    Attributes
    ----------
    name : its key in the evaluation's tables.
    controller : a key of :data:`CONTROLLERS`.
    gaits : the gaits the controller gets, as many as :data:`CONTROLLERS` says: preset
        names (``earthworm_gym.gaits.preset``) or, with ``searched``, gait-search
        results: ``discrete`` / ``phase`` (the fastest straight gait of that family),
        ``straight`` (the faster of the two), ``turn`` (the fastest left-turning gait).
    searched : the gaits come from the gait search; the baseline is left out when the
        search did not run or found none of them.
    optimized : the gaits are the committed optimisation results that
        ``agents.optimize_gait.load_result`` reads, ``agents/data/optimized_gaits/<name>.json``
        (CMA-ES: ``straight``, ``turn`` on the flat floor, ``straight_terrain`` on
        StraightTerrain-v0's floors; ``straight_table``, ``turn_table``: the steepest-ascent
        tables of ``benchmarks/straight_ceiling.py --actuators`` and
        ``benchmarks/turn_table.py``); the baseline is left out for a
        robot with another number of segments.
    score : its value of the task's training metric on the registered environment (the
        default robot and options), where a :class:`Threshold` refers to it; None: not
        recorded (docs/results.md has the measured tables).
    options : keyword arguments of the controller, ``((name, number), ...)`` (the ``turn``
        controller's ``tolerance_deg`` and ``resume_deg``), tuned for its gaits off the
        evaluation episodes; empty: the controller's defaults.
    """

    name: str
    controller: str
    gaits: tuple[str, ...]
    searched: bool = False
    optimized: bool = False
    score: float | None = None
    options: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        checks.one_of("BaselineSpec.controller", self.controller, CONTROLLERS)
        if self.searched and self.optimized:
            raise ValueError(f"BaselineSpec {self.name!r}: searched or optimized, not both")
        if len(self.gaits) != CONTROLLERS[self.controller]:
            raise ValueError(f"BaselineSpec.gaits = {self.gaits!r}: the {self.controller!r} "
                             f"controller takes {CONTROLLERS[self.controller]} gait(s)")
        if self.score is not None:
            object.__setattr__(self, "score", checks.finite_real(
                f"BaselineSpec {self.name!r}: score", self.score))
        if self.options and self.controller != "turn":
            raise ValueError(f"BaselineSpec {self.name!r}: options are for the 'turn' controller, "
                             f"not {self.controller!r}")
        for key, value in self.options:
            if key not in ("tolerance_deg", "resume_deg"):
                raise ValueError(f"BaselineSpec {self.name!r}: option {key!r}: must be "
                                 "'tolerance_deg' or 'resume_deg'")
            checks.positive(f"BaselineSpec {self.name!r}: option {key}", value)


@dataclasses.dataclass(frozen=True)
class Threshold:
    """The level of a task's training metric a run must reach: ``fraction`` of the
    ``score`` of the baseline named ``of`` (e.g. 95 % of the best gait's speed), or, with
    ``of=None``, ``fraction`` itself (e.g. a success rate of 0.95)."""

    fraction: float
    of: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "fraction", checks.finite_real("Threshold.fraction",
                                                                self.fraction))

    def value(self, baselines: tuple[BaselineSpec, ...]) -> float:
        """The level, on the training metric's scale (the baseline's ``score`` times
        ``fraction``)."""
        if self.of is None:
            return self.fraction
        found = [b for b in baselines if b.name == self.of]
        if not found or found[0].score is None:
            raise ValueError(f"Threshold.of = {self.of!r}: must name a baseline with a score, "
                             f"one of {[b.name for b in baselines if b.score is not None]}")
        return self.fraction * found[0].score


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """What ``agents`` evaluates and trains a task by (plain data; the callables that
    compute the metrics live in ``agents``, keyed by the metric keys).

    Attributes
    ----------
    metrics : ``[(key, table header, format)]`` the evaluation reports, in table order.
    headline : ``(key, label, higher is better)`` of the metric results are judged by.
    training_metric : the key of the metric ``agents.train`` logs per evaluation (the
        mean over episodes; the keys ``agents.tasks.TRAINING_METRICS`` computes).
    rank_by_episode_length : break ties of ``training_metric`` by the shorter mean
        episode (tasks whose success ends the episode).
    search_kinds : the gait-search kinds (``agents.gait_search``) whose best gaits drive
        the hand-designed baselines.
    goal : a key of :data:`GOALS`: what the evaluation's trajectory plot draws.
    baselines : the hand-designed baselines, in table order.
    period_metrics : metrics that need the gait period (s).
    threshold : the level of ``training_metric`` a run must reach (sweeps and learning
        curves report the steps and wall time to it); None: none.
    """

    metrics: tuple[tuple[str, str, str], ...]
    headline: tuple[str, str, bool]
    training_metric: str
    rank_by_episode_length: bool
    search_kinds: tuple[str, ...]
    goal: str
    baselines: tuple[BaselineSpec, ...]
    period_metrics: tuple[str, ...] = ()
    threshold: Threshold | None = None

    def __post_init__(self) -> None:
        keys = [key for key, _, _ in self.metrics]
        checks.one_of("Evaluation.goal", self.goal, GOALS)
        for field, names in (("headline", (self.headline[0],)),
                             ("period_metrics", self.period_metrics)):
            unknown = sorted(set(names) - set(keys))
            if unknown:
                raise ValueError(f"Evaluation.{field}: {unknown} are not among the metrics "
                                 f"{keys}")
        names = [b.name for b in self.baselines]
        if len(set(names)) != len(names):
            raise ValueError(f"Evaluation.baselines: names must be distinct, got {names}")
        if self.threshold is not None:
            self.threshold.value(self.baselines)  # names a baseline with a score

    @property
    def threshold_value(self) -> float | None:
        """:attr:`threshold` on the training metric's scale (None: no threshold)."""
        return None if self.threshold is None else self.threshold.value(self.baselines)


@dataclasses.dataclass(frozen=True)
class EnvEntry:
    """One registered environment id: everything the package and ``agents`` need of it.

    Attributes
    ----------
    id : the Gymnasium id (``namespace/Name-vN``).
    env : the single environment class (an :class:`EarthwormEnv` subclass; its
        ``task_class`` is the task). Its vector class is built from it.
    max_episode_steps : the registered time limit (control steps), >= 1.
    kwargs : default keyword arguments of the id (a caller's keywords override them).
    name : the task's short name in ``agents`` (``earthworm-evaluate --task``); None: not
        evaluated by ``agents``.
    evaluation : what ``agents`` reports and trains by (needs ``name``); None: nothing.
    """

    id: str
    env: type[EarthwormEnv]
    max_episode_steps: int
    kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    name: str | None = None
    evaluation: Evaluation | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or "-v" not in self.id:
            raise ValueError(f"EnvEntry.id = {self.id!r}: must be a Gymnasium id "
                             "'namespace/Name-vN'")
        if not (isinstance(self.env, type) and issubclass(self.env, EarthwormEnv)):
            raise ValueError(f"EnvEntry.env = {self.env!r}: must be an EarthwormEnv subclass")
        object.__setattr__(self, "max_episode_steps", checks.integer(
            "EnvEntry.max_episode_steps", self.max_episode_steps, low=1))
        if not isinstance(self.kwargs, Mapping):
            raise ValueError(f"EnvEntry.kwargs = {self.kwargs!r}: must be a mapping")
        if self.evaluation is not None and not self.name:
            raise ValueError(f"EnvEntry {self.id!r}: an evaluation needs a name")

    @property
    def vector_env(self) -> type[EarthwormVectorEnv]:
        """The native vector class (built on registration)."""
        return vector_env_class(self.env, self.max_episode_steps)

    @property
    def task_class(self) -> type:
        """The task class (``env.task_class``)."""
        return self.env.task_class


#: The registered entries by id (read-only; :func:`register_task` adds to it).
_ENTRIES: dict[str, EnvEntry] = {}
REGISTRY: Mapping[str, EnvEntry] = MappingProxyType(_ENTRIES)


def _address(cls: type) -> str:
    """``module:qualname``, the entry-point string of ``cls``."""
    return f"{cls.__module__}:{cls.__qualname__}"


def register_task(entry: EnvEntry) -> EnvEntry:
    """Register ``entry``: its Gymnasium id (entry points from its classes), its vector
    class and its :data:`REGISTRY` record. Registering the same entry again does nothing;
    another entry under a registered id raises ``ValueError``."""
    if not isinstance(entry, EnvEntry):
        raise ValueError(f"register_task needs an EnvEntry, got {type(entry).__name__}")
    known = _ENTRIES.get(entry.id)
    if known is not None:
        if known != entry:
            raise ValueError(f"{entry.id!r} is registered already, with another entry")
        return known
    if entry.name is not None:
        taken = [e.id for e in _ENTRIES.values() if e.name == entry.name]
        if taken:
            raise ValueError(f"EnvEntry.name = {entry.name!r} is taken by {taken[0]!r}")
    vector = entry.vector_env
    if entry.id not in gym.registry:
        gym.register(
            id=entry.id,
            entry_point=_address(entry.env),
            vector_entry_point=_address(vector),
            max_episode_steps=entry.max_episode_steps,
            kwargs=dict(entry.kwargs),
        )
    _ENTRIES[entry.id] = entry
    return entry


def entry_for(env_id: str) -> EnvEntry:
    """The :class:`EnvEntry` of ``env_id``."""
    if env_id not in _ENTRIES:
        raise ValueError(f"env id {env_id!r} is not registered; registered: {list(_ENTRIES)}")
    return _ENTRIES[env_id]


# ----------------------------------------------------------------------------- the tasks
_STRAIGHT_EVALUATION = Evaluation(
    metrics=(
        ("speed_mm_s", "speed (mm/s)", ".2f"),
        ("speed_bl_per_period", "speed (BL/period)", ".4f"),
        ("speed_bl_per_s", "speed (BL/s)", ".4f"),
        ("lateral_drift_pct", "lateral drift (%)", ".2f"),
        ("cost_of_transport", "CoT", ".3f"),
    ),
    headline=("speed_mm_s", "speed (mm/s)", True),
    training_metric="speed_mm_s",
    rank_by_episode_length=False,
    search_kinds=("straight",),
    goal="axis",
    baselines=(
        BaselineSpec("rectilinear", "gait", ("rectilinear",)),
        BaselineSpec("sidewinding", "gait", ("sidewinding",)),
        BaselineSpec("search_discrete", "gait", ("discrete",), searched=True),
        # the best grid-searched gait (0.8 s square wave, all segments together; the
        # CMA-ES search finds the same), mm/s over a 30 s episode
        BaselineSpec("search_phase", "gait", ("phase",), searched=True, score=145.63),
        BaselineSpec("cmaes", "gait", ("straight",), optimized=True),
        # the fastest open-loop gait known: a full-stroke table whose head and tail
        # segments time their left and right actuators apart (149.89 mm/s;
        # benchmarks/straight_ceiling.py --actuators)
        BaselineSpec("table", "gait", ("straight_table",), optimized=True),
    ),
    period_metrics=("speed_bl_per_period",),
    threshold=Threshold(0.95, of="search_phase"),
)

# StraightTerrain-v0: Straight's metrics, baselines and bar, and the robust open-loop
# baseline: the CMA-ES gait optimised on the terrain distribution (docs/results.md)
_STRAIGHT_TERRAIN_EVALUATION = dataclasses.replace(
    _STRAIGHT_EVALUATION,
    baselines=(*_STRAIGHT_EVALUATION.baselines,
               BaselineSpec("cmaes_terrain", "gait", ("straight_terrain",), optimized=True)))

# Turn-v1 and Turn-v0: judged by the same metrics and baselines
_TURN_EVALUATION = Evaluation(
    metrics=(
        ("success_rate", "success rate", ".2f"),
        ("time_to_goal_s", "time to goal (s)", ".1f"),
        ("turning_radius_m", "turning radius (m)", ".3f"),
        ("final_heading_error_deg", "final heading error (deg)", ".2f"),
    ),
    headline=("time_to_goal_s", "time to goal (s)", False),
    training_metric="success_rate",
    rank_by_episode_length=True,
    search_kinds=("turn",),
    goal="heading",
    baselines=(
        BaselineSpec("circular_left", "turn", ("circular_left",)),
        BaselineSpec("search_turn", "turn", ("turn",), searched=True),
        BaselineSpec("cmaes_turn", "turn", ("turn",), optimized=True),
        # the CMA-ES turning gait tabulated and improved entry by entry (24.9 against 20.3
        # deg/s), the controller's tolerance and hysteresis tuned for it on episodes 1000-1039
        # (benchmarks/turn_table.py --tune-controller; the defaults, 2 and 4 deg, fail half)
        BaselineSpec("table_turn", "turn", ("turn_table",), optimized=True,
                     options=(("tolerance_deg", 3.0), ("resume_deg", 5.0))),
    ),
    threshold=Threshold(0.95),  # the success rate the recipe aims at
)

_WAYPOINT_EVALUATION = Evaluation(
    metrics=(
        ("success_rate", "success rate", ".2f"),
        ("waypoints_reached", "waypoints reached", ".2f"),
        ("time_per_waypoint_s", "time per waypoint (s)", ".1f"),
        ("path_ratio", "path / straight-line", ".3f"),
    ),
    headline=("time_per_waypoint_s", "time per waypoint (s)", False),
    training_metric="success_rate",
    rank_by_episode_length=True,
    search_kinds=("straight", "turn"),
    goal="waypoints",
    baselines=(
        BaselineSpec("presets", "waypoint", ("rectilinear", "circular_left")),
        BaselineSpec("search", "waypoint", ("straight", "turn"), searched=True),
        BaselineSpec("cmaes", "waypoint", ("straight", "turn"), optimized=True),
        # the tables: the fastest straight gait known and the faster turning table
        BaselineSpec("table", "waypoint", ("straight_table", "turn_table"), optimized=True),
    ),
    threshold=Threshold(0.9),  # the success rate the recipe aims at
)

# StraightFault-v0: Straight's metrics and baselines, and the closed-loop hand-designed
# baseline: the best straight gait with heading feedback (docs/results.md, faults)
_STRAIGHT_FAULT_EVALUATION = dataclasses.replace(
    _STRAIGHT_EVALUATION,
    baselines=(*_STRAIGHT_EVALUATION.baselines,
               BaselineSpec("heading_feedback", "heading", ("straight",), optimized=True)))

# Command-v0: the tracking errors of the window-averaged speeds against their targets, the
# time to settle after a command change, energy per metre, drift under zero commands; the
# training metric the mean tracking reward per step
_COMMAND_EVALUATION = Evaluation(
    metrics=(
        ("speed_rms_error_mm_s", "speed RMS error (mm/s)", ".1f"),
        ("yaw_rate_rms_error_deg_s", "yaw rate RMS error (deg/s)", ".2f"),
        ("settle_time_s", "settle time (s)", ".2f"),
        ("energy_per_metre_j_m", "energy per metre (J/m)", ".3f"),
        ("hold_drift_mm_s", "drift while held (mm/s)", ".2f"),
    ),
    headline=("speed_rms_error_mm_s", "speed RMS error (mm/s)", False),
    training_metric="tracking_reward",
    rank_by_episode_length=False,
    search_kinds=(),
    goal="command",
    baselines=(BaselineSpec("command_controller", "command", ()),),
)

#: The package's own entries, in the order of the table above.
BUILTIN_ENTRIES = (
    EnvEntry("earthworm_gym/Straight-v0", straight.StraightEnv, straight.MAX_EPISODE_STEPS,
             name="straight", evaluation=_STRAIGHT_EVALUATION),
    EnvEntry("earthworm_gym/Turn-v1", turn.TurnV1Env, turn.MAX_EPISODE_STEPS,
             name="turn", evaluation=_TURN_EVALUATION),
    EnvEntry("earthworm_gym/Turn-v0", turn.TurnEnv, turn.MAX_EPISODE_STEPS,
             name="turn_v0", evaluation=_TURN_EVALUATION),
    EnvEntry("earthworm_gym/Waypoint-v0", waypoint.WaypointEnv, waypoint.MAX_EPISODE_STEPS,
             name="waypoint", evaluation=_WAYPOINT_EVALUATION),
    EnvEntry("earthworm_gym/StraightTerrain-v0", straight.StraightEnv,
             straight.MAX_EPISODE_STEPS, kwargs={"terrain": STRAIGHT_TERRAIN},
             name="straight_terrain", evaluation=_STRAIGHT_TERRAIN_EVALUATION),
    EnvEntry("earthworm_gym/StraightFault-v0", straight.StraightEnv,
             straight.MAX_EPISODE_STEPS, kwargs={"actuator_faults": STRAIGHT_FAULTS},
             name="straight_fault", evaluation=_STRAIGHT_FAULT_EVALUATION),
    EnvEntry("earthworm_gym/Command-v0", command.CommandEnv, command.MAX_EPISODE_STEPS,
             name="command", evaluation=_COMMAND_EVALUATION),
)

#: The package's registered ids.
ENV_IDS = tuple(entry.id for entry in BUILTIN_ENTRIES)


def register_envs() -> None:
    """Register the package's entries (:data:`BUILTIN_ENTRIES`; idempotent)."""
    for entry in BUILTIN_ENTRIES:
        register_task(entry)


register_envs()
