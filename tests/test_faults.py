"""Actuator faults (earthworm_gym.faults): validation, seeded draws, the stuck and the
slowed actuator against the actuator model, the info and reset option, and the
heading-feedback baseline."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import earthworm_gym  # noqa: F401  (registers the ids)
from earthworm_gym import RobotParams, gaits
from earthworm_gym.envs.straight import StraightEnv
from earthworm_gym.faults import (
    ActuatorFault,
    FaultGenerator,
    faults_from_spec,
    held_out_faults,
)
from earthworm_gym.physics.actuator import actuator_state
from earthworm_gym.policies import GaitPolicy, HeadingFeedbackController

P = RobotParams.default()
N_ACT = 2 * P.n_segments


def square_wave():
    """The 0.8 s square wave, all segments together (the best straight gait)."""
    return gaits.SegmentGait(period=0.8, phases=(0.0,) * P.n_segments,
                             duties=(0.5,) * P.n_segments)


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize("kwargs, field", [
    (dict(segment=0, side="left", kind="stuck", value=1.0), "fault segment"),
    (dict(segment=1.5, side="left", kind="stuck", value=1.0), "fault segment"),
    (dict(segment=1, side="up", kind="stuck", value=1.0), "fault side"),
    (dict(segment=1, side="left", kind="broken", value=1.0), "fault kind"),
    (dict(segment=1, side="left", kind="stuck", value=1.5), "stuck fault value"),
    (dict(segment=1, side="left", kind="stuck", value=float("nan")), "stuck fault value"),
    (dict(segment=1, side="left", kind="slow", value=0.0), "slow fault value"),
    (dict(segment=1, side="left", kind="slow", value=1.2), "slow fault value"),
])
def test_bad_fault_names_its_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        ActuatorFault(**kwargs)


@pytest.mark.parametrize("spec, field", [
    ({"probability": 1.5}, "probability"),
    ({"sides": ("left", "top")}, "sides"),
    ({"kinds": ()}, "kinds"),
    ({"stuck_range": (-2.0, 1.0)}, "stuck_range"),
    ({"slow_range": (0.0, 0.5)}, "slow_range"),
    ({"slow_range": (0.5, 1.5)}, "slow_range"),
    ({"segments": (0,)}, "segments"),
    ({"probabilty": 0.5}, "unknown key"),
    ({"segment": 1, "side": "left", "kind": "stuck"}, "needs exactly the keys"),
    (3.0, "actuator_faults must be"),
])
def test_bad_generator_names_its_field(spec, field):
    with pytest.raises(ValueError, match=field):
        faults_from_spec(spec)


def test_faults_outside_the_robot_are_refused():
    with pytest.raises(ValueError, match=r"fault segment = 7: must be in \[1, 6\]"):
        StraightEnv(actuator_faults={"segment": 7, "side": "left", "kind": "slow", "value": 0.5})
    with pytest.raises(ValueError, match="segments"):
        StraightEnv(actuator_faults={"segments": (2, 9)})
    env = StraightEnv(actuator_faults="default")
    with pytest.raises(ValueError, match="fault segment = 7"):
        env.reset(seed=0, options={"actuator_fault": {"segment": 7, "side": "left",
                                                      "kind": "slow", "value": 0.5}})
    # without the option, the reset option is unknown (the info would not report it)
    with pytest.raises(ValueError, match="actuator_fault"):
        StraightEnv().reset(seed=0, options={"actuator_fault": None})


# --------------------------------------------------------------------------- draws
def test_generator_draws_are_seeded_and_cover_the_distribution():
    gen = FaultGenerator(probability=0.75)
    a = [gen.draw(np.random.default_rng(s), 6) for s in range(400)]
    b = [gen.draw(np.random.default_rng(s), 6) for s in range(400)]
    assert a == b
    faults = [f for f in a if f is not None]
    assert 0.68 < len(faults) / len(a) < 0.82
    assert {f.segment for f in faults} == set(range(1, 7))
    assert {f.side for f in faults} == {"left", "right", "both"}
    assert {f.kind for f in faults} == {"stuck", "slow"}
    for f in faults:
        lo, hi = (-1.0, 1.0) if f.kind == "stuck" else (0.2, 0.8)
        assert lo <= f.value <= hi
    # one episode's draw in the environment is its robot's generator's
    env = StraightEnv(actuator_faults=gen)
    for seed in range(5):
        _, info = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        rng.uniform(-np.pi, np.pi)  # the start heading is drawn first
        expected = gen.draw(rng, 6)
        assert env.unwrapped._robots.fault_of[0] == expected
        assert info["fault_segment"] == (0 if expected is None else expected.segment)


def test_held_out_faults_are_each_actuator_three_ways():
    faults = held_out_faults(6)
    assert len(faults) == 36
    assert sorted({f.actuators for f in faults}) == [(k,) for k in range(12)]
    assert [f.label for f in faults[:3]] == ["a1 stuck 1", "a1 stuck -1", "a1 slow 0.5"]


# --------------------------------------------------------------------------- the physics
def run(env, actions, options=None):
    env.reset(seed=3, options=options)
    robots = env.unwrapped._robots
    lengths, rates, infos = [], [], []
    for a in actions:
        *_, info = env.step(a)
        lengths.append(robots.s[0].copy())
        rates.append(robots.sdot[0].copy())
        infos.append(info)
    return np.array(lengths), np.array(rates), infos


def test_stuck_actuator_holds_its_length_whatever_commanded():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (40, N_ACT))
    for value in (-1.0, 0.3, 1.0):
        fault = ActuatorFault(3, "left", "stuck", value)
        env = StraightEnv(actuator_faults=fault)
        lengths, rates, infos = run(env, actions)
        k = 4  # a_3
        held = P.length_relaxed - (1.0 - value) * 0.5 * P.stroke
        # reached within the first control steps under the speed limits, then exactly held
        assert np.all(lengths[10:, k] == held) and np.all(rates[10:, k] == 0.0)
        assert infos[-1]["fault_segment"] == 3 and infos[-1]["fault_side"] == 1
        assert infos[-1]["fault_kind"] == 1 and infos[-1]["fault_value"] == value
        # the others follow their commands (they move)
        assert np.ptp(lengths[10:, 5]) > 0.5 * P.stroke
    # stuck relaxed: never moves at all
    lengths, rates, _ = run(StraightEnv(actuator_faults=ActuatorFault(2, "both", "stuck", 1.0)),
                            actions)
    assert np.all(lengths[:, 2:4] == P.length_relaxed) and np.all(rates[:, 2:4] == 0.0)


def test_slowed_actuator_follows_the_time_optimal_profile_at_its_fraction():
    """A step command from relaxed to contracted: the slowed actuator's length after t is
    the time-optimal profile with v_max times the fraction (an independent closed form)."""
    frac = 0.4
    env = StraightEnv(actuator_faults=ActuatorFault(1, "right", "slow", frac))
    actions = np.full((12, N_ACT), -1.0)
    lengths, rates, _ = run(env, actions)
    for t in range(12):
        tau = 0.1 * (t + 1)
        slow = actuator_state(P.length_relaxed, 0.0, P.length_contracted, tau,
                              P.actuator_speed * frac, P.actuator_accel)
        sound = actuator_state(P.length_relaxed, 0.0, P.length_contracted, tau,
                               P.actuator_speed, P.actuator_accel)
        assert lengths[t, 1] == pytest.approx(slow[0], abs=1e-12)
        assert lengths[t, 0] == pytest.approx(sound[0], abs=1e-12)
    assert np.max(np.abs(rates[:, 1])) <= frac * P.actuator_speed * (1 + 1e-12)
    assert np.max(np.abs(rates[:, 0])) > frac * P.actuator_speed


def test_sound_robots_are_bit_identical_to_the_unfaulted_environment():
    """No fault drawn (probability 0) or given (None): exactly Straight-v0's episode."""
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1.1, 1.1, (30, N_ACT))
    ref_l, ref_r, ref_i = run(StraightEnv(), actions)
    for env, options in ((StraightEnv(actuator_faults={"probability": 0.0}), None),
                         (StraightEnv(actuator_faults="default"), {"actuator_fault": None})):
        lengths, rates, infos = run(env, actions, options)
        assert np.array_equal(lengths, ref_l) and np.array_equal(rates, ref_r)
        for a, b in zip(infos, ref_i, strict=True):
            assert {k: v for k, v in a.items() if not k.startswith("fault_")} == b
            assert a["fault_segment"] == 0 and a["fault_kind"] == 0


def test_reset_option_fixes_the_fault_for_single_and_vector_envs():
    fault = {"segment": 4, "side": "both", "kind": "slow", "value": 0.5}
    env = gym.make("earthworm_gym/StraightFault-v0")
    _, info = env.reset(seed=0, options={"actuator_fault": fault})
    assert (info["fault_segment"], info["fault_side"], info["fault_kind"],
            info["fault_value"]) == (4, 3, 2, 0.5)
    assert np.array_equal(env.unwrapped._robots.speed[0],
                          [1, 1, 1, 1, 1, 1, 0.5, 0.5, 1, 1, 1, 1])
    vec = gym.make_vec("earthworm_gym/StraightFault-v0", num_envs=3,
                       vectorization_mode="vector_entry_point")
    _, infos = vec.reset(seed=0, options={"actuator_fault": fault})
    assert np.array_equal(infos["fault_segment"], [4, 4, 4])
    _, infos = vec.reset(seed=0)  # drawn again: robot i as a single env seeded i
    for i in range(3):
        _, info = env.reset(seed=i)
        assert infos["fault_segment"][i] == info["fault_segment"]
        assert infos["fault_value"][i] == info["fault_value"]


# --------------------------------------------------------------------------- the baseline
def names():
    return StraightEnv().observation_names


def test_heading_feedback_plays_the_gait_on_the_axis_and_steers_by_the_sign():
    gait = square_wave()
    fb = HeadingFeedbackController(gait, P, 0.1, names(), gain=4.0)
    open_loop = GaitPolicy(gait, P, 0.1)
    cols = list(names())
    obs = np.zeros((3, len(cols)), dtype=np.float32)
    obs[:, cols.index("goal_heading_error_cos")] = 1.0
    obs[1, cols.index("goal_heading_error_sin")] = np.sin(0.1)  # goal 0.1 rad to the left
    obs[1, cols.index("goal_heading_error_cos")] = np.cos(0.1)
    obs[2, cols.index("lateral_offset")] = 0.5  # left of the axis: steer right
    clock = np.array([1, 1, 1])
    act, _ = fb.predict(obs, clock)
    base = open_loop.actions_at(clock)
    assert np.array_equal(act[0], base[0])  # on the axis, heading right: the gait itself
    c1 = np.clip(4.0 * 0.1, -1, 1)
    assert np.allclose(act[1, 1::2], base[1, 1::2] + c1 * (1 - base[1, 1::2]))  # right relaxes
    assert np.array_equal(act[1, 0::2], base[1, 0::2])
    c2 = np.clip(-4.0 * np.arctan(0.5 / 2.0), -1, 1)
    assert np.allclose(act[2, 0::2], base[2, 0::2] - c2 * (1 - base[2, 0::2]))  # left relaxes
    with pytest.raises(ValueError, match="gain"):
        HeadingFeedbackController(gait, P, 0.1, names(), gain=0.0)
    with pytest.raises(ValueError, match="lateral_offset"):
        HeadingFeedbackController(gait, P, 0.1, ["bend_1"])


def test_heading_feedback_holds_the_line_where_the_open_loop_gait_veers():
    """The third segment's left actuator stuck contracted: the open-loop square wave ends
    20 s far off its line; the same gait with heading feedback stays near it."""
    gait = square_wave()
    fault = {"segment": 3, "side": "left", "kind": "stuck", "value": -1.0}
    drift = {}
    for name in ("open", "feedback"):
        env = StraightEnv(actuator_faults=fault)
        obs, _ = env.reset(seed=0)
        policy = GaitPolicy(gait, P, 0.1) if name == "open" else \
            HeadingFeedbackController(gait, P, 0.1, env.observation_names)
        state = None
        for _ in range(200):
            action, state = policy.predict(obs, state)
            obs, _, _, _, info = env.step(action)
        drift[name] = abs(info["lateral_offset"]) / info["forward_distance"]
    assert drift["open"] > 0.3 and drift["feedback"] < 0.05


# --------------------------------------------------------------------------- the evaluation
def test_fault_summary_picks_the_best_open_loop_gait_and_ratios_the_seeds():
    from agents.evaluate.aggregate import iqm
    from agents.evaluate.faults import summarize

    labels = ["sound", "a1 stuck 1", "a1 stuck -1"]

    def pol(sound, faults, drift):
        out = {"sound": {"speed_mm_s": [sound, sound], "lateral_drift_pct": [0.0, 0.0]}}
        for lb, v, d in zip(labels[1:], faults, drift, strict=True):
            out[lb] = {"speed_mm_s": [v - 1, v + 1], "lateral_drift_pct": [d, d / 2]}
        return out

    report = {"faults": labels, "open_loop": ["slow_gait", "fast_gait"],
              "feedback": "fb", "learned": ["s0", "s1", "s2", "s3", "s4"],
              "results": {"slow_gait": pol(40, [30, 34], [1, 2]),
                          "fast_gait": pol(145, [80, 100], [90, 60]),
                          "fb": pol(145, [100, 110], [1, 2])}}
    seeds = [100, 110, 120, 130, 150]
    for name, v in zip(report["learned"], seeds, strict=True):
        report["results"][name] = pol(140, [v, v], [3, 6])
    s = summarize(report, reps=200)
    assert s["best_open_loop"] == "fast_gait"
    assert s["policies"]["fast_gait"]["mean_speed_mm_s"] == 90.0
    assert s["policies"]["fast_gait"]["worst_speed_mm_s"] == 80.0
    assert s["policies"]["fast_gait"]["worst_drift_pct"] == 90.0
    assert s["policies"]["s0"]["faults_over_5pct"] == 1
    assert s["learned_aggregate"]["iqm"] == pytest.approx(iqm(np.array(seeds, float)))
    assert s["iqm_over_best_open_loop"] == pytest.approx(s["learned_aggregate"]["iqm"] / 90.0)
    # P(beat), paired by fault: s0 (100, 100) against fast_gait (80, 100): one win, one tie;
    # against fb (100, 110): one tie, one loss; s4 (150, 150) beats both on both
    assert s["policies"]["s0"]["p_beat_open_loop"] == 0.75
    assert s["policies"]["s0"]["p_beat_feedback"] == 0.25
    assert s["policies"]["s4"]["p_beat_feedback"] == 1.0
    per_seed = [s["policies"][n]["p_beat_feedback"] for n in report["learned"]]
    assert s["p_beat_feedback"] == pytest.approx(np.mean(per_seed))
    assert s["iqm_over_feedback"] == pytest.approx(s["learned_aggregate"]["iqm"] / 105.0)


def test_fault_paths_end_where_the_fault_metrics_are_read():
    from agents.evaluate.faults import _open_loop_gaits, fault_metrics, fault_paths

    params = RobotParams.default()
    policy = GaitPolicy(_open_loop_gaits(params)["cmaes"], params, 0.1)
    fault = ActuatorFault(3, "left", "stuck", -1.0)
    fwd, lat = fault_paths(policy, fault, seed=3, steps=40, params=params)
    m = fault_metrics(policy, {"params": params, "actuator_faults": fault}, 1, 3, steps=40)
    assert fwd.shape == lat.shape == (41,)
    assert fwd[0] == 0.0 and lat[0] == 0.0
    assert 1e3 * fwd[-1] / 4.0 == pytest.approx(m["speed_mm_s"][0], rel=1e-12)
    assert 100 * abs(lat[-1]) / fwd[-1] == pytest.approx(m["lateral_drift_pct"][0], rel=1e-12)
    assert abs(lat[-1]) > 0.0  # the one-sided stuck actuator bends the path
