"""Grid search over the hand-designed gaits (agents/gait_search.py). Small grids only."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents import gait_search as gs
from earthworm_gym import simulate
from earthworm_gym.gaits import DiscreteGait, PhaseGait, preset
from earthworm_gym.params import RobotParams

P = RobotParams.default()
DT = gs.DT_CONTROL


def test_evaluate_matches_independent_computation() -> None:
    gait = preset("rectilinear", P)
    r = gs.evaluate_gait(P, gait, "dynamic", periods=4, settle_periods=1)
    # Independent: simulate 5 periods, head displacement from t = T to t = 5 T.
    tr = simulate(P, gait.targets(P, DT, 5), DT, model="dynamic")
    t = tr.time
    i0 = int(np.argmin(np.abs(t - gait.period)))
    i1 = int(np.argmin(np.abs(t - 5 * gait.period)))
    assert t[-1] == pytest.approx(5 * gait.period)
    d = tr.head_xy[i1] - tr.head_xy[i0]
    speed = math.hypot(*d) / (t[i1] - t[i0])
    assert speed > 0.01
    assert r["speed"] == pytest.approx(speed, rel=1e-12, abs=1e-15)
    assert r["speed_mm_s"] == pytest.approx(1e3 * speed, rel=1e-12)
    assert r["body_lengths_per_period"] == pytest.approx(speed * gait.period / (6 * 0.1), rel=1e-12)
    assert abs(r["lateral_drift"]) < 1e-9 and abs(r["heading_rate"]) < 1e-9
    assert math.isinf(r["turning_radius"])
    assert r["cost_of_transport"] > 0 and math.isfinite(r["cost_of_transport"])
    assert r["gait"] is gait and r["family"] == "discrete" and "110000" in r["label"]


def test_search_sorted_and_best_beats_preset() -> None:
    rect = preset("rectilinear", P)
    cands = [rect] + gs.straight_candidates(P, coarse=True)
    assert len(cands) <= 30
    ranked = gs.search(P, "straight", "dynamic", top=None, candidates=cands)
    assert ranked, "some gait of the coarse grid goes straight"
    speeds = [r["speed"] for r in ranked]
    assert speeds == sorted(speeds, reverse=True)
    assert all(gs.is_straight(r) for r in ranked)
    preset_speed = gs.evaluate_gait(P, rect)["speed"]
    assert any(r["gait"] == rect for r in ranked)
    assert ranked[0]["speed"] >= preset_speed
    assert len(gs.search(P, "straight", top=3, candidates=cands)) == 3
    # Deterministic, and the same with two worker processes.
    again = gs.search(P, "straight", top=None, candidates=cands, processes=2)
    assert [(r["label"], r["speed"], r["cost_of_transport"]) for r in again] == \
        [(r["label"], r["speed"], r["cost_of_transport"]) for r in ranked]


@pytest.mark.parametrize("gait", [DiscreteGait("210000", 1, 0.5),
                                  PhaseGait(1.2, 0.2, 1.0, 0.0, 0.5, 6)])
def test_left_turn_and_mirror(gait) -> None:
    left = gs.evaluate_gait(P, gait)
    right = gs.evaluate_gait(P, gait.mirror())
    assert left["heading_rate"] > 0.005
    assert right["heading_rate"] < 0
    assert abs(left["heading_rate"] + right["heading_rate"]) < 1e-9
    assert left["turning_radius"] == pytest.approx(right["turning_radius"], rel=1e-9)
    assert 0 < left["turning_radius"] < 5


def test_turn_search_sorted_by_heading_rate() -> None:
    cands = gs.turn_candidates(P, coarse=True)[:12]
    ranked = gs.search(P, "turn", top=None, candidates=cands)
    rates = [abs(r["heading_rate"]) for r in ranked]
    assert len(ranked) == len(cands) and rates == sorted(rates, reverse=True)
    best_right = gs.best_turn(P, candidates=cands, direction="right")
    assert best_right["heading_rate"] == pytest.approx(-rates[0], rel=1e-9)


def test_grids_are_on_the_control_grid_and_distinct() -> None:
    for make in (gs.straight_candidates, gs.turn_candidates):
        for dt in (0.05, 0.1):
            cands = make(P, dt_control=dt)
            keys = {g.targets(P, dt, 1).tobytes() + repr(g.period_for(P)).encode()
                    for g in cands}
            assert len(keys) == len(cands)
            for g in cands:
                if isinstance(g, DiscreteGait):
                    assert abs(g.state_duration / dt - round(g.state_duration / dt)) < 1e-9
                else:
                    for x in (g.period, g.lag, g.duty * g.period):
                        assert abs(x / dt - round(x / dt)) < 1e-9
    straight = gs.straight_candidates(P)
    assert 300 <= len(straight) <= 1500
    assert all(g.amplitude_left == g.amplitude_right for g in straight if isinstance(g, PhaseGait))
    assert {g.states for g in straight if isinstance(g, DiscreteGait)} == \
        {"1" * k + "0" * (6 - k) for k in range(1, 6)}
    turn = gs.turn_candidates(P)
    assert all(g.amplitude_left > g.amplitude_right for g in turn if isinstance(g, PhaseGait))
    assert all("2" in g.states and "3" not in g.states for g in turn if isinstance(g, DiscreteGait))


def test_invalid_arguments() -> None:
    with pytest.raises(ValueError, match="straight.*turn"):
        gs.search(P, kind="sideways", candidates=[preset("rectilinear", P)])
    with pytest.raises(ValueError, match="dynamic.*kinematic"):
        gs.search(P, model="explicit", candidates=[preset("rectilinear", P)])
    with pytest.raises(ValueError, match="dynamic.*kinematic"):
        gs.evaluate_gait(P, preset("rectilinear", P), model="nope")
    with pytest.raises(ValueError, match="periods"):
        gs.evaluate_gait(P, preset("rectilinear", P), periods=1)


def test_a_table_label_names_its_rows_period_and_a_short_stroke() -> None:
    """A full-stroke table is labelled by its rows and period; one scaled short of the full
    stroke (benchmarks' slowed versions) also by its largest contraction."""
    from earthworm_gym.gaits import TableGait

    full = TableGait(period=0.8, contraction=[[1.0] * 12, [0.0] * 12])
    half = TableGait(period=1.6, contraction=[[0.5] * 12, [0.0] * 12])
    assert gs.gait_label(full, P) == "table of 2 steps (T=0.8s)"
    assert gs.gait_label(half, P) == "table of 2 steps (T=1.6s) A=0.5"
