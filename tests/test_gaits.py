"""Hand-designed gaits (docs/model.md, "Gaits"): state rotation, period, targets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthworm_gym.gaits import PRESETS, DiscreteGait, PhaseGait, preset
from earthworm_gym.params import RobotParams

P = RobotParams.default()
L_MIN, L_MAX = P.length_contracted, P.length_relaxed


def rotate(s: str, k: int) -> str:
    """Independent rotation rule: shift the string k places toward the tail."""
    k %= len(s)
    return s[len(s) - k:] + s[: len(s) - k]


# ------------------------------------------------------------------ DiscreteGait
@pytest.mark.parametrize("states, n_p", [("110000", 1), ("231000", 1), ("2100", 2),
                                         ("123000", 4), ("3100000", 3)])
def test_state_string_follows_rotation_rule(states: str, n_p: int) -> None:
    g = DiscreteGait(states, n_p, 0.5)
    for j in range(15):
        assert g.state_string(j) == rotate(states, j * n_p)


@pytest.mark.parametrize("n, n_p, steps", [(6, 1, 6), (6, 2, 3), (6, 3, 2), (6, 4, 3),
                                           (6, 6, 1), (5, 2, 5), (8, 6, 4)])
def test_period_is_n_over_gcd_steps(n: int, n_p: int, steps: int) -> None:
    g = DiscreteGait("1" + "0" * (n - 1), n_p, 0.25)
    assert g.steps_per_period == steps
    assert g.period == pytest.approx(steps * 0.25, rel=0, abs=1e-15)
    # The state string repeats after exactly `steps` steps and not before.
    assert g.state_string(steps) == g.state_string(0)
    assert all(g.state_string(j) != g.state_string(0) for j in range(1, steps))


def test_targets_shape_range_and_step_values() -> None:
    g = preset("sidewinding", P)
    assert g.state_duration == P.gait_state_duration == 0.5
    tab = g.targets(P, 0.1, 2)
    assert tab.shape == (round(2 * 3.0 / 0.1), 6, 2) == (60, 6, 2)
    assert tab.dtype == np.float64
    assert tab.min() == L_MIN and tab.max() == L_MAX
    expect = {"0": (L_MAX, L_MAX), "1": (L_MIN, L_MIN), "2": (L_MIN, L_MAX), "3": (L_MAX, L_MIN)}
    for k in range(60):
        step = k // 5  # 0.5 s per step at 0.1 s per row
        want = np.array([expect[c] for c in rotate("311120", step)])
        np.testing.assert_array_equal(tab[k], want)
        np.testing.assert_array_equal(tab[k], g.target_at(k * 0.1, P))


def test_unresolved_duration_comes_from_params() -> None:
    g = DiscreteGait("110000")
    with pytest.raises(ValueError, match="state_duration"):
        _ = g.period
    assert g.period_for(P) == 3.0
    assert g.period_for(P.replace(gait_state_duration=0.2)) == pytest.approx(1.2)
    assert g.targets(P, 0.5, 1).shape == (6, 6, 2)
    assert DiscreteGait.from_params("110000", P).period == 3.0


def test_rectilinear_left_equals_right_and_mirror_swaps_columns() -> None:
    tab = preset("rectilinear", P).targets(P, 0.05, 3)
    np.testing.assert_array_equal(tab[..., 0], tab[..., 1])
    for name in ("circular_left", "sidewinding", "circular_right"):
        g = preset(name, P)
        a, b = g.targets(P, 0.05, 2), g.mirror().targets(P, 0.05, 2)
        np.testing.assert_array_equal(a[..., 0], b[..., 1])
        np.testing.assert_array_equal(a[..., 1], b[..., 0])
    assert preset("circular_left", P).mirror() == preset("circular_right", P)
    assert DiscreteGait("231000", 1, 0.5).mirror().states == "321000"


def test_counts_and_family() -> None:
    g = preset("sidewinding")
    assert (g.n1, g.n2, g.n3) == (3, 1, 1) and g.family == "sidewinding"
    assert preset("rectilinear").family == "rectilinear"
    assert preset("rectilinear").n1 == 2
    assert preset("circular_left").family == "circular"
    assert (preset("circular_right").n2, preset("circular_right").n3) == (0, 1)


def test_presets_for_six_and_other_n() -> None:
    assert {k: preset(k).states for k in PRESETS} == {
        "rectilinear": "110000", "circular_left": "210000",
        "circular_right": "310000", "sidewinding": "311120",
    }
    p8 = P.replace(n_segments=8)
    g = preset("sidewinding", p8)
    assert g.states == "31112000" and g.n_segments == 8 and g.period == 4.0
    assert preset("rectilinear", n_segments=2).states == "11"
    with pytest.raises(ValueError, match="n_segments >= 5"):
        preset("sidewinding", n_segments=4)
    with pytest.raises(ValueError, match="gait preset = .crawl.: must be one of .*rectilinear"):
        preset("crawl")
    with pytest.raises(ValueError, match="n_segments"):
        preset("rectilinear", P, n_segments=5)


def test_discrete_invalid_inputs() -> None:
    with pytest.raises(ValueError, match="states"):
        DiscreteGait("1104")
    with pytest.raises(ValueError, match="states"):
        DiscreteGait("")
    with pytest.raises(ValueError, match="n_p"):
        DiscreteGait("110000", 1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="state_duration"):
        DiscreteGait("110000", 1, 0.0)
    with pytest.raises(ValueError, match="state_duration"):
        DiscreteGait("110000", 1, math.inf)
    g = preset("rectilinear", P)
    with pytest.raises(ValueError, match="params.n_segments"):
        g.targets(P.replace(n_segments=5), 0.1, 1)
    with pytest.raises(ValueError, match=r"dt_control.*> 0"):
        g.targets(P, 0.0, 1)
    with pytest.raises(ValueError, match="dt_control"):
        g.targets(P, math.nan, 1)
    with pytest.raises(ValueError, match=r"n_periods.*> 0"):
        g.targets(P, 0.1, -1)
    with pytest.raises(ValueError, match="t = "):
        g.target_at(math.inf, P)


# ------------------------------------------------------------------ PhaseGait
def test_phase_gait_square_wave_values() -> None:
    g = PhaseGait(2.0, 0.0, amplitude_left=0.5, amplitude_right=1.0, duty=0.25)
    tab = g.targets(P, 0.1, 2)
    assert tab.shape == (40, 6, 2)
    stroke = L_MAX - L_MIN
    for k in range(40):
        contracted = (k % 20) < 5  # first 0.25 * 2 s = 5 rows of each period
        want_l = L_MAX - 0.5 * stroke if contracted else L_MAX
        want_r = L_MIN if contracted else L_MAX
        np.testing.assert_allclose(tab[k, :, 0], want_l, rtol=0, atol=1e-15)
        np.testing.assert_allclose(tab[k, :, 1], want_r, rtol=0, atol=1e-15)
    assert tab.min() >= L_MIN and tab.max() <= L_MAX


def test_phase_lag_zero_moves_all_segments_together() -> None:
    tab = PhaseGait(1.5, 0.0, duty=0.4).targets(P, 0.05, 3)
    for i in range(1, 6):
        np.testing.assert_array_equal(tab[:, i], tab[:, 0])


def test_phase_lag_shifts_segments() -> None:
    period, n, dt = 3.0, 6, 0.05
    lag = period / n  # 0.5 s = 10 rows
    g = PhaseGait(period, lag, duty=0.5)
    tab = g.targets(P, dt, 4)
    shift = round(lag / dt)
    for i in range(n):
        # segment i at row k equals segment 0 at row k - i * shift
        np.testing.assert_array_equal(tab[i * shift:, i], tab[: len(tab) - i * shift, 0])
        for t in (0.0, 0.37, 1.2, 2.9):
            np.testing.assert_array_equal(g.target_at(t, P)[i], g.target_at(t - i * lag, P)[0])
    # lag is taken modulo the period
    np.testing.assert_array_equal(PhaseGait(period, lag + 2 * period).targets(P, dt, 2),
                                  PhaseGait(period, lag).targets(P, dt, 2))
    np.testing.assert_array_equal(PhaseGait(period, -lag).targets(P, dt, 2),
                                  PhaseGait(period, period - lag).targets(P, dt, 2))


def test_phase_mirror_and_equal_amplitudes() -> None:
    g = PhaseGait(2.0, 0.3, amplitude_left=0.2, amplitude_right=0.9, duty=0.6)
    a, b = g.targets(P, 0.1, 2), g.mirror().targets(P, 0.1, 2)
    np.testing.assert_array_equal(a[..., ::-1], b)
    assert g.mirror().amplitude_left == 0.9
    s = PhaseGait(2.0, 0.3, 0.7, 0.7).targets(P, 0.1, 2)
    np.testing.assert_array_equal(s[..., 0], s[..., 1])


@pytest.mark.parametrize("kwargs, field", [
    ({"period": 0.0}, "period"), ({"period": -1.0}, "period"), ({"lag": math.nan}, "lag"),
    ({"amplitude_left": 1.2}, "amplitude_left"), ({"amplitude_right": -0.1}, "amplitude_right"),
    ({"duty": 0.0}, "duty"), ({"duty": 1.0}, "duty"), ({"n_segments": 0}, "n_segments"),
])
def test_phase_invalid_inputs(kwargs: dict, field: str) -> None:
    args = {"period": 2.0, "lag": 0.1, **kwargs}
    with pytest.raises(ValueError, match=f"PhaseGait.{field}"):
        PhaseGait(**args)


def test_phase_n_segments_must_match_params() -> None:
    with pytest.raises(ValueError, match="params.n_segments"):
        PhaseGait(2.0, 0.1, n_segments=4).targets(P, 0.1, 1)
    assert PhaseGait(2.0, 0.1, n_segments=4).targets(P.replace(n_segments=4), 0.1, 1).shape == (
        20, 4, 2)


def test_table_gait_equals_the_segment_gait_it_tabulates() -> None:
    """A table of the square wave, and of a per-segment phase pattern on its grid, gives the
    same targets as the SegmentGait, bit for bit, at every control step of two periods."""
    from earthworm_gym.gaits import SegmentGait, TableGait

    p = RobotParams.default()
    for phases in ((0.0,) * 6, (0.0, 0.125, 0.25, 0.375, 0.5, 0.625)):
        seg = SegmentGait(0.8, phases, (0.5,) * 6)
        # row k: segment i contracted while (k / 8 - phase_i) mod 1 < 1/2
        rows = tuple(tuple(float((k / 8 - ph) % 1.0 < 0.5) for ph in phases for _ in "ab")
                     for k in range(8))
        table = TableGait(0.8, rows)
        assert table.n_segments == 6
        np.testing.assert_array_equal(table.targets(p, 0.1, 2), seg.targets(p, 0.1, 2))


def test_table_gait_left_and_right_free_and_mirror() -> None:
    from earthworm_gym.gaits import TableGait

    p = RobotParams.default()
    rows = ((1.0, 0.0) + (0.5, 0.5) * 5, (0.0, 0.25) + (0.0, 0.0) * 5)
    g = TableGait(0.4, rows)
    tab = g.targets(p, 0.1, 1)   # 4 rows: each table row held 0.2 s
    assert tab.shape == (4, 6, 2)
    assert tab[0, 0, 0] == tab[1, 0, 0] == p.length_contracted
    assert tab[0, 0, 1] == p.length_relaxed
    assert tab[2, 0, 1] == p.length_relaxed - 0.25 * p.stroke
    np.testing.assert_array_equal(g.mirror().targets(p, 0.1, 1), tab[:, :, ::-1])
    assert g.mirror().mirror() == g


@pytest.mark.parametrize("rows, field", [
    ((), "TableGait.contraction"),
    (None, "TableGait.contraction"),
    ((0.0, 1.0), "TableGait.contraction"),
    (((0.0, 1.0, 0.5),), "TableGait.contraction"),
    (((0.0, 1.0), (0.0,)), "TableGait.contraction"),
    (((0.0, 1.5),), "TableGait.contraction[0][1]"),
    (((float("nan"), 0.0),), "TableGait.contraction[0][0]"),
])
def test_table_gait_invalid_inputs(rows: tuple, field: str) -> None:
    from earthworm_gym.gaits import TableGait

    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        TableGait(0.8, rows)
    with pytest.raises(ValueError, match="TableGait.period"):
        TableGait(0.0, ((0.0, 0.0),))


def test_every_gait_type_round_trips_through_json_and_bad_types_are_named() -> None:
    import json

    from earthworm_gym.gaits import GAIT_TYPES, SegmentGait, TableGait, gait_from_dict, gait_to_dict

    gaits = (DiscreteGait("210000", 1, 0.5), PhaseGait(1.2, 0.2, 1.0, 0.25, 0.75, 6),
             SegmentGait(0.8, (0.0,) * 6, (0.5,) * 6, 1.0, 0.5),
             TableGait(0.8, ((1.0, 0.0) * 6, (0.0, 0.5) * 6)))
    assert {type(g).__name__ for g in gaits} == set(GAIT_TYPES)
    for g in gaits:
        assert gait_from_dict(json.loads(json.dumps(gait_to_dict(g)))) == g
    for bad in ({"type": "Crawl"}, {"type": ["TableGait"]}, {}):
        with pytest.raises(ValueError, match="gait type .*: must be one of"):
            gait_from_dict(bad)

    class Other(TableGait):
        pass

    with pytest.raises(ValueError, match="only DiscreteGait, PhaseGait, SegmentGait, TableGait"):
        gait_to_dict(Other(0.8, ((0.0, 0.0),)))
