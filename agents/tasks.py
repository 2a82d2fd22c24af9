"""The tasks as ``agents`` and ``benchmarks`` see them, read from the package's registry.

Each registered environment with an evaluation
(:class:`earthworm_gym.envs.registration.EnvEntry`, its
:class:`~earthworm_gym.envs.registration.Evaluation`) is one :class:`TaskSpec` here, under
the entry's name (``straight``, ``turn``, ``turn_v0``, ``waypoint``, ``straight_terrain``;
``turn`` is Turn-v1, which scores the body heading, ``turn_v0`` the head plate's Turn-v0,
kept for the policies trained on it): its environment id, the metrics its evaluation
reports (in table order), its headline metric, the metric that training logs and ranks its
evaluations by (with the function that computes it, :data:`TRAINING_METRICS`) and its
threshold, the kind of goal it sets, and the hand-designed baselines it is compared with
(:class:`BaselineSpec`, and the gait-search kinds whose best gaits drive them). Code that
differs by task reads these fields instead of branching on the task's name; a task is
added by its registry entry, not here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

import earthworm_gym  # noqa: F401  (registers the environments)
from earthworm_gym import checks
from earthworm_gym.envs.registration import (
    CONTROLLERS,
    GOALS,
    REGISTRY,
    BaselineSpec,
    EnvEntry,
)

__all__ = ["CONTROLLERS", "GOALS", "TASKS", "TRAINING_METRICS", "BaselineSpec", "TaskSpec",
           "task_for_env_id", "task_spec"]


def _speed_mm_s(infos: Sequence[dict[str, Any]], dt: float) -> float:
    """Centre of mass along the goal direction over the episode, mm/s."""
    return 1e3 * float(infos[-1]["forward_distance"]) / (len(infos) * dt)


def _success(infos: Sequence[dict[str, Any]], dt: float) -> float:
    """1.0 if the episode ended in success, else 0.0."""
    return float(bool(infos[-1].get("is_success", False)))


def _tracking_reward(infos: Sequence[dict[str, Any]], dt: float) -> float:
    """Command-v0: the mean over the episode's steps of ``reward_speed + reward_yaw_rate``
    (the full tracking reward is their weights' sum, 1.5 at the defaults)."""
    return float(np.mean([i["reward_speed"] + i["reward_yaw_rate"] for i in infos]))


#: Training metric key (``Evaluation.training_metric``) -> ``function(infos of one episode,
#: dt) -> value``, what ``agents.train`` logs per evaluation (the mean over episodes).
TRAINING_METRICS: dict[str, Callable[[Sequence[dict[str, Any]], float], float]] = {
    "speed_mm_s": _speed_mm_s,
    "success_rate": _success,
    "tracking_reward": _tracking_reward,
}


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
        curves report the steps and wall time to it), from the entry's
        :class:`~earthworm_gym.envs.registration.Threshold` (e.g. Straight: 95 % of the
        ``search_phase`` baseline's score).

    Built from a registry entry by :meth:`from_entry`.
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
        checks.one_of("TaskSpec.goal", self.goal, GOALS)
        unknown = set(self.period_metrics) - set(self.metric_keys)
        if unknown:
            raise ValueError(f"TaskSpec.period_metrics: {sorted(unknown)} are not metrics of "
                             f"task {self.name!r}")

    @classmethod
    def from_entry(cls, entry: EnvEntry) -> TaskSpec:
        """The task of registry entry ``entry`` (which has an evaluation)."""
        ev = entry.evaluation
        if ev is None or entry.name is None:
            raise ValueError(f"{entry.id!r} has no evaluation in its registry entry")
        if ev.training_metric not in TRAINING_METRICS:
            raise ValueError(f"{entry.id!r}: training metric {ev.training_metric!r} has no "
                             f"function; known: {sorted(TRAINING_METRICS)}")
        return cls(
            name=entry.name, env_id=entry.id, metrics=ev.metrics, headline=ev.headline,
            training_metric=(ev.training_metric, TRAINING_METRICS[ev.training_metric]),
            rank_by_episode_length=ev.rank_by_episode_length, search_kinds=ev.search_kinds,
            goal=ev.goal, baselines=ev.baselines, period_metrics=ev.period_metrics,
            threshold=ev.threshold_value,
        )

    @property
    def metric_keys(self) -> tuple[str, ...]:
        """The metric keys, in table order."""
        return tuple(key for key, _, _ in self.metrics)


#: The tasks of the registry's entries that have an evaluation, by name, in registration
#: order (:func:`task_spec` and :func:`task_for_env_id` add the entries registered later).
TASKS: dict[str, TaskSpec] = {}


def _sync() -> None:
    """Add the registry's entries with an evaluation that :data:`TASKS` lacks."""
    for entry in REGISTRY.values():
        if entry.evaluation is not None and entry.name is not None and entry.name not in TASKS:
            TASKS[entry.name] = TaskSpec.from_entry(entry)


_sync()


def task_spec(name: str) -> TaskSpec:
    """The :class:`TaskSpec` of task ``name``."""
    if isinstance(name, str) and name not in TASKS:
        _sync()
    return TASKS[checks.one_of("task", name, TASKS)]


def task_for_env_id(env_id: str) -> TaskSpec:
    """The :class:`TaskSpec` whose environment is ``env_id``."""
    _sync()
    for spec in TASKS.values():
        if spec.env_id == env_id:
            return spec
    raise ValueError(f"env id {env_id!r}: no task registered for it "
                     f"(known: {[s.env_id for s in TASKS.values()]})")
