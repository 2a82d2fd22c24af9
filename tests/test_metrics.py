"""Locomotion metrics (docs/model.md, "Metrics") on synthetic trajectories with known answers."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from earthworm_gym import metrics
from earthworm_gym.params import RobotParams

P = RobotParams.default()


@dataclasses.dataclass
class Traj:
    time: np.ndarray
    head_xy: np.ndarray
    head_heading: np.ndarray
    com_xy: np.ndarray
    dissipation: np.ndarray
    params: RobotParams = P


def line(v: float, angle: float, heading: float, t_end: float = 10.0, dt: float = 0.01,
         wobble: float = 0.0, period: float = 1.0, power: float = 0.0) -> Traj:
    """Head moving at speed v along `angle`, with an optional periodic along-track wobble."""
    t = np.arange(round(t_end / dt) + 1) * dt
    s = v * t + wobble * np.sin(2 * np.pi * t / period)
    xy = np.column_stack([s * math.cos(angle), s * math.sin(angle)]) + [0.3, -0.2]
    return Traj(t, xy, np.full(t.size, heading), xy - 0.1, power * t)


def circle(radius: float, omega: float, t_end: float = 12.0, dt: float = 0.01) -> Traj:
    """Head on an exact circle about (1, 2), heading tangent (counter-clockwise)."""
    t = np.arange(round(t_end / dt) + 1) * dt
    phi = omega * t
    xy = np.column_stack([1 + radius * np.cos(phi), 2 + radius * np.sin(phi)])
    return Traj(t, xy, phi + np.pi / 2, xy, 0.01 * t)


def test_average_velocity_constant_speed() -> None:
    tr = line(0.013, 0.4, 0.0, wobble=0.004, period=2.0)
    # the wobble vanishes at whole periods, so only the mean speed remains
    assert metrics.average_velocity(tr, 2.0) == pytest.approx(0.013, rel=1e-12)
    assert metrics.average_velocity(tr, 2.0, settle_periods=0) == pytest.approx(0.013, rel=1e-12)


def test_period_samples_and_per_period() -> None:
    tr = line(0.02, -1.0, 0.3, t_end=7.5, period=1.5, wobble=0.003)
    idx = metrics.period_samples(tr, 1.5)
    np.testing.assert_allclose(tr.time[idx], [1.5, 3.0, 4.5, 6.0, 7.5], atol=1e-12)
    pp = metrics.per_period(tr, 1.5)
    np.testing.assert_allclose(pp["displacement"], 0.03, rtol=1e-12)
    np.testing.assert_allclose(pp["velocity"], 0.02, rtol=1e-10)
    np.testing.assert_array_equal(pp["heading_change"], 0.0)
    assert pp["mean_displacement"] == pytest.approx(0.03, rel=1e-12)
    assert len(pp["displacement"]) == 4


def test_too_short_trajectory_names_needed_duration() -> None:
    tr = line(0.01, 0.0, 0.0, t_end=2.9)
    with pytest.raises(ValueError, match=r"at least 3.0 s"):
        metrics.average_velocity(tr, 1.0)
    with pytest.raises(ValueError, match=r"at least 4.0 s"):
        metrics.per_period(tr, 1.0, settle_periods=2)
    with pytest.raises(ValueError, match="period"):
        metrics.average_velocity(tr, 0.0)
    with pytest.raises(ValueError, match="settle_periods"):
        metrics.average_velocity(tr, 1.0, settle_periods=-1)


@pytest.mark.parametrize("angle, heading, slope", [
    (0.25, 0.0, 0.25), (0.0, 0.25, -0.25), (math.pi / 2 + 0.3, math.pi / 2, 0.3),
    (math.pi - 0.2, 0.0, -0.2),  # travelling backwards at a slope: wrapped to (-pi/2, pi/2]
])
def test_sidewinding_slope_of_straight_line(angle: float, heading: float, slope: float) -> None:
    tr = line(0.01, angle, heading, wobble=0.002, period=1.0)
    assert metrics.sidewinding_slope(tr, 1.0) == pytest.approx(slope, abs=1e-12)


def test_sidewinding_slope_uses_initial_heading_and_is_nan_when_still() -> None:
    tr = line(0.01, 0.5, 0.2)
    tr.head_heading = tr.head_heading + np.linspace(0.0, 1.0, tr.time.size)
    assert metrics.sidewinding_slope(tr, 1.0) == pytest.approx(0.3, abs=1e-12)
    assert math.isnan(metrics.sidewinding_slope(line(0.0, 0.0, 0.0), 1.0))


@pytest.mark.parametrize("radius, omega", [(0.75, 0.3), (2.5, -0.05), (0.2, 1.1)])
def test_fit_circle_recovers_exact_circle(radius: float, omega: float) -> None:
    tr = circle(radius, omega)
    cx, cy, r = metrics.fit_circle(tr, 1.0)
    assert r == pytest.approx(radius, abs=1e-9)
    assert (cx, cy) == pytest.approx((1.0, 2.0), abs=1e-9)
    assert metrics.circle_radius(tr, 1.0) == pytest.approx(radius, abs=1e-9)
    assert metrics.heading_change_per_period(tr, 1.0) == pytest.approx(omega, abs=1e-12)
    np.testing.assert_allclose(metrics.per_period(tr, 1.0)["displacement"],
                               2 * radius * abs(math.sin(omega / 2)), rtol=1e-12)


def test_fit_circle_straight_path_is_infinite() -> None:
    fit = metrics.fit_circle(line(0.02, 0.7, 0.0), 1.0)
    assert fit.radius == math.inf and math.isnan(fit.cx)


def test_cost_of_transport_linear_dissipation() -> None:
    v, power = 0.015, 0.04  # m/s, W
    weight = P.total_mass * P.gravity
    tr = line(v, 1.1, 0.0, power=power, wobble=0.001, period=2.0)
    expect = power / (weight * v)
    assert metrics.cost_of_transport(tr, period=2.0) == pytest.approx(expect, rel=1e-10)
    tr_plain = line(v, 1.1, 0.0, power=power)
    assert metrics.cost_of_transport(tr_plain) == pytest.approx(expect, rel=1e-10)
    assert metrics.cost_of_transport(line(0.0, 0.0, 0.0, power=power)) == math.inf
    assert metrics.cost_of_transport(line(0.0, 0.0, 0.0, power=power), period=1.0) == math.inf


def test_cost_of_transport_on_circle_uses_per_period_chords() -> None:
    radius, omega = 0.8, 0.4
    tr = circle(radius, omega)
    chord = 2 * radius * math.sin(omega / 2)
    n_periods = 11  # t_end 12 s, settle 1 s
    expect = 0.01 * n_periods / (P.total_mass * P.gravity * chord * n_periods)
    assert metrics.cost_of_transport(tr, period=1.0) == pytest.approx(expect, rel=1e-10)
