"""Running policies on the native vector environment: one episode per robot, recorded."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

import earthworm_gym  # noqa: F401  (registers the environments)
from agents.tasks import task_spec
from earthworm_gym import checks

__all__ = ["RECORDED", "Policy", "Rollout", "action_cycle", "observation_names", "run_episodes"]

#: Info keys recorded per step (those the task's info has).
RECORDED = ("head_x", "head_y", "head_heading", "com_x", "com_y", "forward_distance",
            "lateral_offset", "dissipation", "is_success", "waypoints_reached",
            "heading_error", "target_heading", "command_forward_speed", "command_yaw_rate",
            "mean_forward_speed", "mean_yaw_rate",
            "target_forward_speed", "target_yaw_rate", "body_forward_speed", "body_yaw_rate")


class Policy(Protocol):
    """SB3's ``predict``: observations (N, D) -> (actions (N, 2n), state)."""

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]: ...


@dataclasses.dataclass
class Rollout:
    """One episode per robot of a vector environment.

    ``steps`` (K,) int: length of each episode (control steps); ``dt`` s;
    ``data[key]`` (L + 1, K) float64: row 0 the reset info, row t the info after step t
    (the episode's last step from ``final_info``), NaN after the episode's end; keys of
    :data:`RECORDED` that the task has (``dissipation`` row 0 is 0);
    ``waypoints`` (K, W, 2) m or ``None``; ``seeds`` (K,); ``actions`` (L, K, 2n) the
    policy's actions of step t + 1 in row t (NaN after the episode's end).
    """

    steps: np.ndarray
    dt: float
    data: dict[str, np.ndarray]
    seeds: list[int]
    waypoints: np.ndarray | None = None
    actions: np.ndarray | None = None

    def last(self, key: str) -> np.ndarray:
        """(K,) value of ``key`` after each episode's last step."""
        return self.data[key][self.steps, np.arange(len(self.steps))]


def observation_names(task: str, env_kwargs: Mapping[str, Any]) -> tuple[str, ...]:
    """The observation column names of ``task``'s environment built with ``env_kwargs``."""
    env = gym.make_vec(task_spec(task).env_id, num_envs=1,
                       vectorization_mode="vector_entry_point", **env_kwargs)
    try:
        return tuple(env.unwrapped.observation_names)
    finally:
        env.close()


def run_episodes(policy: Policy, task: str, env_kwargs: Mapping[str, Any], episodes: int,
                 seed: int, max_episode_steps: int,
                 options: Mapping[str, Any] | None = None) -> Rollout:
    """Run one episode on each of ``episodes`` robots seeded ``seed .. seed + K - 1``
    (``options``: the reset options of every robot, e.g. Command-v0's fixed command).

    The native vector environment of ``task`` is built with ``env_kwargs`` (which carry
    ``model``, ``params``, ``dt``, ...) and ``max_episode_steps``; ``policy.predict`` gets
    the (K, D) observations, its recurrent state and ``episode_start``, deterministic.
    Robots whose episode ended keep running (autoreset in the same step, their last info
    read from ``final_info``) unrecorded until all have ended.
    """
    spec = task_spec(task)
    K = checks.integer("episodes", episodes, 1)
    L = checks.integer("max_episode_steps", max_episode_steps, 1)
    env = gym.make_vec(spec.env_id, num_envs=K, vectorization_mode="vector_entry_point",
                       max_episode_steps=L, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)
    try:
        dt = float(env.unwrapped.dt)
        obs, info = env.reset(seed=int(seed), options=None if options is None else dict(options))
        keys = [k for k in RECORDED if k in info or k == "dissipation"]
        data = {k: np.full((L + 1, K), np.nan) for k in keys}
        for k in keys:
            data[k][0] = info[k] if k in info else 0.0
        task_obj = env.unwrapped.task
        waypoints = task_obj.waypoints.copy() if hasattr(task_obj, "waypoints") else None
        steps = np.zeros(K, dtype=np.int64)
        active = np.ones(K, dtype=bool)
        actions = np.full((L, K, env.single_action_space.shape[0]), np.nan)
        state = None
        episode_start = np.ones(K, dtype=bool)
        t = 0
        while active.any():
            if t >= L:  # pragma: no cover  (the env truncates at L)
                raise RuntimeError("the environment did not truncate at max_episode_steps")
            action, state = policy.predict(obs, state, episode_start, deterministic=True)
            actions[t, active] = np.asarray(action, dtype=np.float64)[active]
            obs, _, terminated, truncated, info = env.step(action)
            t += 1
            done = terminated | truncated
            final = info.get("final_info", {})
            for k in keys:
                row = np.asarray(info[k], dtype=np.float64) if k in info else np.full(K, np.nan)
                if done.any():
                    row = np.where(done, np.asarray(final[k], dtype=np.float64), row)
                data[k][t, active] = row[active]
            ended = active & done
            steps[ended] = t
            active &= ~done
            episode_start = done
    finally:
        env.close()
    return Rollout(steps, dt, data, [int(seed) + i for i in range(K)], waypoints, actions)


def action_cycle(actions: np.ndarray, dt: float, min_correlation: float = 0.95) -> float:
    """The cycle (s) of a closed-loop gait from one episode's actions ``(T, 2n)``.

    The smallest lag (control steps, at most a third of the window) at which the
    normalised autocorrelation ``r`` of the mean-free actions over the episode's second
    half (past the start transient) has a local maximum of at least ``min_correlation``,
    times ``dt`` (s). A deterministic policy that has settled into a limit cycle repeats
    its actions exactly (``r = 1`` at its cycle); a slowly drifting, aperiodic signal has
    ``r`` near 1 at small lags but falling, which the local maximum excludes. NaN when no
    lag qualifies (no periodic gait), or the actions do not vary. Rows with NaN (steps
    after the episode's end) are dropped first.
    """
    a = np.asarray(actions, dtype=np.float64)
    a = a[~np.isnan(a).any(axis=1)]
    a = a[len(a) // 2:]
    a = a - a.mean(axis=0)
    m = len(a)
    energy = float(np.sum(a * a))
    if m < 6 or energy <= 0.0:
        return math.nan
    r = np.array([1.0] + [float(np.sum(a[:-lag] * a[lag:])) / energy * m / (m - lag)
                          for lag in range(1, m // 3 + 2)])
    for lag in range(1, m // 3 + 1):
        if r[lag] >= min_correlation and r[lag] >= r[lag - 1] and r[lag] >= r[lag + 1]:
            return round(lag * dt, 12)
    return math.nan
