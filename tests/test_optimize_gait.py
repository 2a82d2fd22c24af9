"""CMA-ES over open-loop gaits (agents/optimize_gait.py) and its gait family."""

from __future__ import annotations

import numpy as np
import pytest

from agents import optimize_gait as og
from agents.evaluate.baselines import gait_from_dict, gait_to_dict
from earthworm_gym import RobotParams
from earthworm_gym.gaits import PhaseGait, SegmentGait

P = RobotParams.default()


def test_segment_gait_contains_the_phase_gaits():
    phase = PhaseGait(period=1.2, lag=0.2, amplitude_left=1.0, amplitude_right=0.4, duty=0.5)
    seg = SegmentGait(1.2, tuple(i * 0.2 / 1.2 for i in range(6)), (0.5,) * 6, 1.0, 0.4)
    np.testing.assert_array_equal(seg.targets(P, 0.1, 3), phase.targets(P, 0.1, 3))
    assert seg.mirror().amplitude_left == 0.4
    assert gait_from_dict(gait_to_dict(seg)) == seg
    with pytest.raises(ValueError, match=r"SegmentGait.duties\[1\]"):
        SegmentGait(1.0, (0.0, 0.1), (0.5, 1.5))
    with pytest.raises(ValueError, match="one entry per segment"):
        SegmentGait(1.0, (0.0, 0.1), (0.5,))


def test_decode_maps_onto_the_ranges_and_the_control_grid():
    n = P.n_segments
    g = og.decode(np.r_[0.5, np.linspace(-0.5, 1.5, n), np.full(n, 2.0), -1.0, 0.3], n, 0.1)
    assert g.period == pytest.approx(1.7)  # 0.4 + 0.5 * 2.6 = 1.7 s, a multiple of 0.1
    assert all(0.0 <= p < 1.0 for p in g.phases) and g.duties == (og.DUTY_RANGE[1],) * n
    assert (g.amplitude_left, g.amplitude_right) == (0.0, 0.3)
    seg = og.phase_as_segment_gait(PhaseGait(0.8, 0.1, 1.0, 0.5, 0.5))
    np.testing.assert_array_equal(og.decode(og.encode(seg), n).targets(P, 0.1, 2),
                                  seg.targets(P, 0.1, 2))
    start = og.decode(og.start_point("turn", n), n)
    assert start.period == pytest.approx(og.START["turn"][0]) and start.amplitude_right == 0.0
    with pytest.raises(ValueError, match="15 finite numbers"):
        og.decode(np.zeros(14), n)


@pytest.mark.parametrize("task", og.KINDS)
def test_a_tiny_cma_es_run_improves_on_its_start_and_repeats(task):
    pytest.importorskip("cma")
    args = og.Args(task=task, evaluations=24, popsize=8, periods=2, seed=3, start="wave",
                   episode_s=6.0)
    a = og.optimize(args, P, log=lambda *_: None)
    b = og.optimize(args, P, log=lambda *_: None)
    assert a["best"]["fitness"] < a["start"]["fitness"]
    assert a["evaluations"] == 24 and [h[0] for h in a["history"]] == [8, 16, 24]
    assert a["best_x"] == b["best_x"] and a["history"] == b["history"]
    c = og.optimize(og.Args(task=task, evaluations=24, popsize=8, periods=2, seed=4,
                            start="wave", episode_s=6.0), P, log=lambda *_: None)
    assert c["best_x"] != a["best_x"]  # the seed matters


def test_the_committed_results_start_from_the_grid_and_rebuild():
    """The committed runs start from the grid search's best phase gait and keep the best
    candidate, so they end at or above it (Turn above it; Straight found nothing better)."""
    for task in og.KINDS:
        r = og.load_result(task)
        assert r is not None and r["task"] == task and r["model"] == "dynamic"
        assert r["start_from"] == "grid"
        assert r["best"]["fitness"] <= r["start"]["fitness"]
        # the recorded best is what the gait does (the simulation is deterministic)
        again = og.evaluate(P, r["best"]["gait_object"], og.Args(task=task))
        assert og.fitness(again, task) == pytest.approx(r["best"]["fitness"], rel=1e-12)
        assert isinstance(r["best"]["gait_object"], SegmentGait)
        assert r["best"]["smoothed_steps"] == 0
    assert og.load_result("turn")["best"]["fitness"] < og.load_result("turn")["start"]["fitness"]


def test_bad_arguments_name_the_field():
    for kw, match in [({"task": "swim"}, "task = 'swim'"), ({"evaluations": 0}, "evaluations"),
                      ({"sigma0": -1.0}, "sigma0"), ({"model": "explicit"}, "model"),
                      ({"start": "best"}, "start = 'best'"), ({"episode_s": 0.0}, "episode_s")]:
        with pytest.raises(ValueError, match=match):
            og.Args(**kw)
