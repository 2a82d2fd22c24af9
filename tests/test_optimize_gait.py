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


# ----------------------------------------------------------------------------- terrain
#: The tiny robust run of the tests: 2 generations of 4 candidates on 2 floors, 6 s episodes.
TINY_TERRAIN = {"task": "straight", "terrain": "straight_terrain", "floors": 2,
                "evaluations": 8, "popsize": 4, "seed": 0, "start": "wave", "episode_s": 6.0}


def test_terrain_floor_is_the_one_the_environment_draws():
    """terrain_floor(s) is StraightTerrain-v0's floor and start heading of the episode seeded
    s, and straight_episode on it measures what the environment's episode measures."""
    import gymnasium as gym

    from earthworm_gym.policies import GaitPolicy

    seeds = (3, 4)  # 3: a floor the gait crosses at its flat speed; 4: one that slows it
    env = gym.make_vec(og.TERRAIN_ENV_ID, num_envs=len(seeds),
                       vectorization_mode="vector_entry_point", max_episode_steps=30)
    try:
        _, reset_info = env.reset(seed=list(seeds))
        robots = env.unwrapped._robots
        gait = og.load_result("straight")["best"]["gait_object"]
        policy = GaitPolicy(gait, P, 0.1)
        state = None
        for t in range(30):
            action, state = policy.predict(np.zeros((len(seeds), 1)), state,
                                           np.full(len(seeds), t == 0))
            _, _, _, _, info = env.step(action)
        for i, seed in enumerate(seeds):
            field, heading = og.terrain_floor(seed)
            np.testing.assert_array_equal(field.grid, robots.floor_of(i).field().grid)
            assert heading == reset_info["goal_direction"][i]
            ep = og.straight_episode(P, gait, "dynamic", 0.1, 3.0, field, heading)
            assert ep["speed_mm_s"] == pytest.approx(
                1e3 * info["forward_distance"][i] / 3.0, rel=1e-9)
    finally:
        env.close()
    flat = og.straight_episode(P, gait, "dynamic", 0.1, 3.0)
    assert og.straight_episode(P, gait, "dynamic", 0.1, 3.0, *og.terrain_floor(4))[
        "speed_mm_s"] < flat["speed_mm_s"]


def test_the_robust_cma_es_run_improves_on_its_start_and_repeats():
    """#23, item 3: on a tiny budget the robust optimiser ends strictly above its start on
    the terrain distribution (its own floors), and repeats exactly with its seed (with any
    number of worker processes)."""
    pytest.importorskip("cma")
    args = og.Args(**TINY_TERRAIN)
    assert args.floor_seeds == (og.FIRST_OPTIMIZATION_FLOOR, og.FIRST_OPTIMIZATION_FLOOR + 1)
    assert min(args.floor_seeds) >= og.EVALUATION_FLOORS
    a = og.optimize(args, P, log=lambda *_: None)
    b = og.optimize(og.Args(**TINY_TERRAIN), P, log=lambda *_: None)
    assert a["best"]["speed_mm_s"] > a["start"]["speed_mm_s"]
    assert a["best"]["fitness"] == -a["best"]["speed_mm_s"]
    assert a["evaluations"] == 8 and [h[0] for h in a["history"]] == [4, 8]
    assert a["floor_seeds"] == list(args.floor_seeds)
    assert a["best_x"] == b["best_x"] and a["history"] == b["history"]
    assert a["best"]["floor_speeds_mm_s"] == b["best"]["floor_speeds_mm_s"]
    # the recorded objective is the mean over the floors of the gait's own episodes
    again = og.evaluate(P, og.decode(np.array(a["best_x"]), P.n_segments), args)
    assert again["floor_speeds_mm_s"] == a["best"]["floor_speeds_mm_s"]
    assert again["speed_mm_s"] == pytest.approx(np.mean(again["floor_speeds_mm_s"]), rel=1e-15)
    forked = og.optimize(og.Args(**TINY_TERRAIN, processes=2), P, log=lambda *_: None)
    assert forked["best_x"] == a["best_x"] and forked["history"] == a["history"]
    other = og.optimize(og.Args(**{**TINY_TERRAIN, "seed": 1}), P, log=lambda *_: None)
    assert other["best_x"] != a["best_x"]  # the seed matters


def test_the_per_floor_bound_runs_on_one_floor():
    args = og.Args(**{**TINY_TERRAIN, "floor_seed": 3})
    assert args.floor_seeds == (3,)
    r = og.optimize(args, P, log=lambda *_: None)
    assert r["floor_seeds"] == [3] and "oracle" in r["floors_are"]
    assert len(r["best"]["floor_speeds_mm_s"]) == 1
    assert r["best"]["fitness"] <= r["start"]["fitness"]
    assert og.default_out(args).name == "optimized_gait_straight_straight_terrain_floor3.json"


def test_the_committed_robust_gait_is_what_its_floors_measure():
    """The committed robust result: optimised on floors disjoint from the evaluation floors,
    from the grid's best flat gait, ending at or above it there; its recorded per-floor
    speeds are what the gait does on them."""
    r = og.load_result("straight_terrain")
    assert r is not None and r["task"] == "straight" and r["terrain"] == "straight_terrain"
    assert r["start_from"] == "grid" and r["model"] == "dynamic" and r["episode_s"] == 30.0
    assert min(r["floor_seeds"]) >= og.EVALUATION_FLOORS
    assert r["best"]["fitness"] <= r["start"]["fitness"]
    args = og.Args(task="straight", terrain="straight_terrain", floors=len(r["floor_seeds"]),
                   floor_seeds_from=r["floor_seeds"][0])
    assert list(args.floor_seeds) == r["floor_seeds"]
    again = og.evaluate(P, r["best"]["gait_object"], args)
    np.testing.assert_allclose(again["floor_speeds_mm_s"], r["best"]["floor_speeds_mm_s"],
                               rtol=1e-12)
    start = og.evaluate(P, og.load_result("straight")["best"]["gait_object"], args)
    assert start["speed_mm_s"] == pytest.approx(r["start"]["speed_mm_s"], rel=1e-12)


def test_the_terrain_task_compares_with_the_robust_gait():
    from agents.tasks import task_spec

    terrain = {b.name: b for b in task_spec("straight_terrain").baselines}
    assert terrain["cmaes_terrain"].gaits == ("straight_terrain",)
    assert terrain["cmaes_terrain"].optimized and "cmaes" in terrain
    assert "cmaes_terrain" not in {b.name for b in task_spec("straight").baselines}
    from agents.evaluate import baseline_policies, observation_names

    got = {b.name: b for b in baseline_policies("straight_terrain", P, 0.1,
                                                observation_names("straight_terrain", {}))}
    floors = len(og.load_result("straight_terrain")["floor_seeds"])
    assert f"on {floors} StraightTerrain-v0 floors" in got["cmaes_terrain"].label
    assert "floors" not in got["cmaes"].label  # the flat-floor gait's label is unchanged


def test_bad_terrain_arguments_name_the_option():
    for kw, match in [({"terrain": "ice"}, "terrain = 'ice'"),
                      ({"terrain": "straight_terrain", "task": "turn"}, "needs task"),
                      ({"terrain": "straight_terrain", "model": "kinematic"}, "needs model"),
                      ({"floors": 0}, "floors = 0"),
                      ({"floor_seeds_from": 5}, r"floor_seeds_from = 5: must be >= 20"),
                      ({"floor_seed": 3}, "floor_seed = 3: needs terrain"),
                      ({"terrain": "straight_terrain", "floor_seed": -1}, "floor_seed = -1"),
                      ({"processes": 0}, "processes = 0")]:
        with pytest.raises(ValueError, match=match):
            og.Args(**kw)
    with pytest.raises(SystemExit):
        og.main(["--terrain", "ice"])


def test_the_per_fault_bound_measures_as_the_fault_evaluation_does():
    """``--fault K``: one held-out fault, the gait's episode on StraightFault-v0 as
    agents.evaluate.faults measures it (a stuck actuator veers the square wave, so its
    speed along the line drops and it drifts); a tiny run improves on its start or keeps
    it, and writes where the other bounds write."""
    from agents.evaluate.faults import fault_kwargs, fault_metrics
    from earthworm_gym.faults import held_out_faults
    from earthworm_gym.policies import GaitPolicy

    square = og.load_result("straight")["best"]["gait_object"]
    k = 3  # actuator b1 (segment 1, right) stuck relaxed
    fault = held_out_faults(P.n_segments)[k]
    m = fault_metrics(GaitPolicy(square, P, 0.1), {**fault_kwargs(fault), "params": P}, 2, 0)
    got = og.fault_episode(P, square, k, 0.1, 30.0)
    assert got["fault"] == fault.label
    assert got["speed_mm_s"] == pytest.approx(m["speed_mm_s"][0], rel=1e-12)
    assert got["speed_mm_s"] == pytest.approx(m["speed_mm_s"][1], rel=1e-9)  # heading-free
    assert got["lateral_drift"] == pytest.approx(m["lateral_drift_pct"][0] / 100, rel=1e-9)
    sound = og.straight_episode(P, square, "dynamic", 0.1, 30.0)
    assert got["speed_mm_s"] < sound["speed_mm_s"] - 1.0
    # the robot is left-right symmetric: a gait on a right actuator's fault and its mirror
    # on the left one's (k = 0: a1 stuck relaxed) go as fast and drift as far
    lopsided = SegmentGait(0.8, (0.0, 0.1, 0.3, 0.2, 0.5, 0.4), (0.5, 0.4, 0.6, 0.5, 0.5, 0.3),
                           1.0, 0.7)
    right = og.fault_episode(P, lopsided, k, 0.1, 30.0)
    left = og.fault_episode(P, lopsided.mirror(), 0, 0.1, 30.0)
    assert held_out_faults(P.n_segments)[0].label == "a1 stuck 1"
    assert left["speed_mm_s"] == pytest.approx(right["speed_mm_s"], rel=1e-9)
    assert left["lateral_drift"] == pytest.approx(right["lateral_drift"], rel=1e-6, abs=1e-12)
    args = og.Args(task="straight", fault=k, evaluations=16, popsize=8, start="wave")
    r = og.optimize(args, P, log=lambda *_: None)
    assert r["fault"] == fault.label and "oracle" in r["fault_is"]
    assert r["best"]["fitness"] <= r["start"]["fitness"]
    assert og.default_out(args).name == "optimized_gait_straight_fault3.json"
    for kw, match in [({"fault": -1}, "fault = -1"),
                      ({"fault": 0, "task": "turn"}, "needs task = 'straight'"),
                      ({"fault": 0, "terrain": "straight_terrain"}, "needs task = 'straight'")]:
        with pytest.raises(ValueError, match=match):
            og.Args(**kw)
    with pytest.raises(ValueError, match=r"fault = 36: must be in \[0, 35\]"):
        og.fault_episode(P, square, 36, 0.1, 30.0)


def test_the_committed_table_gait_is_what_straight_measures():
    """The committed full-stroke table (benchmarks/straight_ceiling.py --actuators): a
    TableGait of 0/1 contractions on the 0.1 s grid, faster than the square wave it started
    from; played by GaitPolicy on Straight-v0 for its 30 s episode it goes the recorded
    speed, and it is the Straight task's strongest baseline."""
    import gymnasium as gym

    from agents.evaluate import baseline_policies, observation_names
    from earthworm_gym.gaits import TableGait
    from earthworm_gym.policies import GaitPolicy

    r = og.load_result("straight_table")
    assert r is not None and r["task"] == "straight" and r["model"] == "dynamic"
    gait = r["best"]["gait_object"]
    assert isinstance(gait, TableGait) and gait.n_segments == P.n_segments
    table = np.array(gait.contraction)
    assert set(np.unique(table)) <= {0.0, 1.0} and len(table) * 0.1 == pytest.approx(gait.period)
    assert r["best"]["speed_mm_s"] > r["start"]["speed_mm_s"]
    env = gym.make("earthworm_gym/Straight-v0")
    obs, _ = env.reset(seed=0)
    policy, clock = GaitPolicy(gait, P, 0.1), None
    for _ in range(300):
        action, clock = policy.predict(obs, clock)
        obs, _, _, _, info = env.step(action)
    assert 1e3 * info["forward_distance"] / 30.0 == pytest.approx(r["best"]["speed_mm_s"],
                                                                 rel=1e-9)
    got = {b.name: b for b in baseline_policies("straight", P, 0.1, observation_names("straight", {}))}
    assert "steepest ascent over full-stroke tables" in got["table"].label


def test_the_committed_turning_table_is_what_its_measure_gives():
    """The committed turning table (benchmarks/turn_table.py): a TableGait on the 0.1 s grid
    that starts from the CMA-ES turning gait, tabulated, and turns faster; its heading rate
    is what CMA-ES's own measure gives, and the Turn and Waypoint tasks compare with it."""
    from agents import gait_search as gs
    from agents.tasks import task_spec
    from earthworm_gym.gaits import TableGait

    r, cmaes = og.load_result("turn_table"), og.load_result("turn")
    assert r is not None and r["task"] == "turn" and r["model"] == "dynamic"
    gait = r["best"]["gait_object"]
    assert isinstance(gait, TableGait) and gait.period == cmaes["best"]["period"]
    assert len(gait.contraction) * 0.1 == pytest.approx(gait.period)
    rate = gs.evaluate_gait(P, gait, "dynamic", r["periods"], r["settle_periods"], 0.1)
    assert rate["heading_rate_deg_s"] == pytest.approx(r["best"]["heading_rate_deg_s"], rel=1e-12)
    assert r["start"]["heading_rate_deg_s"] == pytest.approx(
        cmaes["best"]["heading_rate_deg_s"], rel=1e-12)
    assert r["best"]["heading_rate_deg_s"] > r["start"]["heading_rate_deg_s"]
    turn = {b.name: b for b in task_spec("turn").baselines}
    assert turn["table_turn"].gaits == ("turn_table",) and turn["table_turn"].optimized
    assert dict(turn["table_turn"].options) == {"tolerance_deg": 3.0, "resume_deg": 5.0}
    from agents.evaluate import baseline_policies, observation_names

    got = {b.name: b for b in baseline_policies("turn", P, 0.1, observation_names("turn", {}))}
    controller = got["table_turn"].policy
    assert np.degrees(controller.tolerance) == pytest.approx(3.0)
    assert np.degrees(controller.resume) == pytest.approx(5.0)
    assert got["table_turn"].label.endswith("; tolerance_deg 3, resume_deg 5)")
    default = got["cmaes_turn"].policy  # a baseline without options keeps the defaults
    assert np.degrees(default.tolerance) == pytest.approx(2.0)
    waypoint = {b.name: b for b in task_spec("waypoint").baselines}
    assert waypoint["table"].gaits == ("straight_table", "turn_table")


def test_baseline_options_are_checked():
    from earthworm_gym.envs.registration import BaselineSpec

    with pytest.raises(ValueError, match="options are for the 'turn' controller"):
        BaselineSpec("x", "gait", ("rectilinear",), options=(("tolerance_deg", 3.0),))
    with pytest.raises(ValueError, match="option 'gain'"):
        BaselineSpec("x", "turn", ("circular_left",), options=(("gain", 3.0),))
    with pytest.raises(ValueError, match="option resume_deg"):
        BaselineSpec("x", "turn", ("circular_left",), options=(("resume_deg", -1.0),))
