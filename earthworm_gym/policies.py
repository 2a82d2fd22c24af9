"""Hand-designed gaits and controllers as policies with stable-baselines3's ``predict``.

Every policy here maps observations of the earthworm_gym environments to actions
with the environments' encoding (``u = 2 (target - l_min) / (l_max - l_min) - 1``,
order ``a_1, b_1, ..., a_n, b_n``), so that learned and hand-designed gaits are driven,
evaluated and rendered through exactly the same code path::

    policy = GaitPolicy(gaits.preset("rectilinear", params), params, dt=0.1)
    action, state = policy.predict(obs, state, episode_start)

The recurrent ``state`` SB3 passes around is used as each environment's gait clock: an
int array (n_envs,) of control steps since the gait (re)started; ``episode_start``
resets it. Observations may be one (D,) vector or a batch (N, D).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .gaits import Gait, preset
from .params import RobotParams

__all__ = ["GaitPolicy", "TurnController", "WaypointController", "targets_to_action"]


def targets_to_action(targets: np.ndarray, params: RobotParams) -> np.ndarray:
    """Target lengths (..., n, 2) in m -> actions (..., 2n) float32 in [-1, 1]."""
    t = np.asarray(targets, dtype=np.float64)
    u = 2.0 * (t - params.length_contracted) / params.stroke - 1.0
    return np.clip(u.reshape(*t.shape[:-2], -1), -1.0, 1.0).astype(np.float32)


def _batch(observation: np.ndarray) -> tuple[np.ndarray, bool]:
    obs = np.asarray(observation)
    if obs.ndim == 1:
        return obs[None, :], True
    if obs.ndim != 2:
        raise ValueError(f"observation must have shape (D,) or (N, D), got {obs.shape}")
    return obs, False


def _clock(state: np.ndarray | None, episode_start: np.ndarray | None, n: int) -> np.ndarray:
    clock = np.zeros(n, dtype=np.int64) if state is None else np.array(state, dtype=np.int64)
    if clock.shape != (n,):
        raise ValueError(f"state must have shape ({n},) (one gait clock per env), got {clock.shape}")
    if episode_start is not None:
        clock[np.asarray(episode_start, dtype=bool).reshape(n)] = 0
    return clock


class GaitPolicy:
    """An open-loop hand-designed gait: the action at control step k is the gait's
    target at t = k dt.

    Parameters
    ----------
    gait : the gait (``earthworm_gym.gaits``), built for ``params.n_segments`` segments.
    params : the robot of the environment. dt : the environment's control period (s).
    """

    def __init__(self, gait: Gait, params: RobotParams, dt: float) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt = {dt!r}: must be a finite number > 0 (s)")
        if gait.n_segments != params.n_segments:
            raise ValueError(f"gait has {gait.n_segments} segments, params.n_segments = "
                             f"{params.n_segments}")
        self.gait, self.params, self.dt = gait, params, float(dt)
        period = gait.period_for(params)
        steps = period / self.dt
        # one period of actions, precomputed when the period is a whole number of steps
        self._table = None
        if abs(steps - round(steps)) < 1e-9:
            self._table = targets_to_action(gait.targets(params, self.dt, 1.0), params)

    def actions_at(self, clock: np.ndarray) -> np.ndarray:
        """Actions (N, 2n) for gait clocks (N,) in control steps."""
        if self._table is not None:
            return self._table[np.asarray(clock) % len(self._table)]
        return np.stack([targets_to_action(self.gait.target_at(k * self.dt, self.params),
                                           self.params) for k in clock])

    def predict(self, observation: np.ndarray, state: np.ndarray | None = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, np.ndarray]:
        obs, single = _batch(observation)
        clock = _clock(state, episode_start, len(obs))
        act = self.actions_at(clock)
        return (act[0] if single else act), clock + 1


class _SwitchingController:
    """Chooses per env among gait policies from the observation; restarts the gait
    clock when the choice changes. ``state`` is (2, N): gait clock and current choice."""

    RELAXED = -1

    def __init__(self, policies: Sequence[GaitPolicy], params: RobotParams) -> None:
        self.policies = list(policies)
        self.params = params

    def choose(self, obs: np.ndarray, current: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def predict(self, observation: np.ndarray, state: np.ndarray | None = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, np.ndarray]:
        obs, single = _batch(observation)
        n = len(obs)
        if state is None:
            st = np.zeros((2, n), dtype=np.int64)
            st[1] = -2  # no gait yet
        else:
            st = np.array(state, dtype=np.int64).reshape(2, n)
        if episode_start is not None:
            mask = np.asarray(episode_start, dtype=bool).reshape(n)
            st[0, mask] = 0
            st[1, mask] = -2
        choice = self.choose(obs, st[1])
        st[0, choice != st[1]] = 0  # a new gait starts from its beginning
        st[1] = choice
        act = np.ones((n, 2 * self.params.n_segments), dtype=np.float32)  # relaxed
        for g, pol in enumerate(self.policies):
            rows = choice == g
            if rows.any():
                act[rows] = pol.actions_at(st[0, rows])
        st[0] += 1
        return (act[0] if single else act), st


class TurnController(_SwitchingController):
    """Turn-v0 baseline: turn with the left or the right gait toward the target heading
    and relax (hold still, anchored by friction) once within ``tolerance_deg``.

    ``observation_names``: the environment's column names (``env.unwrapped.observation_names``).
    """

    def __init__(self, left: Gait, params: RobotParams, dt: float,
                 observation_names: Sequence[str], right: Gait | None = None,
                 tolerance_deg: float = 2.0) -> None:
        right = left.mirror() if right is None else right
        super().__init__([GaitPolicy(left, params, dt), GaitPolicy(right, params, dt)], params)
        names = list(observation_names)
        self._isin = names.index("target_heading_error_sin")
        self._icos = names.index("target_heading_error_cos")
        self.tolerance = math.radians(tolerance_deg)

    def choose(self, obs: np.ndarray, current: np.ndarray) -> np.ndarray:
        err = np.arctan2(obs[:, self._isin], obs[:, self._icos])
        choice = np.where(err > 0, 0, 1)
        return np.where(np.abs(err) < self.tolerance, self.RELAXED, choice)


class WaypointController(_SwitchingController):
    """Waypoint-v0 baseline: the straight gait while the current waypoint lies within
    ``bearing_deg`` of the heading, the left or right turning gait otherwise (with
    hysteresis: straight again once the bearing is back under half of it)."""

    def __init__(self, straight: Gait, left: Gait, params: RobotParams, dt: float,
                 observation_names: Sequence[str], right: Gait | None = None,
                 bearing_deg: float = 20.0) -> None:
        right = left.mirror() if right is None else right
        super().__init__([GaitPolicy(straight, params, dt), GaitPolicy(left, params, dt),
                          GaitPolicy(right, params, dt)], params)
        names = list(observation_names)
        self._ifwd = names.index("waypoint_forward")
        self._ileft = names.index("waypoint_left")
        self.bearing = math.radians(bearing_deg)

    def choose(self, obs: np.ndarray, current: np.ndarray) -> np.ndarray:
        bearing = np.arctan2(obs[:, self._ileft], obs[:, self._ifwd])
        turning = np.where(current == 0, np.abs(bearing) > self.bearing,
                           np.abs(bearing) > 0.5 * self.bearing)
        return np.where(turning, np.where(bearing > 0, 1, 2), 0)


def preset_policy(name: str, params: RobotParams, dt: float) -> GaitPolicy:
    """A :class:`GaitPolicy` of a preset gait (rectilinear, circular_left, ...)."""
    return GaitPolicy(preset(name, params), params, dt)
