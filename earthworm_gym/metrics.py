"""Locomotion metrics as the paper reports them (docs/model.md, "Metrics"; the paper:
*Dynamic models for Planar Peristaltic Locomotion of a Metameric Earthworm-like Robot*,
Zhou, Fang, Bi, Xu).

All metrics are measured on the head plate over whole gait periods after
``settle_periods`` settling periods. A trajectory is any object with the attributes of
:class:`TrajectoryLike` (the simulator's result, or a small dataclass in tests),
sampled at any uniform spacing. "Once per period" means the samples nearest to
``t_k = time[0] + (settle_periods + k) * period`` for ``k = 0..K``, where ``K >= 2`` is
the number of whole periods that fit after settling.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np

from earthworm_gym.checks import non_negative, positive
from earthworm_gym.params import RobotParams

__all__ = [
    "CircleFit",
    "TrajectoryLike",
    "average_velocity",
    "circle_radius",
    "cost_of_transport",
    "fit_circle",
    "heading_change_per_period",
    "per_period",
    "period_samples",
    "sidewinding_slope",
]

# Slack when counting whole periods, so that a trajectory ending at exactly
# (settle + K) * period (up to float rounding) still counts K periods.
_EPS = 1e-9


class TrajectoryLike(Protocol):
    """What the metrics read from a trajectory of K samples."""

    time: np.ndarray  # (K,) s, uniform spacing, increasing
    head_xy: np.ndarray  # (K, 2) m, head plate centre
    head_heading: np.ndarray  # (K,) rad, unwrapped (continuous)
    com_xy: np.ndarray  # (K, 2) m, centre of mass
    dissipation: np.ndarray  # (K,) J, cumulative friction energy
    params: RobotParams


class CircleFit(NamedTuple):
    """Least-squares circle: centre ``(cx, cy)`` and ``radius``, all in m."""

    cx: float
    cy: float
    radius: float


def period_samples(
    traj: TrajectoryLike, period: float, settle_periods: float = 1
) -> np.ndarray:
    """Indices of the once-per-period samples after settling.

    Parameters
    ----------
    traj : TrajectoryLike
        Trajectory with ``time`` of shape (K,) in s.
    period : float
        Gait period in s, > 0.
    settle_periods : float
        Periods skipped before the first sample, >= 0.

    Returns
    -------
    np.ndarray, shape (P + 1,), int
        Sample indices nearest to ``time[0] + (settle_periods + k) * period``,
        ``k = 0..P``, with ``P >= 2`` whole periods.
    """
    positive("period", period)  # checked only: the arithmetic below takes the values as given
    non_negative("settle_periods", settle_periods)
    time = np.asarray(traj.time, dtype=np.float64)
    if time.ndim != 1 or time.size < 2 or not np.all(np.isfinite(time)):
        raise ValueError(f"traj.time has shape {time.shape}: must be 1-D, finite, >= 2 samples")
    if not np.all(np.diff(time) > 0):
        raise ValueError("traj.time must be strictly increasing")
    duration = time[-1] - time[0]
    n_periods = math.floor(duration / period - settle_periods + _EPS)
    if n_periods < 2:
        need = (settle_periods + 2) * period
        raise ValueError(
            f"trajectory lasts {duration!r} s: the metrics need at least {need!r} s "
            f"({settle_periods} settling + 2 whole periods of {period!r} s)"
        )
    targets = time[0] + (settle_periods + np.arange(n_periods + 1)) * period
    # Nearest sample: the insertion point or the sample just before it.
    hi = np.clip(np.searchsorted(time, targets), 1, time.size - 1)
    idx = np.where(targets - time[hi - 1] <= time[hi] - targets, hi - 1, hi)
    if not np.all(np.diff(idx) > 0):
        raise ValueError(
            f"traj.time spacing {time[1] - time[0]!r} s is too coarse to sample once per "
            f"period of {period!r} s"
        )
    return idx


def _points(traj: TrajectoryLike, period: float, settle_periods: float) -> np.ndarray:
    idx = period_samples(traj, period, settle_periods)
    return np.asarray(traj.head_xy, dtype=np.float64)[idx]


def average_velocity(traj: TrajectoryLike, period: float, settle_periods: float = 1) -> float:
    """Average head speed in m/s: net head displacement (norm) / elapsed time.

    Measured between the first and last once-per-period samples after settling
    (:func:`period_samples`), i.e. over all whole periods after settling.
    """
    idx = period_samples(traj, period, settle_periods)
    xy = np.asarray(traj.head_xy, dtype=np.float64)
    time = np.asarray(traj.time, dtype=np.float64)
    return float(np.linalg.norm(xy[idx[-1]] - xy[idx[0]]) / (time[idx[-1]] - time[idx[0]]))


def per_period(
    traj: TrajectoryLike, period: float, settle_periods: float = 1
) -> dict[str, np.ndarray | float]:
    """Head displacement and heading change of each whole period after settling.

    Returns
    -------
    dict
        ``displacement`` (P,) m, norm of the head displacement over each period;
        ``heading_change`` (P,) rad, signed (counter-clockwise positive) change of the
        head heading over each period; ``velocity`` (P,) m/s, displacement / elapsed time;
        ``mean_displacement`` m, ``mean_heading_change`` rad, ``mean_velocity`` m/s.
    """
    idx = period_samples(traj, period, settle_periods)
    xy = np.asarray(traj.head_xy, dtype=np.float64)[idx]
    heading = np.asarray(traj.head_heading, dtype=np.float64)[idx]
    dt = np.diff(np.asarray(traj.time, dtype=np.float64)[idx])
    disp = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    dpsi = np.diff(heading)
    return {
        "displacement": disp,
        "heading_change": dpsi,
        "velocity": disp / dt,
        "mean_displacement": float(disp.mean()),
        "mean_heading_change": float(dpsi.mean()),
        "mean_velocity": float((disp / dt).mean()),
    }


def heading_change_per_period(
    traj: TrajectoryLike, period: float, settle_periods: float = 1
) -> float:
    """Mean head heading change per period in rad (counter-clockwise positive)."""
    return float(per_period(traj, period, settle_periods)["mean_heading_change"])


def sidewinding_slope(traj: TrajectoryLike, period: float, settle_periods: float = 1) -> float:
    """Angle in rad between the path of the head and its initial heading.

    The path is the total-least-squares line through the once-per-period head
    positions, its direction oriented along the travel (first to last position); the
    angle to ``traj.head_heading[0]`` is wrapped to (-pi/2, pi/2] (counter-clockwise
    positive: a path to the left of the initial heading is positive). ``nan`` if the
    head does not move.
    """
    p = _points(traj, period, settle_periods)
    centred = p - p.mean(axis=0)
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    if s[0] <= 1e-12 * max(float(np.abs(p).max()), 1e-300):
        return math.nan
    d = vt[0]  # principal direction = TLS line direction
    if d @ (p[-1] - p[0]) < 0:
        d = -d
    angle = math.atan2(d[1], d[0]) - float(traj.head_heading[0])
    # A line's angle is defined modulo pi: map to (-pi/2, pi/2].
    a = math.remainder(angle, math.pi)  # in [-pi/2, pi/2]
    return math.pi / 2 if a <= -math.pi / 2 else a


def fit_circle(traj: TrajectoryLike, period: float, settle_periods: float = 1) -> CircleFit:
    """Least-squares circle through the once-per-period head positions.

    Algebraic (Kasa) fit: minimises ``sum (x^2 + y^2 + D x + E y + F)^2`` over D, E, F,
    a linear problem that is exact for points on a circle and close to the geometric
    fit for points near one. The points are centred first for conditioning. If they
    are collinear (a straight path) the radius is ``inf`` and the centre ``nan``.
    For the heading change per period see :func:`heading_change_per_period`.

    Returns
    -------
    CircleFit
        ``(cx, cy, radius)`` in m.
    """
    p = _points(traj, period, settle_periods)
    mean = p.mean(axis=0)
    q = p - mean
    scale = float(np.abs(q).max())
    if scale == 0.0:
        return CircleFit(math.nan, math.nan, math.inf)
    q = q / scale
    a = np.column_stack([q, np.ones(len(q))])
    b = -(q**2).sum(axis=1)
    sol, _, rank, sv = np.linalg.lstsq(a, b, rcond=None)
    if rank < 3 or sv[-1] <= 1e-12 * sv[0]:
        return CircleFit(math.nan, math.nan, math.inf)
    c = -sol[:2] / 2
    r2 = c @ c - sol[2]
    return CircleFit(
        float(mean[0] + scale * c[0]), float(mean[1] + scale * c[1]),
        float(scale * math.sqrt(max(r2, 0.0))),
    )


def circle_radius(traj: TrajectoryLike, period: float, settle_periods: float = 1) -> float:
    """Radius in m of :func:`fit_circle` (``inf`` for a straight path)."""
    return fit_circle(traj, period, settle_periods).radius


def cost_of_transport(
    traj: TrajectoryLike, settle_periods: float = 1, period: float | None = None
) -> float:
    """Dimensionless cost of transport: friction energy / (total weight * distance).

    With ``period``, over the whole periods after settling (:func:`period_samples`);
    the distance is then the sum of the per-period head displacements (the path
    through the once-per-period positions, which ignores the head's back-and-forth
    within a period and follows a circular path). Without ``period``, over the whole
    trajectory (``settle_periods`` is then ignored) with the net head displacement as
    the distance. The total weight is ``params.total_mass * params.gravity`` (N).
    Returns ``inf`` if the distance is 0.
    """
    diss = np.asarray(traj.dissipation, dtype=np.float64)
    xy = np.asarray(traj.head_xy, dtype=np.float64)
    if period is None:
        energy = diss[-1] - diss[0]
        distance = float(np.linalg.norm(xy[-1] - xy[0]))
    else:
        idx = period_samples(traj, period, settle_periods)
        energy = diss[idx[-1]] - diss[idx[0]]
        distance = float(np.linalg.norm(np.diff(xy[idx], axis=0), axis=1).sum())
    if distance == 0.0:
        return math.inf
    weight = traj.params.total_mass * traj.params.gravity
    return float(energy / (weight * distance))
