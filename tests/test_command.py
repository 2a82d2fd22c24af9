"""Tests of Command-v0 (earthworm_gym/envs/command.py) and CommandController."""

from __future__ import annotations

import math
import os
import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from helpers import reset_alongside, step_alongside

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import earthworm_gym  # noqa: E402, F401  (registers the ids)
from earthworm_gym.envs import CommandEnv, CommandVectorEnv  # noqa: E402
from earthworm_gym.envs.command import (  # noqa: E402
    COMMAND_REGION,
    WINDOW_S,
    body_step_velocities,
    in_region,
)
from earthworm_gym.policies import CommandController, LibraryGait, command_library  # noqa: E402

ID = "earthworm_gym/Command-v0"
N_ACT = 12
COMMAND_KEYS = ("command_forward_speed", "command_yaw_rate", "command_changes")


def commands(env, actions, seed, options=None):
    """[(speed, yaw rate, changes)] after the reset and after every step."""
    _, info = env.reset(seed=seed, options=options)
    out = [tuple(info[k] for k in COMMAND_KEYS)]
    for a in actions:
        info = env.step(a)[4]
        out.append(tuple(info[k] for k in COMMAND_KEYS))
    return out


def test_registered_with_its_limit_and_columns():
    env = gym.make(ID)
    assert env.spec.max_episode_steps == 600 and isinstance(env.unwrapped, CommandEnv)
    assert env.unwrapped.observation_names[-6:] == (
        "command_forward_speed", "command_yaw_rate", "mean_forward_speed", "mean_yaw_rate",
        "target_forward_speed", "target_yaw_rate")
    assert env.unwrapped.task.window_steps == round(WINDOW_S / 0.1) == 24


def test_resampling_is_seeded_and_replays_exactly():
    actions = np.random.default_rng(0).uniform(-1, 1, (400, N_ACT))
    env = CommandEnv(mean_command_interval=2.0)
    first = commands(env, actions, seed=7)
    again = commands(CommandEnv(mean_command_interval=2.0), actions, seed=7)
    assert first == again
    other = commands(env, actions, seed=8)
    assert other != first
    changes = first[-1][2]
    assert 8 <= changes <= 40  # 40 s at a mean interval of 2 s: about 20 changes
    # the command changes exactly when command_changes counts, and only then
    for (v0, w0, c0), (v1, w1, c1) in zip(first[:-1], first[1:], strict=True):
        assert c1 in (c0, c0 + 1)
        if c1 == c0:
            assert (v0, w0) == (v1, w1)
    # every drawn command lies in the region, and each kind occurs
    drawn = set()
    for seed in range(30):
        drawn |= {(v, w) for v, w, _ in commands(CommandEnv(mean_command_interval=0.5),
                                                  actions[:100], seed=seed)}
    region = CommandEnv().task.region
    assert all(in_region(v, w, region) for v, w in drawn)
    assert (0.0, 0.0) in drawn  # zero commands
    assert any(w == 0.0 and v > 0 for v, w in drawn)  # straight
    assert any(w != 0.0 and v == pytest.approx(region["min_turn_radius"] * abs(w), abs=0)
               for v, w in drawn)  # pure turns: the smallest forward speed with the turn
    assert any(w > 0 for _, w in drawn) and any(w < 0 for _, w in drawn)


def test_a_schedule_is_followed_to_the_step():
    schedule = [(0.0, 0.1, 0.0), (1.0, 0.05, 0.1), (2.5, 0.0, 0.0), (2.6, 0.12, -0.15)]
    env = CommandEnv(mean_command_interval=0.2)  # no random change may slip in
    got = commands(env, np.ones((50, N_ACT)), seed=0, options={"schedule": schedule})
    # after step k (k + 1 steps taken) the command in force for the next step shows
    for k, (v, w, changes) in enumerate(got):
        j = max(i for i, (t, _, _) in enumerate(schedule) if round(t / 0.1) <= k)
        assert (v, w) == schedule[j][1:] and changes == j, k
    # the same schedule again, and a fixed command, replay without draws
    assert commands(env, np.ones((50, N_ACT)), seed=5, options={"schedule": schedule}) == got
    fixed = commands(env, np.ones((30, N_ACT)), seed=1, options={"command": (0.07, -0.05)})
    assert set(fixed) == {(0.07, -0.05, 0)}


@pytest.mark.parametrize("options, match", [
    ({"command": (0.3, 0.0)}, r"options\['command'\]: forward speed = 0.3 m/s: must be in "
                              r"\[0, max_forward_speed = 0.14\]"),
    ({"command": (0.1, -0.5)}, r"options\['command'\]: yaw rate = -0.5 rad/s: must be in "
                               r"\[-max_yaw_rate, max_yaw_rate\] = \[-0.175, 0.175\]"),
    ({"command": 0.1}, r"options\['command'\] = 0.1: must be"),
    ({"schedule": [(0.0, 0.1, 0.0), (1.0, -0.01, 0.0)]},
     r"options\['schedule'\]\[1\]: forward speed = -0.01 m/s: must be in \[0, "),
    ({"schedule": [(0.5, 0.1, 0.0)]}, r"options\['schedule'\]\[0\]: .*must be at time 0"),
    ({"schedule": [(0.0, 0.1, 0.0), (0.04, 0.1, 0.1)]}, r"\[1\]: .*at least one control step"),
    ({"schedule": [(0.0, 0.1)]}, r"options\['schedule'\]\[0\] = \(0.0, 0.1\): must be"),
    ({"command": (0.1, 0.0), "schedule": [(0, 0.1, 0)]}, "give one, not both"),
    ({"comand": (0.1, 0.0)}, re.escape("['comand'] unknown: the allowed keys are "
                                       "['command', 'schedule']")),
])
def test_bad_reset_options_raise_naming_the_key_and_range(options, match):
    with pytest.raises(ValueError, match=match):
        gym.make(ID).reset(seed=0, options=options)


def test_reward_terms_against_their_formulas():
    """Recompute the body's speeds, the window means and every reward term from the
    recorded poses and dissipation, independently of the task's kernel."""
    env = CommandEnv(start_heading=0.3, window_s=0.8, speed_sigma=4e-4, yaw_rate_sigma=1e-3,
                     energy_cost_weight=3.0, ctrl_cost_weight=0.01)
    robots = env.robots
    p = env.params
    _, info = env.reset(seed=2, options={"schedule": [(0, 0.1, 0.05), (3.0, 0.04, -0.1)]})
    com = [(info["com_x"], info["com_y"])]
    heading = [float(np.mean(robots.frame_arrays(0)[1]))]  # the plates' mean heading
    rng = np.random.default_rng(3)
    prev_u = np.ones(N_ACT)
    infos = []
    for _ in range(60):
        u = rng.uniform(-1, 1, N_ACT)
        _, reward, _, _, info = env.step(u)
        com.append((info["com_x"], info["com_y"]))
        heading.append(float(np.mean(robots.frame_arrays(0)[1])))
        info["u_change"] = np.mean(((u - prev_u) / 2.0) ** 2)
        info["reward"] = reward
        prev_u = u
        infos.append(info)
    heading = np.array(heading)
    v, w = body_step_velocities(np.array(com), heading, 0.1)
    # the command in force during each step, and zero before the episode
    cmd = np.array([(0.1, 0.05) if k < 30 else (0.04, -0.1) for k in range(60)])
    for k, info in enumerate(infos):
        lo = max(0, k - 7)  # 8 steps, the robot at rest under a zero command before the episode
        mv, mw = v[lo:k + 1].sum() / 8, w[lo:k + 1].sum() / 8
        cv, cw = cmd[lo:k + 1].sum(axis=0) / 8
        assert info["body_forward_speed"] == pytest.approx(v[k], rel=1e-9, abs=1e-12)
        assert info["body_yaw_rate"] == pytest.approx(w[k], rel=1e-9, abs=1e-12)
        assert info["body_heading"] == pytest.approx(heading[k + 1], abs=1e-12)
        assert info["mean_forward_speed"] == pytest.approx(mv, rel=1e-9, abs=1e-12)
        assert info["mean_yaw_rate"] == pytest.approx(mw, rel=1e-9, abs=1e-12)
        assert info["target_forward_speed"] == pytest.approx(cv, rel=1e-12)
        assert info["target_yaw_rate"] == pytest.approx(cw, rel=1e-12)
        assert info["command_forward_speed"] == cmd[min(k + 1, 59)][0]  # the next step's
        assert info["reward_speed"] == pytest.approx(math.exp(-(mv - cv) ** 2 / 4e-4), rel=1e-9)
        assert info["reward_yaw_rate"] == pytest.approx(
            0.5 * math.exp(-(mw - cw) ** 2 / 1e-3), rel=1e-9)
        energy = -3.0 * info["dissipation"] / (p.total_mass * p.gravity * p.body_length)
        assert info["reward_energy"] == pytest.approx(energy, rel=1e-12)
        assert info["reward_ctrl"] == pytest.approx(-0.01 * info["u_change"], rel=1e-9)
        assert info["reward"] == pytest.approx(info["reward_speed"] + info["reward_yaw_rate"]
                                               + info["reward_energy"] + info["reward_ctrl"])
    # the random actions moved and turned the robot, so the checks above were not trivial
    assert np.abs(v).max() > 1e-3 and np.abs(w).max() > 1e-3
    assert min(i["reward_energy"] for i in infos) < 0


@pytest.mark.parametrize("case", ["nominal", "sideways_cheapest", "mass", "friction"])
def test_excess_energy_cost_charges_only_the_work_above_the_friction_floor(case):
    """``energy_cost="excess"``: the step's dissipation minus ``xi_min M g |delta c|`` (a
    lower bound of it, so never negative), recomputed from the recorded centre of mass
    with each robot's own smallest coefficient and mass (a lateral coefficient under the
    forward one; mass or friction randomised); every other term as with the whole
    dissipation charged."""
    from earthworm_gym import RobotParams
    from earthworm_gym.params import P_MASS, P_XI_N, P_XI_TN, P_XI_TP

    kwargs = dict(energy_cost_weight=3.0, ctrl_cost_weight=0.01)
    if case == "sideways_cheapest":
        kwargs["params"] = RobotParams.default(xi_n=0.1)
    elif case == "mass":
        kwargs["randomize_mass"] = (0.6, 0.7)
    elif case == "friction":
        kwargs["randomize_friction"] = (0.6, 0.7)
    excess = CommandEnv(energy_cost="excess", **kwargs)
    whole = CommandEnv(**kwargs)
    options = {"schedule": [(0, 0.1, 0.0), (3.0, 0.05, 0.1)]}
    _, info = excess.reset(seed=2, options=options)
    whole.reset(seed=2, options=options)
    phys = excess.robots.phys[0]
    xi_min = min(phys[P_XI_TP], phys[P_XI_TN], phys[P_XI_N])
    p = excess.params
    expected_xi = {"nominal": 0.15, "sideways_cheapest": 0.1}.get(case)
    if expected_xi is not None:
        assert xi_min == expected_xi == p.xi_min
    else:  # randomised: the robot's own draw, not the nominal robot's
        assert (phys[P_MASS] if case == "mass" else xi_min) < 0.7 * (
            p.plate_mass if case == "mass" else p.xi_min) + 1e-12
    weight = p.n_plates * phys[P_MASS] * p.gravity
    com = np.array([info["com_x"], info["com_y"]])
    rng = np.random.default_rng(4)
    charged = []
    for k in range(80):
        # a square wave, then random targets: forward travel and backward slips both
        u = (np.full(N_ACT, -1.0 if k % 8 < 4 else 1.0) if k < 40
             else rng.uniform(-1, 1, N_ACT))
        _, reward, _, _, info = excess.step(u)
        _, reward_whole, _, _, info_whole = whole.step(u)
        new_com = np.array([info["com_x"], info["com_y"]])
        floor = xi_min * weight * float(np.linalg.norm(new_com - com))
        com = new_com
        assert info["dissipation"] == info_whole["dissipation"]  # the same motion
        assert info["dissipation"] >= floor * (1 - 1e-9)  # the floor bounds it below
        scale = -3.0 / (p.total_mass * p.gravity * p.body_length)  # the nominal robot's
        assert info["reward_energy"] == pytest.approx(
            scale * max(0.0, info["dissipation"] - floor), rel=1e-9, abs=1e-15)
        for key in ("reward_speed", "reward_yaw_rate", "reward_ctrl"):
            assert info[key] == info_whole[key]
        assert reward == pytest.approx(reward_whole - info_whole["reward_energy"]
                                       + info["reward_energy"], rel=1e-12)
        charged.append((info["reward_energy"], info_whole["reward_energy"]))
    charged = np.array(charged)
    assert np.all(charged[:, 0] >= charged[:, 1])  # never more than the whole
    assert charged[:, 0].min() < 0  # waste is charged
    share = np.sum(charged[:, 0]) / np.sum(charged[:, 1])  # both sums negative
    assert 0.1 < share < 0.9  # the travel itself is not


def test_excess_energy_cost_is_refused_where_it_has_no_floor():
    from earthworm_gym.terrain import FrictionField

    with pytest.raises(ValueError, match="energy_cost = 'all'"):
        CommandEnv(energy_cost="all")
    env = CommandEnv(energy_cost="excess", terrain=FrictionField.uniform(0.8))
    with pytest.raises(ValueError, match="energy_cost = 'excess' needs a uniform floor"):
        env.reset(seed=0)


def test_at_rest_under_a_zero_command_full_tracking_and_no_energy_cost():
    env = gym.make(ID)
    obs, _ = env.reset(seed=4, options={"command": (0.0, 0.0)})
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(np.ones(N_ACT))  # relaxed
        assert info["reward_speed"] == 1.0 and info["reward_yaw_rate"] == 0.5
        assert info["reward_energy"] == 0.0 and info["dissipation"] == 0.0
        assert info["reward_ctrl"] == 0.0 and reward == 1.5
        assert not terminated and not truncated
    assert np.all(obs[-6:] == 0.0)
    # moving under a zero command loses tracking reward and pays energy
    info = [env.step(np.full(N_ACT, s))[4] for s in (-1.0, 1.0) * 4][-1]
    assert info["reward_speed"] < 1.0 and info["reward_energy"] < 0.0


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP])
def test_vector_equals_single_envs(mode):
    """Robot i of the vector env equals a single env seeded s + i, through command changes
    and autoresets (NEXT_STEP steps an ended robot once more before its reset: its
    command draws must not shift the next episode's)."""
    n, limit, seed = 3, 25, 40
    # NEXT_STEP: commands change almost every step, so also in the extra step of an ended robot
    interval = 0.4 if mode is AutoresetMode.SAME_STEP else 0.1
    kw = dict(mean_command_interval=interval, randomize_friction=(0.8, 1.2))
    vec = gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point",
                       max_episode_steps=limit, autoreset_mode=mode, **kw)
    assert isinstance(vec.unwrapped, CommandVectorEnv)
    singles = [CommandEnv(**kw) for _ in range(n)]
    reset_alongside(vec, singles, seed)
    if mode is AutoresetMode.SAME_STEP:
        ends = step_alongside(vec, singles, limit, steps=60)
        assert ends["truncated"] >= 2 * n
    else:
        rng = np.random.default_rng(0)
        ended = np.zeros(n, dtype=bool)
        for _ in range(60):
            actions = rng.uniform(-1, 1, (n, N_ACT))
            obs, rewards, terminated, truncated, infos = vec.step(actions)
            for i, env in enumerate(singles):
                if ended[i]:
                    o, info = env.reset()
                    r = 0.0
                else:
                    o, r, _, _, info = env.step(actions[i])
                assert np.array_equal(obs[i], o) and rewards[i] == r
                assert all(infos[k][i] == v for k, v in info.items())
            ended = truncated.copy()
    assert max(int(env.task.changes[0]) for env in singles) > 0  # commands changed
    # a schedule goes to every robot reset
    obs, infos = vec.reset(seed=1, options={"schedule": [(0, 0.05, 0.1)]})
    assert np.all(infos["command_forward_speed"] == 0.05)


def test_error_integrals_are_observed_only_when_asked_and_leave_the_rest_alone():
    """With ``error_integral_time`` two goal columns follow the others: per step
    I <- exp(-dt / tau) I + dt (x_t - x_c) of the step's body velocity (info) minus the
    command observed before the step, zeroed at reset; every other observation, reward
    and info value is bit for bit the default environment's."""
    tau, dt, seed = 1.5, 0.1, 7
    kw = dict(mean_command_interval=0.5, gait_clock_period=0.8)
    plain, with_int = CommandEnv(**kw), CommandEnv(error_integral_time=tau, **kw)
    names = with_int.observation_names
    assert names[-4:-2] == ("speed_error_integral", "yaw_rate_error_integral")
    assert plain.observation_names == names[:-4] + names[-2:]  # the clock stays last
    keep = [names.index(c) for c in plain.observation_names]
    iv, iw = names.index("speed_error_integral"), names.index("yaw_rate_error_integral")
    length = with_int.params.body_length
    o1, info1 = plain.reset(seed=seed)
    o2, info2 = with_int.reset(seed=seed)
    assert np.array_equal(o1, o2[keep]) and o2[iv] == 0.0 and o2[iw] == 0.0
    assert info1.keys() == info2.keys()
    rng = np.random.default_rng(3)
    i_v = i_w = 0.0
    decay = math.exp(-dt / tau)
    changes = 0
    for _ in range(80):
        a = rng.uniform(-1, 1, N_ACT)
        cmd_v, cmd_w = info2["command_forward_speed"], info2["command_yaw_rate"]
        o1, r1, _, _, info1 = plain.step(a)
        o2, r2, _, _, info2 = with_int.step(a)
        assert np.array_equal(o1, o2[keep]) and r1 == r2
        assert all(info1[k] == info2[k] for k in info1)
        i_v = decay * i_v + dt * (info2["body_forward_speed"] - cmd_v)
        i_w = decay * i_w + dt * (info2["body_yaw_rate"] - cmd_w)
        assert o2[iv] == pytest.approx(i_v / length, rel=1e-5, abs=1e-7)  # float32 obs
        assert o2[iw] == pytest.approx(i_w, rel=1e-5, abs=1e-7)
        changes = info2["command_changes"]
    assert changes > 3 and abs(i_w) > 1e-3  # commands changed, the integral moved
    o2, _ = with_int.reset(seed=seed + 1)
    assert o2[iv] == 0.0 and o2[iw] == 0.0
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="error_integral_time"):
            CommandEnv(error_integral_time=bad)


def test_heading_drift_is_observed_and_rewarded_only_when_asked():
    """With ``heading_drift_time`` one goal column follows the others (after the error
    integrals) and one reward term the task's others: per step D <- exp(-dt / tau) D +
    dt (w_bar - w_t) of the window-mean yaw rate minus its target (info), zeroed at reset,
    and reward_heading_drift = weight exp(-D^2 / sigma), added last to the reward; every
    other observation, reward term and info value is bit for bit the default's."""
    tau, dt, seed, weight, sigma = 2.0, 0.1, 5, 0.7, 2e-4
    kw = dict(mean_command_interval=0.5, gait_clock_period=0.8)
    plain = CommandEnv(**kw)
    drift = CommandEnv(heading_drift_time=tau, heading_drift_reward_weight=weight,
                       heading_drift_sigma=sigma, **kw)
    both = CommandEnv(heading_drift_time=tau, error_integral_time=1.0, **kw)
    names = drift.observation_names
    assert names[-3] == "heading_drift" and plain.observation_names == names[:-3] + names[-2:]
    assert both.observation_names[-5:-2] == ("speed_error_integral",
                                             "yaw_rate_error_integral", "heading_drift")
    # with both options each column holds what it holds with its option alone
    integrals = CommandEnv(error_integral_time=1.0, **kw)
    alone = CommandEnv(heading_drift_time=tau, **kw)
    for env in (both, integrals, alone):
        env.reset(seed=seed)
    rng = np.random.default_rng(8)
    for _ in range(30):
        a = rng.uniform(-1, 1, N_ACT)
        ob, rb, _, _, ib = both.step(a)
        oi, _, _, _, _ = integrals.step(a)
        oa, ra, _, _, ia = alone.step(a)
        assert np.array_equal(ob[-5:-3], oi[-4:-2]) and ob[-3] == oa[-3]
        assert rb == ra and ib["reward_heading_drift"] == ia["reward_heading_drift"]
    keep = [names.index(c) for c in plain.observation_names]
    col = names.index("heading_drift")
    o1, info1 = plain.reset(seed=seed)
    o2, info2 = drift.reset(seed=seed)
    assert np.array_equal(o1, o2[keep]) and o2[col] == 0.0
    rng = np.random.default_rng(4)
    d = 0.0
    decay = math.exp(-dt / tau)
    for _ in range(80):
        a = rng.uniform(-1, 1, N_ACT)
        o1, r1, _, _, info1 = plain.step(a)
        o2, r2, _, _, info2 = drift.step(a)
        assert np.array_equal(o1, o2[keep]) and all(info1[k] == info2[k] for k in info1)
        assert set(info2) - set(info1) == {"reward_heading_drift"}
        d = decay * d + dt * (info2["mean_yaw_rate"] - info2["target_yaw_rate"])
        assert o2[col] == pytest.approx(d, rel=1e-5, abs=1e-8)  # float32 observation
        assert info2["reward_heading_drift"] == pytest.approx(weight * math.exp(-d * d / sigma),
                                                              rel=1e-12)
        assert r2 == r1 + info2["reward_heading_drift"]  # the last term of the sum
    assert abs(d) > 1e-3 and info2["reward_heading_drift"] < 0.99 * weight  # it moved
    o2, _ = drift.reset(seed=seed + 1)
    assert o2[col] == 0.0
    # relaxed, at rest, under a zero command: the drift term's full reward
    drift.reset(seed=0, options={"command": (0.0, 0.0)})
    for _ in range(3):
        _, _, _, _, info = drift.step(np.ones(N_ACT))
        assert info["dissipation"] == 0.0 and info["reward_heading_drift"] == weight
    for key, bad in (("heading_drift_time", 0.0), ("heading_drift_time", math.nan),
                     ("heading_drift_sigma", 0.0), ("heading_drift_reward_weight", -0.1)):
        with pytest.raises(ValueError, match=key):
            CommandEnv(**{"heading_drift_time": 1.0, key: bad})


def test_vector_equals_single_envs_with_error_integrals():
    n, seed = 3, 11
    kw = dict(mean_command_interval=0.4, error_integral_time=2.0, heading_drift_time=3.0)
    vec = gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point",
                       max_episode_steps=20, autoreset_mode=AutoresetMode.SAME_STEP, **kw)
    singles = [CommandEnv(**kw) for _ in range(n)]
    reset_alongside(vec, singles, seed)
    ends = step_alongside(vec, singles, 20, steps=45)
    assert ends["truncated"] >= 2 * n


def test_render_draws_command_and_measured_velocity():
    env = CommandEnv(render_mode="rgb_array", start_heading=0.0)
    env.reset(seed=0, options={"command": (0.1, 0.1)})
    frame = env.render()
    env.reset(seed=0, options={"command": (0.0, 0.0)})
    other = env.render()
    assert frame.shape == other.shape == (480, 640, 3)
    assert not np.array_equal(frame, other)  # the commanded path is drawn


# --------------------------------------------------------------------------- controller
@pytest.fixture(scope="module")
def controller():
    env = CommandEnv()
    return CommandController(env.params, env.dt, env.observation_names)


def test_the_library_covers_the_command_region(controller):
    lib = controller.library
    assert len(lib) > 50
    assert all(isinstance(g, LibraryGait) for g in lib)
    speeds = np.array([g.forward_speed for g in lib])
    rates = np.array([g.yaw_rate for g in lib])
    assert speeds.max() >= COMMAND_REGION["max_forward_speed"]
    assert rates.max() >= COMMAND_REGION["max_yaw_rate"] and rates.min() <= -COMMAND_REGION[
        "max_yaw_rate"]
    assert speeds.min() >= 0.0  # no gait goes backward
    # every library period divides the window: the window mean of a gait has no ripple
    for g in lib:
        q = WINDOW_S / g.gait.period_for(controller.params)
        assert abs(q - round(q)) < 1e-9


def test_lookup_returns_the_nearest_library_gait(controller):
    lib = controller.library
    speeds = np.array([g.forward_speed for g in lib])
    rates = np.array([g.yaw_rate for g in lib])
    # a library gait's own measurement finds it (or one measured exactly the same)
    got = controller.lookup(speeds, rates)
    assert np.all(speeds[got] == speeds) and np.all(rates[got] == rates)
    # random commands: the brute-force nearest in the scaled metric
    rng = np.random.default_rng(0)
    v = rng.uniform(0, 0.15, 200)
    w = rng.uniform(-0.22, 0.22, 200)
    got = controller.lookup(v, w)
    for k in range(200):
        d = ((v[k] - speeds) / speeds.max()) ** 2 + ((w[k] - rates) / np.abs(rates).max()) ** 2
        assert d[got[k]] == d.min()
    # a tiny two-gait library: the nearer one, with the speeds scaled by the fastest
    small = [LibraryGait(lib[0].gait, 0.1, 0.0), LibraryGait(lib[1].gait, 0.02, 0.1)]
    env = CommandEnv()
    ctl = CommandController(env.params, env.dt, env.observation_names, library=small)
    assert list(ctl.lookup([0.09, 0.03, 0.06, 0.06], [0.01, 0.09, 0.0, 0.06])) == [0, 1, 0, 1]


def test_the_controller_follows_commands():
    """On a schedule of a straight, a turning and a zero command the controller tracks
    the speeds within a few mm/s and deg/s once the window has caught up, and holds still."""
    env = gym.make(ID)
    schedule = [(0.0, 0.1, 0.0), (10.0, 0.06, 0.12), (20.0, 0.0, 0.0)]
    obs, _ = env.reset(seed=0, options={"schedule": schedule})
    ctl = CommandController(env.unwrapped.params, 0.1, env.unwrapped.observation_names)
    state, start, infos = None, np.array([True]), []
    for _ in range(300):
        action, state = ctl.predict(obs, state, start)
        start = np.array([False])
        obs, _, _, _, info = env.step(action)
        infos.append(info)
    for lo, hi, (v, w) in ((50, 100, (0.1, 0.0)), (150, 200, (0.06, 0.12)),
                           (260, 300, (0.0, 0.0))):
        mv = np.array([i["mean_forward_speed"] for i in infos[lo:hi]])
        mw = np.array([i["mean_yaw_rate"] for i in infos[lo:hi]])
        assert np.sqrt(np.mean((mv - v) ** 2)) < 0.012, (lo, mv.mean())
        assert np.sqrt(np.mean((mw - w) ** 2)) < math.radians(2.0), (lo, mw.mean())
    assert all(i["dissipation"] == 0.0 for i in infos[230:])  # relaxed and at rest


def test_controller_rejects_other_observations():
    env = gym.make("earthworm_gym/Straight-v0")
    with pytest.raises(ValueError, match="command_forward_speed"):
        CommandController(env.unwrapped.params, 0.1, env.unwrapped.observation_names)
    assert len(command_library()) == len(CommandController(
        env.unwrapped.params, 0.1, CommandEnv().observation_names).library)
