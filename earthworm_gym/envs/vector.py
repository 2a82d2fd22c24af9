"""Native vector environments: ``num_envs`` robots in one :class:`RobotBatch`.

:class:`EarthwormVectorEnv` steps all robots with one parallel Numba call of the physics
and three serial ones over the batch (actions to targets, the task's step kernel and
``kernels.assemble`` for observations, rewards and infos; see :mod:`.core`). It is
equivalent, bit for bit, to ``SyncVectorEnv`` over ``num_envs`` single environments
wrapped in ``TimeLimit(max_episode_steps)``, in each of Gymnasium's autoreset modes
(``tests/test_vector_env.py``):

* ``reset(seed=s)`` seeds robot i with ``s + i`` (a list gives one seed per robot;
  ``None`` keeps the generators, or draws fresh entropy on the first reset);
  ``options["reset_mask"]`` resets only the robots it marks;
* ``autoreset_mode=NEXT_STEP`` (the default, as Gymnasium's): the step after a robot's
  episode ended resets it instead of stepping it (its action is ignored) and returns its
  reset observation and info, reward 0, ``terminated`` and ``truncated`` False;
* ``autoreset_mode=SAME_STEP``: a robot is reset inside the step that ends its episode:
  the returned observation row is its reset observation; ``infos["final_obs"]`` (object
  array, mask ``infos["_final_obs"]``) holds the last observation of the finished episodes
  and ``infos["final_info"]`` (dict of arrays with ``_key`` masks, mask
  ``infos["_final_info"]``) their last step info (what stable-baselines3 needs);
* ``autoreset_mode=DISABLED``: the caller resets finished robots with
  ``reset(options={"reset_mask": mask})``; stepping a finished robot raises
  ``ResetNeeded``;
* the top-level info entries of a robot reset in the step are its reset info (keys only
  a step has are masked out for it);
* ``max_episode_steps`` truncates (``truncated`` is set on the step that reaches it,
  also when the episode terminates on that step, as ``TimeLimit`` does).

Rendering: ``render_mode="rgb_array"`` only; :meth:`EarthwormVectorEnv.render`
returns a tuple with one frame per robot (as ``SyncVectorEnv`` does).
"""

from __future__ import annotations

import sys
from typing import Any, ClassVar

import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import checks
from .base import EarthwormEnv, draw_robot, make_robot_batch
from .core import (
    RobotBatch,
    RobotState,
    Task,
    check_actions,
    check_reset_options,
    render_fps_for,
    seeds_for,
)
from .options import EnvOptions
from .rendering import RobotRenderer

__all__ = ["EarthwormVectorEnv", "vector_env_class"]


class EarthwormVectorEnv(VectorEnv):
    """``num_envs`` earthworm-like robots doing :attr:`task_class` (see the module docstring).

    Arguments are those of the single environment (the common options of
    :class:`~earthworm_gym.envs.options.EnvOptions` and the task's arguments) plus:

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `num_envs` | int | `1` | number of robots |
    | `max_episode_steps` | int or None | registered limit | truncation; None: never |
    | `autoreset_mode` | AutoresetMode or str | `NEXT_STEP` | `NEXT_STEP`, `SAME_STEP` or `DISABLED` |
    | `render_mode` | None or `"rgb_array"` | `None` | `render()`: one frame per robot |

    Actions ``(num_envs, 2n)``: NaN, inf or a wrong shape raise ``ValueError`` before any
    state changes; out-of-range values are clipped.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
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
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        options: EnvOptions | None = None,
        **kwargs: Any,
    ) -> None:
        if options is None:
            options, task_kwargs = EnvOptions.split(kwargs)
        else:
            task_kwargs = kwargs
        checks.one_of("render_mode", options.render_mode, [None, *self.metadata["render_modes"]])
        if isinstance(max_episode_steps, str) and max_episode_steps == "default":
            max_episode_steps = self.default_max_episode_steps
        if max_episode_steps is not None and not (
                checks.is_integer(max_episode_steps) and max_episode_steps >= 1):
            raise ValueError(
                f"max_episode_steps = {max_episode_steps!r}: must be an int >= 1 or None")
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.options = options
        self._robots: RobotBatch = make_robot_batch(self.task_class, num_envs, options,
                                                    task_kwargs)
        self.num_envs = self._robots.num_robots
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.params = self._robots.params
        self.dt = self._robots.dt
        self.render_mode = options.render_mode
        self.render_width = options.render_width
        self.render_height = options.render_height
        self.metadata = {**type(self).metadata, "render_fps": render_fps_for(self.dt),
                         "autoreset_mode": self.autoreset_mode}
        self.single_observation_space = self._robots.observation_space
        self.single_action_space = self._robots.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._obs = np.zeros((self.num_envs, self.single_observation_space.shape[0]),
                             dtype=np.float32)
        # robots whose episode ended in the last step (NEXT_STEP resets them in the next)
        self._ended = np.zeros(self.num_envs, dtype=bool)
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

        Other ``options`` go to the task of every robot reset (the keys of its
        ``reset_options``, e.g. Turn's ``target_heading``); another key raises
        ``ValueError``.
        """
        B = self.num_envs
        options = check_reset_options(options, ("reset_mask", *self.task.reset_options,
                                                 *self._robots.reset_options))
        seeds = seeds_for(seed, B)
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
        options = robots.check_options(options)  # before any robot is seeded or changed
        for i in idx:
            if seeds[i] is not None or robots.rngs[i] is None:
                robots.rngs[i], _ = seeding.np_random(seeds[i])
        obs, info = robots.reset(idx, options or None)
        self._obs[idx] = obs
        self._ended[idx] = False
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
        """Step every robot, resetting finished ones as ``autoreset_mode`` says."""
        robots = self._robots
        mode = self.autoreset_mode
        ended = self._ended
        if mode is AutoresetMode.DISABLED and ended.any():
            raise ResetNeeded(
                f"robots {np.flatnonzero(ended).tolist()} ended their episodes: reset them "
                "with reset(options={'reset_mask': mask}) before stepping (autoreset DISABLED)")
        restart = ended.any() if mode is AutoresetMode.NEXT_STEP else False
        if restart:
            # the robots to reset are stepped on their last action (never a bad value) and
            # then reset, which overwrites all their state: as if they had not been stepped
            actions = check_actions(actions, (self.num_envs, robots.n_actuators)).copy()
            actions[ended] = robots.last_action[ended]
        obs, reward, terminated, info = robots.step(actions)
        if self.max_episode_steps is not None:
            truncated = robots.steps >= self.max_episode_steps
        else:
            truncated = np.zeros(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        if mode is AutoresetMode.SAME_STEP:
            reset_now = terminated | truncated
            if reset_now.any():
                _final_infos(infos, obs, info, reset_now)
        elif restart:
            reset_now = ended.copy()
            reward[reset_now] = 0.0
            terminated[reset_now] = False
            truncated[reset_now] = False
        else:
            reset_now = None
        if reset_now is not None and reset_now.any():
            idx = np.flatnonzero(reset_now)
            reset_obs, reset_info = robots.reset(idx)
            obs[idx] = reset_obs
            _merge_reset_infos(infos, info, reset_info, idx, reset_now)
        else:
            every = np.ones(self.num_envs, dtype=bool)
            for key, value in info.items():
                infos[key] = value
                infos[f"_{key}"] = every.copy()
        self._ended = terminated | truncated
        self._obs = obs
        return obs.copy(), reward, terminated, truncated, infos

    def get_state(self, index: int) -> RobotState:
        """A copy of robot ``index``'s whole state (see the single environment's
        :meth:`~earthworm_gym.envs.base.EarthwormEnv.get_state`); it must have been reset."""
        return self._robots.robot_state(index)

    def set_state(self, index: int, state: RobotState) -> np.ndarray:
        """Robot ``index`` continues from ``state`` (a single environment's or a robot's of a
        vector environment built with the same arguments), bit for bit; the others are
        unchanged. Returns its observation at that state, ``(D,)`` float32. A state whose
        episode has ended (terminated, or ``max_episode_steps`` reached): with ``NEXT_STEP``
        the next step resets the robot, with ``DISABLED`` it raises ``ResetNeeded`` until
        the robot is reset; ``SAME_STEP`` never holds an ended robot between steps, so such
        a state raises ``ValueError`` there. Checked before anything is written."""
        robots = self._robots
        i = checks.integer("robot index", index, low=0, high=self.num_envs - 1)
        robots.check_state(state)
        ended = bool(state.arrays["_terminated"]) or (
            self.max_episode_steps is not None and state.steps >= self.max_episode_steps)
        if ended and self.autoreset_mode is AutoresetMode.SAME_STEP:
            raise ValueError("state: its episode has ended, and a SAME_STEP vector "
                             "environment resets a robot in the step that ends its episode "
                             "(restore it with NEXT_STEP or DISABLED, or reset)")
        obs = robots._write_state(i, state)  # checked above
        self._obs[i] = obs
        self._ended[i] = ended
        return obs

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


def _autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    """``mode`` as an :class:`AutoresetMode` (its enum, name or value)."""
    if isinstance(mode, AutoresetMode):
        return mode
    for member in AutoresetMode:
        if isinstance(mode, str) and mode.lower() in (member.name.lower(), member.value.lower()):
            return member
    raise ValueError(f"autoreset_mode = {mode!r}: must be one of "
                     f"{[m.name for m in AutoresetMode]} (gymnasium.vector.AutoresetMode)")


def _final_infos(infos: dict[str, Any], obs: np.ndarray, info: dict[str, np.ndarray],
                 done: np.ndarray) -> None:
    """SAME_STEP's ``final_obs`` and ``final_info`` of the robots ``done`` (bool (B,))."""
    idx = np.flatnonzero(done)
    final_obs = np.full(len(done), None, dtype=object)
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


def _merge_reset_infos(infos: dict[str, Any], info: dict[str, np.ndarray],
                       reset_info: dict[str, np.ndarray], idx: np.ndarray,
                       reset: np.ndarray) -> None:
    """Top-level infos when robots ``idx`` were reset in the step: their entries are their
    reset info, and the keys only a step has are masked out for them."""
    alive = ~reset
    for key, value in info.items():
        if key in reset_info:
            value[idx] = reset_info[key]
            infos[key] = value
            infos[f"_{key}"] = np.ones(len(reset), dtype=bool)
        elif alive.any():
            value[idx] = 0
            infos[key] = value
            infos[f"_{key}"] = alive


# ----------------------------------------------------------------------------- per task
#: single environment class -> its vector class (built once, by :func:`vector_env_class`)
_VECTOR_CLASSES: dict[type[EarthwormEnv], type[EarthwormVectorEnv]] = {}


def vector_env_class(env_class: type[EarthwormEnv],
                     max_episode_steps: int | None = None) -> type[EarthwormVectorEnv]:
    """The native vector class of the single environment class ``env_class``.

    Built once per ``env_class`` (the registry, :mod:`.registration`, builds it for every
    entry): an :class:`EarthwormVectorEnv` subclass with the same ``task_class``, named
    after ``env_class`` (``StraightEnv`` -> ``StraightVectorEnv``) and bound in
    ``env_class``'s module under that name, so that it imports, pickles and serves as a
    ``vector_entry_point`` as a class written there would. ``max_episode_steps``: its
    default truncation when constructed directly (``gym.make_vec`` passes the registered
    one); every call for the same class must give the same value.
    """
    cls = _VECTOR_CLASSES.get(env_class)
    if cls is not None:
        if cls.default_max_episode_steps != max_episode_steps:
            raise ValueError(
                f"{cls.__name__}: max_episode_steps = {max_episode_steps!r} differs from the "
                f"{cls.default_max_episode_steps!r} it was built with (one per single "
                f"environment class)")
        return cls
    if not (isinstance(env_class, type) and issubclass(env_class, EarthwormEnv)
            and isinstance(getattr(env_class, "task_class", None), type)
            and issubclass(env_class.task_class, Task)):
        raise ValueError(f"env_class = {env_class!r}: must be an EarthwormEnv subclass with a "
                         "task_class (a Task subclass)")
    base = env_class.__name__
    name = (base[:-3] if base.endswith("Env") else base) + "VectorEnv"
    module = sys.modules[env_class.__module__]
    if hasattr(module, name):
        raise ValueError(f"{env_class.__module__}.{name} exists already: the vector class of "
                         f"{base} is built by the registry, not written")
    task = env_class.task_class
    intro, _, rest = (EarthwormVectorEnv.__doc__ or "").partition("\n\n")
    doc = (f"Vector version of :class:`~{env_class.__module__}.{base}`: ``num_envs`` robots "
           f"doing :class:`~{task.__module__}.{task.__qualname__}` (built by "
           f":func:`~earthworm_gym.envs.vector.vector_env_class`).\n\n{rest}")
    cls = type(name, (EarthwormVectorEnv,), {
        "__module__": env_class.__module__,
        "__qualname__": name,
        "__doc__": doc,
        "task_class": task,
        "default_max_episode_steps": max_episode_steps,
    })
    setattr(module, name, cls)
    _VECTOR_CLASSES[env_class] = cls
    return cls

