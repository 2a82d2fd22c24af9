"""The shared single-robot Gymnasium environment: :class:`EarthwormEnv`.

An ``EarthwormEnv`` is a :class:`~earthworm_gym.envs.core.RobotBatch` of one robot plus a
:class:`~earthworm_gym.envs.core.Task`; the task environments
(:class:`~earthworm_gym.envs.straight.StraightEnv`, :class:`~earthworm_gym.envs.turn.TurnEnv`,
:class:`~earthworm_gym.envs.waypoint.WaypointEnv`) only choose the task. Everything
common to them (action mapping, robot observation, start state, domain
randomisation, rendering, pickling) is documented here and in
:data:`COMMON_DOC`, which the task docstrings include.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from .. import checks
from ..params import RobotParams
from .core import (
    RobotBatch,
    RobotState,
    Task,
    check_actions,
    check_reset_options,
    render_fps_for,
)
from .options import EnvOptions, options_table
from .rendering import RobotRenderer

__all__ = ["COMMON_DOC", "EarthwormEnv", "make_robot_batch"]

#: Shared part of the task environments' docstrings (Markdown, as Gymnasium's).
COMMON_DOC = r"""
    ## Action Space
    `Box(-1, 1, (2n,), float32)` (n = `params.n_segments`, 12 by default), one entry per
    actuator in the order `(a_1, b_1, ..., a_n, b_n)` (left, right actuator of segment
    j, from the head). Action `u` commands the target length
    `l_max - (1 - u) (l_max - l_min) / 2`: -1 fully contracted (`l_min`), +1 relaxed
    (`l_max`). Targets are held for one control period `dt` and tracked by the
    time-optimal servo model (speed `v_max`, acceleration `a_max`, docs/model.md,
    actuator), the same model hand-designed gaits go through. Values outside
    [-1, 1] are clipped (the result is identical to passing the clipped action);
    NaN or infinite entries, or a wrong shape, raise `ValueError` and leave the state
    untouched.

    ## Observation Space
    `Box(low, high, (D,), float32)`; no absolute position unless `include_pose=True`.
    Bounds are finite only where provable: the actuator model keeps lengths and rates
    inside their limits up to float64 rounding, which the float32 cast removes.
    `env.unwrapped.observation_names` lists the columns (n = number of segments).

    | Index | Observation | Range | Unit |
    |---|---|---|---|
    | 0 .. 2n-1 | actuator lengths `2 (l_k - l_min) / (l_max - l_min) - 1` (1) | [-1, 1] | - |
    | 2n .. 4n-1 | actuator rates `(dl_k/dt) / v_max`, same order | [-1, 1] | - |
    | 4n .. 5n-1 | bend of segment j, `phi_j = theta_j - theta_{j+1}` (2) | [-pi, pi] | rad |
    | 5n | head plate forward velocity (head frame) / body length | R | body lengths/s |
    | 5n+1 | head plate leftward velocity (head frame) / body length | R | body lengths/s |
    | 5n+2 | head yaw rate | R | rad/s |
    | 5n+3 .. | the task's goal columns (see the task) | | |
    | next 2 (3) | `sin(2 pi t / T)`, `cos(2 pi t / T)`, t the episode time | [-1, 1] | - |
    | next 2 (4) | head plate x, y | R | m |
    | next 2 (4) | sin, cos of the head heading | [-1, 1] | - |
    | next n+1 (5) | friction factor of the floor under each plate, head first | [0, inf) | - |

    (1) order `a_1, b_1, ..., a_n, b_n`; -1 fully contracted, +1 relaxed.
    (2) > 0: the segment bends left (its right actuator is the longer).
    (3) only with `gait_clock_period=T`. (4) only with `include_pose=True`.
    (5) only with `observe_floor=True` (1 on the flat floor; a privileged sensor).
    With `observation_history=k` the observation is the last k of these frames, oldest
    first (`Box` of k D columns).
    The body length is `params.body_length = n l_max` (0.6 m by default).

    ## Rewards (common part)
    `reward` is the sum of the `reward_*` terms in `info`. Common to every task:
    `reward_ctrl = -ctrl_cost_weight * mean_k ((u_k - u_k,prev) / 2)^2`, the mean
    squared change of the commanded targets in strokes (the previous action of an
    episode's first step counts as +1, relaxed), in [-ctrl_cost_weight, 0]. It charges
    target changes, not holding a shape: a robot resting relaxed costs nothing.

    `info` (after `reset` and every `step`): `head_x`, `head_y` (m, head plate
    centre), `head_heading` (rad, unwrapped), `com_x`, `com_y` (m), `com_vx`,
    `com_vy` (m/s, centre of mass), `yaw_rate` (rad/s, head), plus the task state keys;
    after `step` also the reward terms and `dissipation` (friction energy of the step, J).

    ## Starting State
    At rest, every actuator relaxed (`l_max`), head plate at the origin, head heading
    drawn uniformly in [-pi, pi) (or `start_heading`). With domain randomisation the
    robot's friction coefficients, plate mass and actuator speed are re-drawn each episode. Draws per
    episode, in this order, from the environment's `np_random`: xi_tp, xi_tn, xi_n (the
    randomised ones), the mass factor, the actuator-speed factor, the start heading, then the task's goal.

    ## Common Arguments
    Keyword arguments of every environment (an `EnvOptions`); the others go to the task.

""" + "\n".join("    " + line for line in options_table().splitlines()) + r"""

    ## Rendering
    Top-down view (pygame, `RobotRenderer`): plates (head in red), actuators coloured
    from relaxed (blue) to contracted (orange), the head trail, the task's goal and a
    10 cm scale bar. `metadata["render_fps"]` is `1 / dt`. `"rgb_array"` works
    headless (`SDL_VIDEODRIVER=dummy` is set if unset).

    ## Pickling and saved states
    The environment pickles with its full state (the renderer is dropped and rebuilt
    on the next `render`), so a copy continues bit-identically. `get_state()` copies the
    robot's state and `set_state(state)` restores it, here or in another environment
    made with the same arguments (docs/environments.md, "Saving and restoring a state").
"""


def make_robot_batch(task_class: type[Task], num_robots: int, options: EnvOptions,
                     task_kwargs: Mapping[str, Any] | None = None) -> RobotBatch:
    """Build the task and the :class:`RobotBatch` of ``num_robots`` robots doing it."""
    num_robots = checks.integer("num_envs", num_robots, low=1)  # before the task sizes by it
    task = task_class(num_robots, options.params, options.dt, **dict(task_kwargs or {}))
    return RobotBatch(num_robots, task, options)


class EarthwormEnv(gym.Env[np.ndarray, np.ndarray]):
    """One earthworm-like robot doing the task :attr:`task_class`.

    Use a task subclass (``StraightEnv``, ``TurnEnv``, ``WaypointEnv``); their
    docstrings document observation, rewards and arguments. Keyword arguments that are
    fields of :class:`~earthworm_gym.envs.options.EnvOptions` are the common options, the
    others go to the task's constructor; or pass a ready ``options`` and the task's
    arguments as keywords.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 10}
    #: The task class; set by subclasses.
    task_class: ClassVar[type[Task]]

    def __init__(self, options: EnvOptions | None = None, **kwargs: Any) -> None:
        if options is None:
            options, task_kwargs = EnvOptions.split(kwargs)
        else:
            task_kwargs = kwargs
        render_mode = options.render_mode
        checks.one_of("render_mode", render_mode, [None, *self.metadata["render_modes"]])
        self.options = options
        self._robots = make_robot_batch(self.task_class, 1, options, task_kwargs)
        self.params: RobotParams = self._robots.params
        self.dt: float = self._robots.dt
        self.render_mode = render_mode
        self.render_width = options.render_width
        self.render_height = options.render_height
        self.metadata = {**type(self).metadata, "render_fps": render_fps_for(self.dt)}
        self.observation_space = self._robots.observation_space
        self.action_space = self._robots.action_space
        self._action_shape = (self._robots.n_actuators,)
        # step buffers: the action as float64 (1, 2n), the info and reward rows
        self._action_row = np.ones((1, self._robots.n_actuators))
        self._info_row = np.zeros((1, len(self._robots.info_keys)))
        self._reward_row = np.zeros(1)
        self._renderer: RobotRenderer | None = None

    # ------------------------------------------------------------------ properties
    @property
    def task(self) -> Task:
        """The task (its goal arrays have length 1)."""
        return self._robots.task

    @property
    def robots(self) -> RobotBatch:
        """The underlying one-robot :class:`RobotBatch` (read it, do not modify it)."""
        return self._robots

    @property
    def observation_names(self) -> tuple[str, ...]:
        """Names of the observation columns, in order."""
        return self._robots.observation_names

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options`` may hold the task's overrides (the keys of its
        ``reset_options``, see the task's docs; another key raises ``ValueError``)."""
        options = check_reset_options(options, (*self.task_class.reset_options,
                                                 *self._robots.reset_options))
        seed = checks.seed("seed", seed)
        options = self._robots.check_options(options)  # before anything is seeded or changed
        super().reset(seed=seed)
        self._robots.rngs[0] = self.np_random
        obs, info = self._robots.reset(np.zeros(1, dtype=np.int64), options or None)
        if self.render_mode == "human":
            self.render()
        return obs[0], {k: v.item() for k, v in info.items()}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control period; see the class docstring for reward and info."""
        robots = self._robots
        # RobotBatch.step for B = 1, into preallocated rows, with the info built as Python
        # scalars directly. A float array of the right shape is copied into the action
        # row as is (the same float64 values as check_actions gives, without its copy)
        if type(action) is np.ndarray and action.shape == self._action_shape \
                and action.dtype.kind == "f":
            actions = self._action_row
            actions[0] = action
        else:
            actions = check_actions(action, self._action_shape).reshape(1, -1)
        robots.advance(actions, self._action_shape)
        obs, info, reward = robots._assemble(robots._all, self._info_row, self._reward_row)
        obs = robots._stack(obs, robots._all, reset=False)
        if self.render_mode == "human":
            self.render()
        return (obs[0], reward.item(), robots._terminated.item(), False,
                robots.info_scalars(info[0]))

    def get_state(self) -> RobotState:
        """A copy of the robot's whole state (:class:`~earthworm_gym.envs.core.RobotState`:
        body, actuators, friction warm start, task, random generator, floor and fault),
        for :meth:`set_state` here or in another environment built with the same
        arguments (``gym.make`` with the same id and keywords), or in one robot of such a
        vector environment. Call ``reset`` first. Wrappers' state (``TimeLimit``'s step
        count) is not part of it."""
        return self._robots.robot_state(0)

    def set_state(self, state: RobotState) -> np.ndarray:
        """Continue from ``state`` (:meth:`get_state`'s), bit for bit: the same actions then
        give the same observations, rewards, infos and later resets as they gave after
        the state was taken. Returns the observation at that state. A state of another
        task, robot (parameters, segments), control period, model, floor or set of
        observation and fault options raises ``ValueError`` naming the field, and changes
        nothing; other arguments (reward weights, goal ranges) may differ, and the robot then
        continues under this environment's. Behind Gymnasium's wrappers, reset the
        environment once before its first ``set_state`` (the order-enforcing wrapper)."""
        obs = self._robots.set_robot_state(0, state)
        self.np_random = self._robots.rngs[0]  # the env's generator is the robot's (seed -1)
        return obs

    def render(self) -> np.ndarray | None:
        """A frame (``rgb_array``: ``(render_height, render_width, 3)`` uint8) or None."""
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                "You can specify the render_mode at initialization, "
                f'e.g. gym.make("{self.spec.id if self.spec else type(self).__name__}", '
                'render_mode="rgb_array")'
            )
            return None
        if not self._robots.is_reset.all():
            raise gym.error.ResetNeeded("call reset() before render()")
        if self._renderer is None:
            p = self.params
            self._renderer = RobotRenderer(
                p.plate_radius, p.length_contracted, p.length_relaxed, self.render_mode,
                width=self.render_width, height=self.render_height,
                render_fps=self.metadata["render_fps"],
            )
        return draw_robot(self._renderer, self._robots, 0, type(self).__name__)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # pygame surfaces do not pickle; rebuilt on demand
        return state


def draw_robot(renderer: RobotRenderer, robots: RobotBatch, i: int, title: str
               ) -> np.ndarray | None:
    """Draw robot ``i`` of ``robots`` with its trail and goal."""
    plate_xy, plate_heading, lengths = robots.frame_arrays(i)
    t = robots.steps[i] * robots.dt
    return renderer.draw(
        plate_xy, plate_heading, lengths, trail=robots.trail_of(i),
        goal=robots.task.render_goal(robots, i), text=f"{title}   t = {t:.1f} s",
        floor=robots.floor_of(i),
    )
