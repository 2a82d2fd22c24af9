"""Residual control: a policy's action added to a hand-designed controller's.

Residual policy learning (Silver et al. 2018, Johannink et al. 2019) lets a learner start
from a working controller and learn only a correction: the environment's action becomes

    u = clip(u_controller(obs) + scale * a, -1, 1)

with ``a`` in [-1, 1]^(2n) the learner's action and ``u_controller`` the controller's (any
policy with stable-baselines3's ``predict(obs, state, episode_start)``, such as those of
:mod:`earthworm_gym.policies`, whose state is its gait clock). An all-zero residual plays
the controller unchanged.

* :class:`ResidualAction`: one environment (a ``gymnasium.Wrapper``);
* :class:`ResidualVectorAction`: a vector environment; the controller's clock restarts for
  a robot whose episode ended (``AutoresetMode.SAME_STEP``: the observation returned with
  the end is the next episode's first) or, under ``NEXT_STEP``, at the reset step;
* :class:`ResidualPolicy`: a trained residual policy with the controller added back, for
  evaluation on the plain environment (the same sum, :func:`residual_action`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .checks import positive

__all__ = ["ResidualAction", "ResidualPolicy", "ResidualVectorAction", "residual_action"]


def residual_action(base: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """``clip(base + scale * clip(residual, -1, 1), -1, 1)`` as float32, shapes (N, 2n)
    or (2n,). ``residual`` must have ``base``'s shape and be finite (a NaN would pass the
    clip silently): ``ValueError`` otherwise."""
    res = np.asarray(residual, dtype=np.float64)
    b = np.asarray(base)
    if res.shape != b.shape:
        raise ValueError(f"residual action: shape {res.shape}, the controller's actions have "
                         f"{b.shape}")
    if not np.all(np.isfinite(res)):
        raise ValueError("residual action: every value must be finite")
    u = np.asarray(base, dtype=np.float64) + scale * np.clip(res, -1.0, 1.0)
    return np.clip(u, -1.0, 1.0).astype(np.float32)


def _check(scale: float, controller: Any) -> float:
    if not callable(getattr(controller, "predict", None)):
        raise ValueError("controller must have predict(obs, state, episode_start) "
                         "(an earthworm_gym.policies controller)")
    return positive("scale", scale)


class ResidualAction(gym.Wrapper):
    """One environment whose action is a residual on ``controller``'s (see the module).

    ``scale`` (> 0): the residual's largest change of an action (the actions span 2).
    Spaces are the environment's; ``info["controller_action"]`` is the controller's action
    of the step (2n,)."""

    def __init__(self, env: gym.Env, controller: Any, scale: float = 0.5) -> None:
        super().__init__(env)
        self.scale = _check(scale, controller)
        self.controller = controller
        self._obs: np.ndarray | None = None
        self._clock: Any = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._obs, self._clock = obs, None
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("ResidualAction: call reset() before step()")
        base, self._clock = self.controller.predict(self._obs[None], self._clock,
                                                    np.array([self._clock is None]))
        u = residual_action(base[0], action, self.scale)
        obs, reward, terminated, truncated, info = self.env.step(u)
        self._obs = obs
        info = {**info, "controller_action": base[0]}
        return obs, reward, terminated, truncated, info


class ResidualVectorAction(gym.vector.VectorWrapper):
    """A vector environment whose actions (N, 2n) are residuals on ``controller``'s.

    Equal to N :class:`ResidualAction` environments as the vector environment is to N
    single ones; ``infos["controller_action"]`` (N, 2n)."""

    def __init__(self, env: gym.vector.VectorEnv, controller: Any, scale: float = 0.5) -> None:
        super().__init__(env)
        self.scale = _check(scale, controller)
        self.controller = controller
        self._next_step = (env.metadata.get("autoreset_mode")
                           == gym.vector.AutoresetMode.NEXT_STEP)
        self._obs: np.ndarray | None = None
        self._clock: Any = None
        self._start = np.ones(env.num_envs, dtype=bool)
        self._autoreset = np.zeros(env.num_envs, dtype=bool)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        mask = (kwargs.get("options") or {}).get("reset_mask")
        reset = np.ones(self.num_envs, dtype=bool) if mask is None else np.asarray(mask, bool)
        self._obs = obs if self._obs is None else np.where(reset[:, None], obs, self._obs)
        self._start = self._start | reset
        self._autoreset[reset] = False
        return obs, info

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("ResidualVectorAction: call reset() before step()")
        base, self._clock = self.controller.predict(self._obs, self._clock, self._start)
        u = residual_action(base, actions, self.scale)
        obs, rewards, terminated, truncated, info = self.env.step(u)
        done = np.asarray(terminated) | np.asarray(truncated)
        if self._next_step:  # the step after an end is the reset: its obs starts the clock
            self._start = self._autoreset.copy()
            self._autoreset = done
        else:  # SAME_STEP: obs of an ended robot is already its next episode's first
            self._start = done
        self._obs = obs
        info = {**info, "controller_action": base}
        return obs, rewards, terminated, truncated, info


class ResidualPolicy:
    """A trained residual ``policy`` (SB3's ``predict``) with ``controller`` added back:
    ``predict`` gives the environment's actions, so that it runs on the plain environment.
    Its state is the controller's (the gait clock); the residual policy is not recurrent."""

    def __init__(self, policy: Any, controller: Any, scale: float = 0.5) -> None:
        self.scale = _check(scale, controller)
        self.policy = policy
        self.controller = controller

    @property
    def model(self) -> Any:
        """The residual policy's SB3 model, where it has one (its observation space is the
        environment's; its actions are the corrections)."""
        return getattr(self.policy, "model", None)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        start = np.ones(len(batch), bool) if state is None and episode_start is None \
            else episode_start
        base, state = self.controller.predict(batch, state, start)
        residual, _ = self.policy.predict(batch, None, start, deterministic=deterministic)
        u = residual_action(base, residual, self.scale)
        return (u[0] if single else u), state
