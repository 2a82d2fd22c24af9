"""Tests of the task registry (earthworm_gym/envs/registration.py) and of the reset options.

A small extra task, Stay (keep the centre of mass where it started), is added here the way
docs/environments.md ("Adding a task") says: its kernel, task and single environment
class, then one registry entry. Everything else (the Gymnasium id, the vector class, the
agents' view) comes from that entry.
"""

from __future__ import annotations

import math
import pickle
import re
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from helpers import reset_alongside, step_alongside
from numba import njit

import earthworm_gym  # noqa: F401  (registers the ids)
from earthworm_gym.checks import positive
from earthworm_gym.envs import ENV_IDS, REGISTRY, EarthwormVectorEnv
from earthworm_gym.envs.base import COMMON_DOC, EarthwormEnv
from earthworm_gym.envs.core import RobotBatch, Task, check_reset_options
from earthworm_gym.envs.registration import (
    BaselineSpec,
    EnvEntry,
    Evaluation,
    Threshold,
    entry_for,
    register_task,
)
from earthworm_gym.params import RobotParams


# --------------------------------------------------------------------------- the extra task
@njit(cache=True, error_model="numpy")
def _stay_goal(i, body, origin, radius, inv_body_length, goal, info) -> float:
    """Goal columns and info values of robot i; returns its drift (m)."""
    dx = body[i, 0] - origin[i, 0]
    dy = body[i, 1] - origin[i, 1]
    drift = math.sqrt(dx * dx + dy * dy)
    goal[i, 0] = dx * inv_body_length
    goal[i, 1] = dy * inv_body_length
    info[i, 0] = drift
    info[i, 1] = 1.0 if drift <= radius else 0.0
    return drift


@njit(cache=True, error_model="numpy")
def stay_step(body, origin, radius, inv_body_length, terms, terminated, goal, info) -> None:
    """One step of B robots' Stay task (``body`` (B, 6) as ``RobotBatch.body``, ``origin``
    (B, 2) m): ``terms`` (B, 1) the drift cost ``-drift / body_length``, ``terminated``
    (B,) False, ``goal`` (B, 2) the offset from the origin (body lengths), ``info`` (B, 2)
    the drift (m) and the success (drift <= ``radius``, m)."""
    if terms.shape[1] != 1 or goal.shape[1] != 2 or info.shape[1] != 2:
        raise ValueError("stay_step: terms (B, 1), goal (B, 2) and info (B, 2) expected")
    for i in range(body.shape[0]):
        drift = _stay_goal(i, body, origin, radius, inv_body_length, goal, info)
        terms[i, 0] = -drift * inv_body_length
        terminated[i] = False


@njit(cache=True, error_model="numpy")
def stay_refresh(rows, body, origin, radius, inv_body_length, goal, info) -> None:
    """Goal columns and info values of robots ``rows`` (after a reset)."""
    for i in rows:
        _stay_goal(i, body, origin, radius, inv_body_length, goal, info)


class StayTask(Task):
    """Goal: keep the centre of mass at ``origin`` (its position at reset, m)."""

    obs_columns = (("origin_dx", -math.inf, math.inf), ("origin_dy", -math.inf, math.inf))
    reward_terms = ("reward_drift",)
    info_columns = (("drift", float), ("is_success", bool))
    reset_options = ("origin",)
    state_fields = ("origin",)  # per-robot goal state: what get_state / set_state copy

    def __init__(self, num_robots: int, params: RobotParams, dt: float, *,
                 radius: float = 0.01) -> None:
        super().__init__(num_robots, params, dt)
        self.radius = positive("radius", radius)
        self.origin = np.zeros((self.num_robots, 2))

    @staticmethod
    def _given_origin(options: Mapping[str, Any] | None) -> np.ndarray | None:
        """``options["origin"]`` as a finite (x, y) (m), or None when not given."""
        if not options or "origin" not in options:
            return None
        origin = np.asarray(options["origin"], dtype=np.float64)
        if origin.shape != (2,) or not np.isfinite(origin).all():
            raise ValueError(f"options['origin'] = {options['origin']!r}: must be a finite "
                             "(x, y), m")
        return origin

    def check_options(self, robots: RobotBatch, options: Mapping[str, Any]) -> Mapping[str, Any]:
        self._given_origin(options)  # before the environment changes anything
        return options

    def reset(self, robots: RobotBatch, idx: np.ndarray,
              options: Mapping[str, Any] | None) -> None:
        """The origin: the centre of mass at reset, or ``options["origin"]`` (x, y), m."""
        origin = self._given_origin(options)
        self.origin[idx] = robots.body[idx, 0:2] if origin is None else origin
        stay_refresh(idx, robots.body, self.origin, self.radius, 1.0 / self.body_length,
                     self.goal_obs, self.info_values)

    def step(self, robots: RobotBatch, terms: np.ndarray, terminated: np.ndarray) -> None:
        stay_step(robots.body, self.origin, self.radius, 1.0 / self.body_length, terms,
                  terminated, self.goal_obs, self.info_values)

    def render_goal(self, robots: RobotBatch, i: int) -> dict[str, Any]:
        return {"waypoints": self.origin[i:i + 1].copy(), "current": 0, "radius": self.radius}


class StayEnv(EarthwormEnv):
    __doc__ = r"""
    ## Description
    Keep the centre of mass where it started.
""" + COMMON_DOC + r"""
    ## Task Arguments

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `radius` | float | `0.01` | success: drift at most this, m |

    Reset `options`: `{"origin": (x, y)}` (m) instead of the start position.
    """
    task_class = StayTask


STAY = register_task(EnvEntry(
    "earthworm_gym_test/Stay-v0", StayEnv, max_episode_steps=20, name="stay_test",
    evaluation=Evaluation(
        metrics=(("success_rate", "success rate", ".2f"),),
        headline=("success_rate", "success rate", True),
        training_metric="success_rate",
        rank_by_episode_length=False,
        search_kinds=(),
        goal="axis",
        baselines=(BaselineSpec("relaxed", "gait", ("rectilinear",), score=0.5),),
        threshold=Threshold(0.8, of="relaxed"),
    ),
))
ALL_IDS = (*ENV_IDS, STAY.id)
N_ACT = 12


def make_vec(env_id: str, num_envs: int, **kwargs: Any) -> gym.vector.VectorEnv:
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        **kwargs)


# --------------------------------------------------------------------------- the path
def test_the_entry_registers_the_id_and_builds_the_vector_class():
    spec = gym.spec(STAY.id)
    assert spec.entry_point == f"{__name__}:StayEnv"
    assert spec.vector_entry_point == f"{__name__}:StayVectorEnv"
    assert spec.max_episode_steps == 20
    vector = STAY.vector_env
    assert vector.__name__ == "StayVectorEnv" and issubclass(vector, EarthwormVectorEnv)
    assert vector is globals()["StayVectorEnv"]  # bound in the task's module
    assert vector.task_class is StayTask and vector.default_max_episode_steps == 20
    assert ":class:`~" + __name__ + ".StayEnv`" in vector.__doc__
    assert "`num_envs`" in vector.__doc__  # the vector arguments' table
    env = gym.make(STAY.id)
    assert isinstance(env.unwrapped, StayEnv) and env.spec.max_episode_steps == 20
    vec = make_vec(STAY.id, 3)
    assert type(vec.unwrapped) is vector and vec.unwrapped.max_episode_steps == 20
    assert REGISTRY[STAY.id] is STAY and entry_for(STAY.id) is STAY
    assert register_task(STAY) is STAY  # the same entry again: nothing happens
    with pytest.raises(ValueError, match="registered already"):
        register_task(EnvEntry(STAY.id, StayEnv, max_episode_steps=21))
    with pytest.raises(ValueError, match="not registered"):
        entry_for("earthworm_gym_test/Missing-v0")


def test_the_extra_task_steps_single_and_vectorised_alike():
    """4 robots of the built vector class equal 4 single environments seeded s..s+3, step
    for step (random actions, truncation at 7 steps, same-step autoreset)."""
    n, limit, seed = 4, 7, 5
    vec = make_vec(STAY.id, n, max_episode_steps=limit, autoreset_mode=AutoresetMode.SAME_STEP,
                   radius=0.002)
    singles = [gym.make(STAY.id, max_episode_steps=limit, radius=0.002) for _ in range(n)]
    for info in reset_alongside(vec, singles, seed):
        assert info["drift"] == 0.0 and info["is_success"] is True
    ends = step_alongside(vec, singles, limit, 16)
    assert ends["truncated"] == 2 * n
    # the task ran: the robots drifted, the reward is the drift cost
    _, reward, _, _, info = singles[0].step(np.full(N_ACT, -1.0))
    assert info["drift"] > 0.0
    assert reward == pytest.approx(info["reward_drift"] + info["reward_ctrl"])
    assert info["reward_drift"] == pytest.approx(-info["drift"] / singles[0].unwrapped.params.body_length)


def test_the_extra_task_state_restores_bit_for_bit():
    """Its declared state_fields are all a robot of it carries: a state taken from a
    single environment, restored into robot 1 of a vector one, continues alike."""
    env = gym.make(STAY.id).unwrapped
    env.reset(seed=2, options={"origin": (0.01, -0.02)})
    rng = np.random.default_rng(4)
    for a in rng.uniform(-1, 1, (3, N_ACT)):
        env.step(a)
    vec = make_vec(STAY.id, 2).unwrapped
    vec.reset(seed=8)
    vec.set_state(1, env.get_state())
    with pytest.raises(ValueError, match=r"options\['origin'\]"):  # its check_options: nothing
        env.reset(seed=3, options={"origin": (0.0, float("nan"))})  # changes, as below
    for a in rng.uniform(-1, 1, (5, N_ACT)):
        obs, reward, *_ = env.step(a)
        vobs, vreward, *_ = vec.step(np.stack([a, a]))
        assert np.array_equal(obs, vobs[1]) and reward == vreward[1]
    assert np.array_equal(vec.task.origin[1], [0.01, -0.02])


def test_the_extra_task_pickles_single_and_vectorised():
    vec = make_vec(STAY.id, 2)
    vec.reset(seed=3)
    env = gym.make(STAY.id)
    env.reset(seed=3)
    actions = np.random.default_rng(1).uniform(-1, 1, (2, N_ACT))
    copy_vec, copy_env = pickle.loads(pickle.dumps(vec)), pickle.loads(pickle.dumps(env))
    assert type(copy_vec.unwrapped) is STAY.vector_env
    a, b = vec.step(actions), copy_vec.step(actions)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    a, b = env.step(actions[0]), copy_env.step(actions[0])
    assert np.array_equal(a[0], b[0]) and a[1:] == b[1:]


def test_the_extra_task_is_an_agents_task():
    """``agents`` reads the entry: the name, metrics, goal and the threshold, derived from
    the baseline's score."""
    from agents.tasks import TRAINING_METRICS, task_for_env_id, task_spec

    spec = task_spec("stay_test")
    assert task_for_env_id(STAY.id) is spec
    assert spec.env_id == STAY.id and spec.goal == "axis"
    assert spec.threshold == 0.8 * 0.5
    assert spec.training_metric == ("success_rate", TRAINING_METRICS["success_rate"])
    assert spec.baselines == STAY.evaluation.baselines


def test_thresholds_derive_from_their_baselines():
    from agents.tasks import task_spec

    straight = entry_for("earthworm_gym/Straight-v0").evaluation
    assert straight.threshold.of == "search_phase"
    phase = next(b for b in straight.baselines if b.name == "search_phase")
    assert task_spec("straight").threshold == 0.95 * phase.score
    assert task_spec("straight_terrain").threshold == task_spec("straight").threshold
    assert task_spec("turn").threshold == 0.95 and task_spec("waypoint").threshold == 0.9
    with pytest.raises(ValueError, match="Threshold.of = 'rectilinear'"):
        Evaluation(metrics=straight.metrics, headline=straight.headline,
                   training_metric="speed_mm_s", rank_by_episode_length=False,
                   search_kinds=(), goal="axis", baselines=straight.baselines,
                   threshold=Threshold(0.9, of="rectilinear"))  # a baseline without a score


def test_agents_tasks_are_the_registry_entries():
    from agents.tasks import TASKS

    evaluated = [e for e in REGISTRY.values() if e.evaluation is not None]
    assert {e.name for e in evaluated} <= set(TASKS)
    for entry in evaluated:
        spec = TASKS[entry.name]
        assert spec.env_id == entry.id and spec.metrics == entry.evaluation.metrics
    assert list(TASKS)[:5] == ["straight", "turn", "turn_v0", "waypoint", "straight_terrain"]


def test_every_goal_kind_is_drawn():
    from agents.evaluate.plots import GOAL_PLOTS
    from earthworm_gym.envs.registration import GOALS

    assert set(GOAL_PLOTS) == set(GOALS)


@pytest.mark.parametrize("bad, match", [
    (dict(id="Stay"), "EnvEntry.id"),
    (dict(env=StayTask), "EnvEntry.env"),
    (dict(max_episode_steps=0), "EnvEntry.max_episode_steps"),
    (dict(kwargs=[1]), "EnvEntry.kwargs"),
    (dict(evaluation=STAY.evaluation, name=None), "needs a name"),
])
def test_bad_entries_raise_naming_the_field(bad, match):
    fields = dict(id="earthworm_gym_test/Bad-v0", env=StayEnv, max_episode_steps=5)
    with pytest.raises(ValueError, match=match):
        EnvEntry(**{**fields, **bad})


def test_the_entry_name_is_unique():
    with pytest.raises(ValueError, match="'straight' is taken"):
        register_task(EnvEntry("earthworm_gym_test/Straight-v9", StayEnv, 20, name="straight"))
    assert "earthworm_gym_test/Straight-v9" not in gym.registry


# --------------------------------------------------------------------------- reset options
ALLOWED = {"earthworm_gym/Straight-v0": [], "earthworm_gym/StraightTerrain-v0": [],
           "earthworm_gym/StraightFault-v0": ["actuator_fault"],  # the robots' (faults)
           "earthworm_gym/Turn-v0": ["target_heading"], "earthworm_gym/Turn-v1": ["target_heading"],
           "earthworm_gym/Waypoint-v0": ["waypoints"], "earthworm_gym/Command-v0": ["command", "schedule"],
           STAY.id: ["origin"]}


def test_every_id_declares_its_reset_options():
    assert set(ALLOWED) == set(ALL_IDS)
    for env_id in ALL_IDS:
        env = gym.make(env_id).unwrapped
        assert [*entry_for(env_id).task_class.reset_options,
                *env._robots.reset_options] == ALLOWED[env_id]


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_an_unknown_reset_option_raises_naming_the_key(env_id):
    """``target_headin`` (a typo) raises in the single and the vector environment, naming
    the key and the allowed ones; ``None`` and ``{}`` are accepted and equal."""
    allowed = ALLOWED[env_id]
    env, vec = gym.make(env_id), make_vec(env_id, 2)
    single_msg = re.escape(f"['target_headin'] unknown: the allowed keys are {allowed}")
    vector_msg = re.escape(f"['target_headin'] unknown: the allowed keys are "
                           f"{['reset_mask', *allowed]}")
    with pytest.raises(ValueError, match=single_msg):
        env.reset(seed=0, options={"target_headin": 1.0})
    with pytest.raises(ValueError, match=vector_msg):
        vec.reset(seed=0, options={"target_headin": 1.0})
    with pytest.raises(ValueError, match="must be a dict or None"):
        env.reset(seed=0, options=[("target_heading", 1.0)])
    first = env.reset(seed=0, options=None)
    second = env.reset(seed=0, options={})
    assert np.array_equal(first[0], second[0]) and first[1] == second[1]
    obs_none, _ = vec.reset(seed=0, options=None)
    obs_empty, _ = vec.reset(seed=0, options={})
    assert np.array_equal(obs_none, obs_empty)
    vec.reset(seed=1, options={"reset_mask": np.array([True, False])})  # allowed in the vector


def test_a_known_reset_option_still_applies():
    env = gym.make("earthworm_gym/Turn-v1")
    _, info = env.reset(seed=0, options={"target_heading": 1.0})
    assert info["target_heading"] == 1.0
    vec = make_vec(STAY.id, 2)
    _, info = vec.reset(seed=0, options={"origin": (0.5, 0.0)})
    assert np.allclose(info["drift"], np.hypot(vec.unwrapped.robots.body[:, 0] - 0.5,
                                               vec.unwrapped.robots.body[:, 1]))


def test_check_reset_options_returns_a_fresh_dict():
    given = {"a": 1}
    out = check_reset_options(given, ("a", "b"))
    assert out == given and out is not given
    assert check_reset_options(None, ()) == {}
    with pytest.raises(ValueError, match=r"\['c'\] unknown: the allowed keys are \['a', 'b'\]"):
        check_reset_options({"a": 1, "c": 2}, ("a", "b"))
