"""Episode metrics of a :class:`~agents.evaluate.rollouts.Rollout`, their summaries, and the
physics-step check.

Each metric key of the task registry (:data:`agents.tasks.TASKS`) has one function here,
:data:`METRIC_FUNCTIONS`; a task's metrics are the keys its :class:`~agents.tasks.TaskSpec`
lists. Definitions and units: the package docstring of :mod:`agents.evaluate`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np

from agents.evaluate.aggregate import bootstrap_ci
from agents.evaluate.rollouts import Rollout
from agents.tasks import task_spec
from earthworm_gym import metrics
from earthworm_gym.envs.command import WINDOW_S
from earthworm_gym.params import RobotParams

__all__ = ["CHANGE_CI_MIN_EPISODES", "CHANGE_CI_REPS", "METRIC_FUNCTIONS",
           "PHYSICS_DT_CHECK_FACTOR", "PHYSICS_DT_TOLERANCE",
           "RADIUS_MIN_HEADING_DEG", "SETTLE_SPEED_BAND", "SETTLE_YAW_RATE_BAND",
           "command_intervals", "episode_metrics", "physics_dt_check", "relative_change",
           "summarize"]

#: Largest allowed relative change of a headline metric between physics_dt factors 1 and
#: :data:`PHYSICS_DT_CHECK_FACTOR`, of its mean over the episodes and of every episode.
PHYSICS_DT_TOLERANCE = 0.02
#: The physics-step check compares factor 1 with ``physics_dt / PHYSICS_DT_CHECK_FACTOR``
#: (a quarter of the physics step).
PHYSICS_DT_CHECK_FACTOR = 4.0
#: Heading change (deg) below which the turning radius is undefined.
RADIUS_MIN_HEADING_DEG = 1.0

#: ``(rollout, params, period) -> (K,) float64``: one metric of every episode.
MetricFunction = Callable[[Rollout, RobotParams, Any], np.ndarray]


def _time(ro: Rollout) -> np.ndarray:
    """(K,) episode time T = steps * dt, s."""
    return ro.steps * ro.dt


def _speed(ro: Rollout) -> np.ndarray:
    """(K,) centre of mass past the start line along the initial heading / T, m/s."""
    return ro.last("forward_distance") / _time(ro)


def _speed_mm_s(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """1000 * forward_distance(end) / T, mm/s."""
    return 1e3 * _speed(ro)


def _speed_bl_per_period(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """speed * period / body_length, body lengths per gait period (NaN without a period)."""
    if period is None:
        return np.full(len(ro.steps), np.nan)
    return _speed(ro) * np.asarray(period, dtype=np.float64) / params.body_length


def _speed_bl_per_s(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """speed / body_length, body lengths per second."""
    return _speed(ro) / params.body_length


def _lateral_drift_pct(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """100 * |lateral_offset(end)| / forward_distance(end), % (NaN unless it moved forward)."""
    fd, lat = ro.last("forward_distance"), ro.last("lateral_offset")
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(fd > 0, 100.0 * np.abs(lat) / fd, np.nan)


def _cost_of_transport(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """Dissipated energy (J) / (total weight (N) * net centre-of-mass displacement (m))."""
    d, n = ro.data, ro.steps
    energy = np.array([np.sum(d["dissipation"][1:n[i] + 1, i]) for i in range(len(n))])
    disp = np.hypot(ro.last("com_x") - d["com_x"][0], ro.last("com_y") - d["com_y"][0])
    weight = params.total_mass * params.gravity
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(disp > 0, energy / (weight * disp), np.nan)


def _success(ro: Rollout) -> np.ndarray:
    """(K,) bool: the episode ended in success."""
    return ro.last("is_success") > 0.5


def _success_rate(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """1.0 if the episode ended in success, else 0.0."""
    return _success(ro).astype(np.float64)


def _time_to_goal_s(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """T of a successful episode (success ends it), s; NaN otherwise."""
    return np.where(_success(ro), _time(ro), np.nan)


def _radius(xy: np.ndarray, dt: float) -> float:
    """Least-squares circle radius (m) through head positions (k, 2) m sampled every dt s."""
    traj = SimpleNamespace(time=np.arange(len(xy)) * dt, head_xy=xy)
    return float(metrics.fit_circle(traj, dt, 0).radius)


def _turning_radius_m(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """Radius (m) of the least-squares circle through the head positions of every
    control step; NaN when the heading changed by less than :data:`RADIUS_MIN_HEADING_DEG`."""
    d, n = ro.data, ro.steps
    radius = np.full(len(n), np.nan)
    for i in range(len(n)):
        dpsi = d["head_heading"][n[i], i] - d["head_heading"][0, i]
        if n[i] >= 2 and abs(math.degrees(dpsi)) >= RADIUS_MIN_HEADING_DEG:
            xy = np.stack([d["head_x"][:n[i] + 1, i], d["head_y"][:n[i] + 1, i]], axis=1)
            r = _radius(xy, ro.dt)
            radius[i] = r if math.isfinite(r) else np.nan
    return radius


def _final_heading_error_deg(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """|wrapped heading error| at the episode's end, deg."""
    return np.degrees(np.abs(ro.last("heading_error")))


def _reached(ro: Rollout) -> np.ndarray:
    """(K,) int: waypoints reached by the episode's end."""
    return ro.last("waypoints_reached").astype(np.int64)


def _waypoints_reached(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """Waypoints reached by the episode's end."""
    return _reached(ro).astype(np.float64)


def _time_per_waypoint_s(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """T / waypoints reached, s (NaN when none was reached)."""
    reached = _reached(ro)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(reached > 0, _time(ro) / reached, np.nan)


def _path_ratio(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """Head path length up to the last reached waypoint / the polyline start -> waypoint 1
    -> ... -> last reached waypoint (NaN when none was reached)."""
    d, n = ro.data, ro.steps
    reached = _reached(ro)
    ratio = np.full(len(n), np.nan)
    for i in range(len(n)):
        r = int(reached[i])
        if r == 0 or ro.waypoints is None:
            continue
        wr = d["waypoints_reached"][:n[i] + 1, i]
        s_last = int(np.argmax(wr >= r))  # the step the last reached waypoint was hit
        xy = np.stack([d["head_x"][:s_last + 1, i], d["head_y"][:s_last + 1, i]], axis=1)
        path = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
        pts = np.vstack([xy[:1], ro.waypoints[i, :r]])
        straight = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
        ratio[i] = path / straight if straight > 0 else np.nan
    return ratio


#: Command-v0's settling band: the window-averaged speeds within these of the target
#: (10 % of the command region's fastest speed, m/s, and yaw rate, rad/s).
SETTLE_SPEED_BAND = 0.014
SETTLE_YAW_RATE_BAND = 0.0175


def _tracking_rms(ro: Rollout, measured: str, target: str) -> np.ndarray:
    """(K,) RMS over each episode's steps of the window mean after step t minus the
    target after it (the command's mean over the same window)."""
    d, n = ro.data, ro.steps
    return np.array([math.sqrt(np.mean((d[measured][1:n[i] + 1, i]
                                        - d[target][1:n[i] + 1, i]) ** 2))
                     for i in range(len(n))])


def _speed_rms_error_mm_s(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """Command-v0: RMS error of the window-averaged forward speed against its target, mm/s."""
    return 1e3 * _tracking_rms(ro, "mean_forward_speed", "target_forward_speed")


def _yaw_rate_rms_error_deg_s(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """Command-v0: RMS error of the window-averaged yaw rate against its target, deg/s."""
    return np.degrees(_tracking_rms(ro, "mean_yaw_rate", "target_yaw_rate"))


def command_intervals(ro: Rollout, i: int) -> list[tuple[int, int, float, float]]:
    """Episode ``i``'s commands as ``[(first step, end step, speed m/s, yaw rate rad/s)]``:
    the command in force during steps ``first + 1 .. end`` (rows of ``ro.data``)."""
    n = int(ro.steps[i])
    v = ro.data["command_forward_speed"][:n, i]
    w = ro.data["command_yaw_rate"][:n, i]
    starts = [0] + [int(t) for t in np.flatnonzero((np.diff(v) != 0) | (np.diff(w) != 0)) + 1]
    ends = starts[1:] + [n]
    return [(a, b, float(v[a]), float(w[a])) for a, b in zip(starts, ends, strict=True)]


def _settle_time_s(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """Command-v0: mean over the episode's commands of the time from the command's first
    step until both window-averaged speeds stay within the settling band of their targets
    (:data:`SETTLE_SPEED_BAND`, :data:`SETTLE_YAW_RATE_BAND`) to the command's end, s; a
    command that never settles counts its whole duration."""
    d = ro.data
    out = np.empty(len(ro.steps))
    for i in range(len(ro.steps)):
        times = []
        for a, b, _, _ in command_intervals(ro, i):
            rows = slice(a + 1, b + 1)
            inside = (np.abs(d["mean_forward_speed"][rows, i] - d["target_forward_speed"][rows, i])
                      <= SETTLE_SPEED_BAND) & (np.abs(d["mean_yaw_rate"][rows, i]
                                                      - d["target_yaw_rate"][rows, i])
                                               <= SETTLE_YAW_RATE_BAND)
            outside = np.flatnonzero(~inside)
            times.append((outside[-1] + 1 if len(outside) else 0) * ro.dt)
        out[i] = np.mean(times)
    return out


def _energy_per_metre_j_m(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """Dissipated energy (J) over the centre of mass's path length (m), J/m."""
    d, n = ro.data, ro.steps
    out = np.empty(len(n))
    for i in range(len(n)):
        path = float(np.sum(np.hypot(np.diff(d["com_x"][:n[i] + 1, i]),
                                     np.diff(d["com_y"][:n[i] + 1, i]))))
        energy = float(np.sum(d["dissipation"][1:n[i] + 1, i]))
        out[i] = energy / path if path > 0 else np.nan
    return out


def _hold_drift_mm_s(ro: Rollout, params: RobotParams, period: Any) -> np.ndarray:
    """Command-v0: how far the centre of mass moves while a zero command (hold still)
    holds, from one averaging window (:data:`~earthworm_gym.envs.command.WINDOW_S`, the
    time the measured mean needs to reach zero) after the command to its end, over that
    time, mm/s; averaged over the episode's holds weighted by duration (NaN without a hold
    longer than the window). Stopping itself moves the robot (relaxing from a gait: up to
    about 50 mm within the first second); that is charged to the tracking error."""
    d = ro.data
    skip = round(WINDOW_S / ro.dt)
    out = np.full(len(ro.steps), np.nan)
    for i in range(len(ro.steps)):
        moved = held = 0.0
        for a, b, v, w in command_intervals(ro, i):
            if v == 0.0 and w == 0.0 and b - a > skip:
                moved += math.hypot(d["com_x"][b, i] - d["com_x"][a + skip, i],
                                    d["com_y"][b, i] - d["com_y"][a + skip, i])
                held += (b - a - skip) * ro.dt
        if held > 0:
            out[i] = 1e3 * moved / held
    return out


#: metric key -> its function (every key a task of :data:`agents.tasks.TASKS` lists).
METRIC_FUNCTIONS: dict[str, MetricFunction] = {
    "speed_mm_s": _speed_mm_s,
    "speed_bl_per_period": _speed_bl_per_period,
    "speed_bl_per_s": _speed_bl_per_s,
    "lateral_drift_pct": _lateral_drift_pct,
    "cost_of_transport": _cost_of_transport,
    "success_rate": _success_rate,
    "time_to_goal_s": _time_to_goal_s,
    "turning_radius_m": _turning_radius_m,
    "final_heading_error_deg": _final_heading_error_deg,
    "waypoints_reached": _waypoints_reached,
    "time_per_waypoint_s": _time_per_waypoint_s,
    "path_ratio": _path_ratio,
    "speed_rms_error_mm_s": _speed_rms_error_mm_s,
    "yaw_rate_rms_error_deg_s": _yaw_rate_rms_error_deg_s,
    "settle_time_s": _settle_time_s,
    "energy_per_metre_j_m": _energy_per_metre_j_m,
    "hold_drift_mm_s": _hold_drift_mm_s,
}


def episode_metrics(task: str, rollout: Rollout, params: RobotParams,
                    period: float | np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per-episode metrics ``{key: (K,) float64}``: ``episode_time_s`` (s), then the task's
    metrics (:attr:`agents.tasks.TaskSpec.metrics`, in table order).

    ``period``: the gait period (s) for ``speed_bl_per_period``, one for all episodes or
    ``(K,)`` per episode (``None``: NaN).
    """
    spec = task_spec(task)
    out: dict[str, np.ndarray] = {"episode_time_s": _time(rollout).astype(np.float64)}
    for key in spec.metric_keys:
        out[key] = METRIC_FUNCTIONS[key](rollout, params, period)
    return out


def summarize(per_episode: Mapping[str, np.ndarray]) -> dict[str, dict[str, float | int]]:
    """``{"mean": {k: ...}, "std": {k: ...}, "n_valid": {k: ...}}`` over the episodes,
    ignoring NaN (population std, ddof = 0; NaN when no episode has a value)."""
    mean, std, n_valid = {}, {}, {}
    for k, v in per_episode.items():
        v = np.asarray(v, dtype=np.float64)
        ok = np.isfinite(v)
        n_valid[k] = int(ok.sum())
        mean[k] = float(np.mean(v[ok])) if ok.any() else math.nan
        std[k] = float(np.std(v[ok])) if ok.any() else math.nan
    return {"mean": mean, "std": std, "n_valid": n_valid}


def relative_change(m_1: float, m_4: float) -> float:
    """``|m_4 - m_1| / |m_1|`` of a headline value at physics_dt factor 1 (``m_1``) and
    :data:`PHYSICS_DT_CHECK_FACTOR` (``m_4``); NaN (NaN, inf: undefined) counts as
    undefined.

    Both defined: the relative change (``m_1 = 0``: 0 if ``m_4 = 0``, else inf). One
    defined, the other not (an episode that reaches its goal at one step and not at the
    other): inf, a change larger than any tolerance. Neither: NaN (undefined at both).
    """
    ok_1, ok_4 = math.isfinite(m_1), math.isfinite(m_4)
    if ok_1 and ok_4:
        if m_1 == 0:
            return 0.0 if m_4 == 0 else math.inf
        return abs(m_4 - m_1) / abs(m_1)
    return math.inf if ok_1 != ok_4 else math.nan


def _finite_mean(values: np.ndarray) -> float:
    """Mean of the finite values (NaN when there is none), as :func:`summarize`."""
    ok = np.isfinite(values)
    return float(np.mean(values[ok])) if ok.any() else math.nan


#: bootstrap resamples of :func:`physics_dt_check`'s interval of the mean's change, and
#: the fewest episodes on which it gives a verdict (a percentile interval over fewer is too
#: narrow to trust)
CHANGE_CI_REPS = 2000
CHANGE_CI_MIN_EPISODES = 10


def _signed_change(a: np.ndarray, b: np.ndarray) -> tuple[float, tuple[float, float], str]:
    """``(m_4 - m_1) / |m_1|`` of the means over the episodes finite at both factors
    (``a``: factor 1, ``b``: factor 4, one value per episode), its paired-bootstrap 95 %
    interval and :func:`physics_dt_check`'s verdict on it (no ``within`` or ``beyond``
    where an episode is finite at one factor only: the interval leaves it out)."""
    both = np.isfinite(a) & np.isfinite(b)
    pairs = np.stack([a[both], b[both]], axis=1)  # (episodes, 2): resampled by whole rows
    nan2 = (math.nan, math.nan)
    if pairs.shape[0] == 0 or np.mean(pairs[:, 0]) == 0:
        return math.nan, nan2, "undefined"
    m1, m4 = np.mean(pairs, axis=0)
    signed = float((m4 - m1) / abs(m1))
    if pairs.shape[0] < 2:
        return signed, nan2, "undefined"

    def change(r: np.ndarray) -> np.ndarray:  # r: (reps, episodes, 2)
        r1, r4 = r[:, :, 0].mean(axis=1), r[:, :, 1].mean(axis=1)
        zero = np.where(r4 == r1, 0.0, np.copysign(np.inf, r4 - r1))  # m_1 = 0: 0 or +-inf
        return np.where(r1 == 0, zero, (r4 - r1) / np.where(r1 == 0, 1.0, np.abs(r1)))

    with np.errstate(invalid="ignore"):  # percentiles of +-inf ends are NaN: no interval
        lo, hi = (float(x) for x in bootstrap_ci(pairs, change, reps=CHANGE_CI_REPS, rng=0,
                                                 resample="runs", batched=True))
    tol = PHYSICS_DT_TOLERANCE
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return signed, (lo, hi), "undefined"  # resamples of zero mean: no interval
    one_factor_only = bool(np.any(np.isfinite(a) != np.isfinite(b)))  # e.g. a goal met at one
    verdict = ("undecided" if pairs.shape[0] < CHANGE_CI_MIN_EPISODES or one_factor_only
               else "within" if -tol < lo and hi < tol
               else "beyond" if lo >= tol or hi <= -tol else "undecided")
    return signed, (lo, hi), verdict


def physics_dt_check(factor_1: Mapping[tuple[str, str], Sequence[float]],
                     factor_4: Mapping[tuple[str, str], Sequence[float]],
                     seeds: Sequence[int]) -> list[dict[str, Any]]:
    """Compare the headline metric at physics_dt factors 1 and
    :data:`PHYSICS_DT_CHECK_FACTOR`, of the mean and of every episode.

    ``factor_1``, ``factor_4``: ``{(policy, model): per-episode headline values}`` on the
    same episodes (reset seeds ``seeds``, in order; NaN or None where an episode does not
    define the metric); ``factor_4`` must hold every key of ``factor_1``.

    Returns one dict per (policy, model) of ``factor_1``: ``policy``, ``model``,
    ``factor_1``, ``factor_4`` (means over the episodes that define the metric, as
    :func:`summarize`), ``relative_change`` (:func:`relative_change` of the means),
    ``ok_mean`` (it is below :data:`PHYSICS_DT_TOLERANCE`), ``episodes`` (one dict per
    episode: ``seed``, ``factor_1``, ``factor_4``, ``relative_change``, ``diverging``: the
    change is not below the tolerance, inf included; an episode undefined at both factors
    has a NaN change and does not diverge), ``worst_episode`` (the episode dict of the
    largest change, None when none is defined), ``worst_relative_change``,
    ``diverging_episodes`` (their number), ``undefined_episodes`` (undefined at both),
    ``ok_episodes`` (no episode diverges) and ``ok`` (``ok_mean`` and ``ok_episodes``).

    Whether the mean's change is below the tolerance can be undecidable on few episodes:
    where the closed loop is sensitive, each episode's change is a draw of its own and the
    mean's carries their sampling error. So ``signed_change`` (``(m_4 - m_1) / |m_1|`` over
    the episodes defined at both factors, which can differ from ``factor_1`` and
    ``factor_4``, each over its own defined episodes), ``signed_change_ci`` (its 95 %
    percentile interval, a paired bootstrap over those episodes: :data:`CHANGE_CI_REPS`
    resamples, seed 0; ``(nan, nan)`` with fewer than two) and ``mean_verdict``:
    ``"within"`` (the interval lies inside +-tolerance), ``"beyond"`` (wholly outside it),
    ``"undecided"`` (it straddles a bound, fewer than :data:`CHANGE_CI_MIN_EPISODES`
    episodes, or an episode defined at one factor only, a change no interval of the rest
    bounds: more are needed) or ``"undefined"`` (no interval: too few episodes, or
    resamples whose factor-1 mean is 0).

    Raises ``ValueError`` when a key of ``factor_1`` is missing from ``factor_4`` or a
    sequence's length is not ``len(seeds)``.
    """
    seeds = [int(s) for s in seeds]
    check = []
    for (name, m), v1 in factor_1.items():
        if (name, m) not in factor_4:
            raise ValueError(f"physics_dt_check: ({name!r}, {m!r}) has no values at factor "
                             f"{PHYSICS_DT_CHECK_FACTOR:g}")
        a = np.array([math.nan if x is None else x for x in v1], dtype=np.float64)
        b = np.array([math.nan if x is None else x for x in factor_4[(name, m)]],
                     dtype=np.float64)
        if a.shape != (len(seeds),) or b.shape != (len(seeds),):
            raise ValueError(f"physics_dt_check: ({name!r}, {m!r}) has {a.size} values at "
                             f"factor 1 and {b.size} at factor {PHYSICS_DT_CHECK_FACTOR:g}, "
                             f"not one per episode seed ({len(seeds)})")
        episodes = []
        for s, x1, x4 in zip(seeds, a, b, strict=True):
            rel = relative_change(float(x1), float(x4))
            episodes.append({"seed": s, "factor_1": float(x1), "factor_4": float(x4),
                             "relative_change": rel,
                             "diverging": bool(not math.isnan(rel)
                                               and not rel < PHYSICS_DT_TOLERANCE)})
        defined = [e for e in episodes if not math.isnan(e["relative_change"])]
        worst = max(defined, key=lambda e: e["relative_change"]) if defined else None
        n_div = sum(e["diverging"] for e in episodes)
        m1, m4 = _finite_mean(a), _finite_mean(b)
        rel = relative_change(m1, m4)
        ok_mean = bool(math.isfinite(rel) and rel < PHYSICS_DT_TOLERANCE)
        signed, ci, verdict = _signed_change(a, b)
        check.append({"policy": name, "model": m, "factor_1": m1, "factor_4": m4,
                      "relative_change": rel, "ok_mean": ok_mean,
                      "signed_change": signed, "signed_change_ci": ci,
                      "mean_verdict": verdict, "episodes": episodes,
                      "worst_episode": worst,
                      "worst_relative_change": (math.nan if worst is None
                                                else worst["relative_change"]),
                      "diverging_episodes": n_div,
                      "undefined_episodes": len(episodes) - len(defined),
                      "ok_episodes": n_div == 0, "ok": ok_mean and n_div == 0})
    return check
