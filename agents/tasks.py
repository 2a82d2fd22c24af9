"""The task registry: what ``agents`` and ``benchmarks`` know about each task, in one place.

One :class:`TaskSpec` per task (``straight``, ``turn``, ``turn_v0``, ``waypoint``; ``turn`` is
Turn-v1, which scores the body heading, ``turn_v0`` the head plate's Turn-v0, kept for the
policies trained on it): its environment id,
the metrics its evaluation reports (in table order), its headline metric, the metric that
training logs and ranks its evaluations by, the kind of goal it sets, and the
hand-designed baselines it is compared with (:class:`BaselineSpec`, and the gait-search
kinds whose best gaits drive them). Code that differs by task reads these fields instead
of branching on the task's name.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["CONTROLLERS", "GOALS", "TASKS", "BaselineSpec", "TaskSpec", "task_for_env_id",
           "task_spec"]


def _speed_mm_s(infos: Sequence[dict[str, Any]], dt: float) -> float:
    """Centre of mass along the goal direction over the episode, mm/s."""
    return 1e3 * float(infos[-1]["forward_distance"]) / (len(infos) * dt)


def _success(infos: Sequence[dict[str, Any]], dt: float) -> float:
    """1.0 if the episode ended in success, else 0.0."""
    return float(bool(infos[-1].get("is_success", False)))


#: Hand-designed controllers a baseline can use (``earthworm_gym.policies``) -> the number
#: of gaits each takes: ``gait`` (``GaitPolicy``, one open-loop gait), ``turn``
#: (``TurnController``, a left-turning gait and its mirror), ``waypoint``
#: (``WaypointController``, a straight gait, a left-turning gait and its mirror).
CONTROLLERS = {"gait": 1, "turn": 1, "waypoint": 2}
#: Kinds of goal a task sets: ``axis`` (move along the start heading), ``heading`` (turn
#: to a target heading), ``waypoints`` (reach a sequence of waypoints).
GOALS = ("axis", "heading", "waypoints")


@dataclasses.dataclass(frozen=True)
class BaselineSpec:
    """One hand-designed baseline of a task.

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
    optimized : the gaits are the CMA-ES results of :mod:`agents.optimize_gait`
        (``straight``, ``turn``: on the flat floor; ``straight_terrain``: on
        StraightTerrain-v0's floors; ``agents/data/optimized_gaits/<name>.json``); the
        baseline is left out for a robot with another number of segments.
    """

    name: str
    controller: str
    gaits: tuple[str, ...]
    searched: bool = False
    optimized: bool = False

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(f"BaselineSpec.controller = {self.controller!r}: must be one of "
                             f"{tuple(CONTROLLERS)}")
        if self.searched and self.optimized:
            raise ValueError(f"BaselineSpec {self.name!r}: searched or optimized, not both")
        if len(self.gaits) != CONTROLLERS[self.controller]:
            raise ValueError(f"BaselineSpec.gaits = {self.gaits!r}: the {self.controller!r} "
                             f"controller takes {CONTROLLERS[self.controller]} gait(s)")


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """What is specific to one task.

    Attributes
    ----------
    name : the task's short name (``agents.evaluate --task``).
    env_id : the registered Gymnasium id.
    metrics : ``[(key, table header, format)]`` the evaluation reports, in table order.
    headline : ``(key, label, higher is better)`` of the metric results are judged by.
    training_metric : ``(key, function(infos of one episode, dt) -> value)``: what
        ``agents.train`` logs per evaluation (the mean over episodes).
    rank_by_episode_length : with ``train.best_by: task``, break ties of
        ``training_metric`` by the shorter mean episode (tasks whose success ends the
        episode, so that a shorter episode is a faster success).
    search_kinds : the gait-search kinds (``agents.gait_search``) whose best gaits drive
        the task's hand-designed baselines.
    goal : a key of :data:`GOALS`: what the evaluation's trajectory plot draws.
    baselines : the hand-designed baselines, in table order.
    period_metrics : metrics that need the gait period (s); a learned policy without a
        ``gait_clock_period`` gets the cycle measured from its actions instead.
    threshold : the level of ``training_metric`` a run must reach (sweeps and learning
        curves report the steps and wall time to it): Straight, 95 % of the best
        grid-searched gait's 145.63 mm/s; Turn and Waypoint, the success rates the
        recipes aim at (0.95, 0.9).
    """

    name: str
    env_id: str
    metrics: tuple[tuple[str, str, str], ...]
    headline: tuple[str, str, bool]
    training_metric: tuple[str, Callable[[Sequence[dict[str, Any]], float], float]]
    rank_by_episode_length: bool
    search_kinds: tuple[str, ...]
    goal: str
    baselines: tuple[BaselineSpec, ...]
    period_metrics: tuple[str, ...] = ()
    threshold: float | None = None

    def __post_init__(self) -> None:
        if self.goal not in GOALS:
            raise ValueError(f"TaskSpec.goal = {self.goal!r}: must be one of {GOALS}")
        unknown = set(self.period_metrics) - set(self.metric_keys)
        if unknown:
            raise ValueError(f"TaskSpec.period_metrics: {sorted(unknown)} are not metrics of "
                             f"task {self.name!r}")

    @property
    def metric_keys(self) -> tuple[str, ...]:
        """The metric keys, in table order."""
        return tuple(key for key, _, _ in self.metrics)


#: Turn-v1: the body heading (the plates' mean heading) is scored.
_TURN = TaskSpec(
    name="turn",
    env_id="earthworm_gym/Turn-v1",
    metrics=(
        ("success_rate", "success rate", ".2f"),
        ("time_to_goal_s", "time to goal (s)", ".1f"),
        ("turning_radius_m", "turning radius (m)", ".3f"),
        ("final_heading_error_deg", "final heading error (deg)", ".2f"),
    ),
    headline=("time_to_goal_s", "time to goal (s)", False),
    training_metric=("success_rate", _success),
    rank_by_episode_length=True,
    search_kinds=("turn",),
    goal="heading",
    baselines=(
        BaselineSpec("circular_left", "turn", ("circular_left",)),
        BaselineSpec("search_turn", "turn", ("turn",), searched=True),
        BaselineSpec("cmaes_turn", "turn", ("turn",), optimized=True),
    ),
    threshold=0.95,
)

TASKS: dict[str, TaskSpec] = {
    "straight": TaskSpec(
        name="straight",
        env_id="earthworm_gym/Straight-v0",
        metrics=(
            ("speed_mm_s", "speed (mm/s)", ".2f"),
            ("speed_bl_per_period", "speed (BL/period)", ".4f"),
            ("speed_bl_per_s", "speed (BL/s)", ".4f"),
            ("lateral_drift_pct", "lateral drift (%)", ".2f"),
            ("cost_of_transport", "CoT", ".3f"),
        ),
        headline=("speed_mm_s", "speed (mm/s)", True),
        training_metric=("speed_mm_s", _speed_mm_s),
        rank_by_episode_length=False,
        search_kinds=("straight",),
        goal="axis",
        baselines=(
            BaselineSpec("rectilinear", "gait", ("rectilinear",)),
            BaselineSpec("sidewinding", "gait", ("sidewinding",)),
            BaselineSpec("search_discrete", "gait", ("discrete",), searched=True),
            BaselineSpec("search_phase", "gait", ("phase",), searched=True),
            BaselineSpec("cmaes", "gait", ("straight",), optimized=True),
        ),
        period_metrics=("speed_bl_per_period",),
        threshold=0.95 * 145.63,
    ),
    "turn": _TURN,
    # Turn-v0 (the head plate's heading scored), judged by the same metrics and baselines:
    # for the policies trained on it (the shipped ``turn_v0`` policy)
    "turn_v0": dataclasses.replace(_TURN, name="turn_v0", env_id="earthworm_gym/Turn-v0"),
    "waypoint": TaskSpec(
        name="waypoint",
        env_id="earthworm_gym/Waypoint-v0",
        metrics=(
            ("success_rate", "success rate", ".2f"),
            ("waypoints_reached", "waypoints reached", ".2f"),
            ("time_per_waypoint_s", "time per waypoint (s)", ".1f"),
            ("path_ratio", "path / straight-line", ".3f"),
        ),
        headline=("time_per_waypoint_s", "time per waypoint (s)", False),
        training_metric=("success_rate", _success),
        rank_by_episode_length=True,
        search_kinds=("straight", "turn"),
        goal="waypoints",
        baselines=(
            BaselineSpec("presets", "waypoint", ("rectilinear", "circular_left")),
            BaselineSpec("search", "waypoint", ("straight", "turn"), searched=True),
            BaselineSpec("cmaes", "waypoint", ("straight", "turn"), optimized=True),
        ),
        threshold=0.9,
    ),
}
# Straight on random terrain (StraightTerrain-v0): the same metrics, baselines and bar, and
# the robust open-loop baseline: the CMA-ES gait optimised on the terrain distribution
TASKS["straight_terrain"] = dataclasses.replace(
    TASKS["straight"], name="straight_terrain", env_id="earthworm_gym/StraightTerrain-v0",
    baselines=(*TASKS["straight"].baselines,
               BaselineSpec("cmaes_terrain", "gait", ("straight_terrain",), optimized=True)))


def task_spec(name: str) -> TaskSpec:
    """The :class:`TaskSpec` of task ``name``."""
    if name not in TASKS:
        raise ValueError(f"task = {name!r}: must be one of {tuple(TASKS)}")
    return TASKS[name]


def task_for_env_id(env_id: str) -> TaskSpec:
    """The :class:`TaskSpec` whose environment is ``env_id``."""
    for spec in TASKS.values():
        if spec.env_id == env_id:
            return spec
    raise ValueError(f"env id {env_id!r}: no task registered for it "
                     f"(known: {[s.env_id for s in TASKS.values()]})")
