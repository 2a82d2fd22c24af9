"""Native vector environments: ``num_envs`` robots in one :class:`RobotBatch`.

:class:`EarthwormVectorEnv` steps all robots with one parallel Numba call of the physics
and three serial ones over the batch (actions to targets, the task's step kernel and
``kernels.assemble`` for observations, rewards and infos; see :mod:`.core`). It is
equivalent, bit for bit, to ``SyncVectorEnv`` over ``num_envs`` single environments
wrapped in ``TimeLimit(max_episode_steps)`` with ``autoreset_mode=SAME_STEP`` (see
``tests/test_vector_env.py``):

* ``reset(seed=s)`` seeds robot i with ``s + i`` (a list gives one seed per robot;
  ``None`` keeps the generators, or draws fresh entropy on the first reset);
* on termination or truncation a robot is reset inside the same step: the returned
  observation row is its reset observation; ``infos["final_obs"]`` (object array,
  mask ``infos["_final_obs"]``) holds the last observation of the finished episodes
  and ``infos["final_info"]`` (dict of arrays with ``_key`` masks, mask
  ``infos["_final_info"]``) their last step info; the top-level info entries of a reset
  robot are its reset info (keys only a step has are masked out for it);
* ``max_episode_steps`` truncates (``truncated`` is set on the step that reaches it,
  also when the episode terminates on that step, as ``TimeLimit`` does).

Rendering: ``render_mode="rgb_array"`` only; :meth:`EarthwormVectorEnv.render`
returns a tuple with one frame per robot (as ``SyncVectorEnv`` does).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..params import RobotParams
from . import straight, turn, waypoint
from .base import draw_robot, make_robot_batch
from .core import RobotBatch, Task, render_fps_for, seeds_for
from .rendering import RobotRenderer

__all__ = [
    "EarthwormVectorEnv",
    "StraightVectorEnv",
    "TurnVectorEnv",
    "WaypointVectorEnv",
]


class EarthwormVectorEnv(VectorEnv):
    """``num_envs`` earthworm-like robots doing :attr:`task_class`, autoreset in the same step.

    Arguments are those of the single environment (see ``StraightEnv`` etc.; task
    arguments go to the task) plus:

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `num_envs` | int | `1` | number of robots |
    | `max_episode_steps` | int or None | registered limit | truncation; None: never |
    | `render_mode` | None or `"rgb_array"` | `None` | `render()`: one frame per robot |

    Actions ``(num_envs, 2n)``: NaN, inf or a wrong shape raise ``ValueError`` before any
    state changes; out-of-range values are clipped.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.SAME_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": 10,
    }
    task_class: ClassVar[type[Task]]
    default_max_episode_steps: ClassVar[int | None] = None

    def __init__(
        self,
        num_envs: int = 1,
        *,
        max_episode_steps: int | None | str = "default",
        params: RobotParams | Mapping[str, Any] | None = None,
        dt: float = 0.1,
        model: str = "dynamic",
        start_heading: float | None = None,
        randomize_friction: Any = None,
        randomize_mass: Any = None,
        randomize_actuator_speed: Any = None,
        ctrl_cost_weight: float = 1e-3,
        gait_clock_period: float | None = None,
        include_pose: bool = False,
        render_mode: str | None = None,
        render_width: int = 640,
        render_height: int = 480,
        trail_length: int = 500,
        **task_kwargs: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode = {render_mode!r}: the vector environment supports None or "
                f"{self.metadata['render_modes']}"
            )
        if isinstance(max_episode_steps, str) and max_episode_steps == "default":
            max_episode_steps = self.default_max_episode_steps
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1
        ):
            raise ValueError(
                f"max_episode_steps = {max_episode_steps!r}: must be an int >= 1 or None")
        self._robots: RobotBatch = make_robot_batch(
            self.task_class, num_envs, params=params, dt=dt, model=model,
            start_heading=start_heading, randomize_friction=randomize_friction,
            randomize_mass=randomize_mass, randomize_actuator_speed=randomize_actuator_speed,
            ctrl_cost_weight=ctrl_cost_weight,
            gait_clock_period=gait_clock_period, include_pose=include_pose,
            trail_length=trail_length if render_mode is not None else 0,
            task_kwargs=task_kwargs,
        )
        self.num_envs = self._robots.num_robots
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.params = self._robots.params
        self.dt = self._robots.dt
        self.render_mode = render_mode
        self.render_width = int(render_width)
        self.render_height = int(render_height)
        self.metadata = {**type(self).metadata, "render_fps": render_fps_for(self.dt)}
        self.single_observation_space = self._robots.observation_space
        self.single_action_space = self._robots.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._obs = np.zeros((self.num_envs, self.single_observation_space.shape[0]),
                             dtype=np.float32)
        self._renderer: RobotRenderer | None = None

    # ------------------------------------------------------------------ properties
    @property
    def robots(self) -> RobotBatch:
        """The underlying :class:`RobotBatch` (read it, do not modify it)."""
        return self._robots

    @property
    def task(self) -> Task:
        return self._robots.task

    @property
    def observation_names(self) -> tuple[str, ...]:
        return self._robots.observation_names

    # ------------------------------------------------------------------ API
    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all robots, or those of ``options["reset_mask"]`` ((num_envs,) bool).

        Other ``options`` go to the task of every robot reset (e.g. Turn's
        ``target_heading``).
        """
        B = self.num_envs
        seeds = seeds_for(seed, B)
        options = dict(options) if options else {}
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(B, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (B,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(
                    f"options['reset_mask'] must be a bool array of shape ({B},) with at least "
                    f"one True value, got {mask!r}"
                )
        idx = np.flatnonzero(mask)
        robots = self._robots
        for i in idx:
            if seeds[i] is not None or robots.rngs[i] is None:
                robots.rngs[i], _ = seeding.np_random(seeds[i])
        obs, info = robots.reset(idx, options or None)
        self._obs[idx] = obs
        infos: dict[str, Any] = {}
        for key, value in info.items():
            full = np.zeros(B, dtype=value.dtype)
            full[idx] = value
            infos[key] = full
            infos[f"_{key}"] = mask.copy()
        return self._obs.copy(), infos

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every robot; finished ones are reset in the same step (see the module doc)."""
        robots = self._robots
        obs, reward, terminated, info = robots.step(actions)
        if self.max_episode_steps is not None:
            truncated = robots.steps >= self.max_episode_steps
        else:
            truncated = np.zeros(self.num_envs, dtype=bool)
        done = terminated | truncated
        infos: dict[str, Any] = {}
        if done.any():
            idx = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in idx:
                final_obs[i] = obs[i].copy()
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done.copy()
            final_info: dict[str, Any] = {}
            for key, value in info.items():
                arr = np.zeros_like(value)
                arr[idx] = value[idx]
                final_info[key] = arr
                final_info[f"_{key}"] = done.copy()
            infos["final_info"] = final_info
            infos["_final_info"] = done.copy()
            reset_obs, reset_info = robots.reset(idx)
            obs[idx] = reset_obs
            alive = ~done
            for key, value in info.items():
                if key in reset_info:
                    value[idx] = reset_info[key]
                    infos[key] = value
                    infos[f"_{key}"] = np.ones(self.num_envs, dtype=bool)
                elif alive.any():
                    value[idx] = 0
                    infos[key] = value
                    infos[f"_{key}"] = alive
        else:
            every = np.ones(self.num_envs, dtype=bool)
            for key, value in info.items():
                infos[key] = value
                infos[f"_{key}"] = every.copy()
        self._obs = obs
        return obs.copy(), reward, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One ``(render_height, render_width, 3)`` uint8 frame per robot, or None."""
        if self.render_mode is None:
            return None
        if not self._robots.is_reset.all():
            raise ResetNeeded("call reset() before render()")
        if self._renderer is None:
            p = self.params
            self._renderer = RobotRenderer(
                p.plate_radius, p.length_contracted, p.length_relaxed, self.render_mode,
                width=self.render_width, height=self.render_height,
                render_fps=self.metadata["render_fps"],
            )
        title = type(self).__name__
        return tuple(draw_robot(self._renderer, self._robots, i, f"{title}[{i}]")
                     for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state


class StraightVectorEnv(EarthwormVectorEnv):
    """Vector version of :class:`~earthworm_gym.envs.straight.StraightEnv`."""

    task_class = straight.StraightTask
    default_max_episode_steps = straight.MAX_EPISODE_STEPS


class TurnVectorEnv(EarthwormVectorEnv):
    """Vector version of :class:`~earthworm_gym.envs.turn.TurnEnv`."""

    task_class = turn.TurnTask
    default_max_episode_steps = turn.MAX_EPISODE_STEPS


class WaypointVectorEnv(EarthwormVectorEnv):
    """Vector version of :class:`~earthworm_gym.envs.waypoint.WaypointEnv`."""

    task_class = waypoint.WaypointTask
    default_max_episode_steps = waypoint.MAX_EPISODE_STEPS
