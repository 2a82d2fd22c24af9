"""Tests of the hand-designed gait policies and controllers (earthworm_gym/policies.py)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import earthworm_gym  # noqa: F401  (registers the ids)
from earthworm_gym import RobotParams, gaits
from earthworm_gym.policies import (
    GaitPolicy,
    TurnController,
    WaypointController,
    preset_policy,
    targets_to_action,
)

PARAMS = RobotParams.default()
DT = 0.1


def expected_actions(targets: np.ndarray, params: RobotParams = PARAMS) -> np.ndarray:
    """``2 (target - l_min) / stroke - 1`` of (T, n, 2) targets -> (T, 2n) float32."""
    u = 2.0 * (targets - params.length_contracted) / params.stroke - 1.0
    return u.reshape(len(targets), -1).astype(np.float32)


def run_episode(env, policy, *, seed, options=None, stop=None):
    """Drive ``env`` with ``policy`` for one episode (or until ``stop(info)``).

    Returns (steps, terminated, truncated, last info, states).
    """
    obs, info = env.reset(seed=seed, options=options)
    state, start = None, np.array([True])
    steps, terminated, truncated = 0, False, False
    states = []
    while not (terminated or truncated):
        action, state = policy.predict(obs, state, start)
        states.append(np.array(state))
        start = np.array([False])
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        if stop is not None and stop(info):
            break
    return steps, terminated, truncated, info, states


# ----------------------------------------------------------------------------- GaitPolicy
def test_rectilinear_gait_policy_moves_forward_on_straight():
    env = gym.make("earthworm_gym/Straight-v0")
    policy = preset_policy("rectilinear", env.unwrapped.params, env.unwrapped.dt)
    obs, info = env.reset(seed=0)
    state = None
    for k in range(100):
        action, state = policy.predict(obs, state, np.array([k == 0]))
        assert action.shape == env.action_space.shape and action.dtype == np.float32
        assert env.action_space.contains(action)
        obs, _, terminated, truncated, info = env.step(action)
        assert not (terminated or truncated)
    # ~0.38 m in 10 s (3.8 cm/s) with the default robot; it crawls along its heading
    assert info["forward_distance"] > 0.2
    assert abs(info["lateral_offset"]) < 0.01
    env.close()


@pytest.mark.parametrize("name", sorted(gaits.PRESETS))
def test_actions_are_the_encoded_gait_targets(name):
    gait = gaits.preset(name, PARAMS)
    policy = GaitPolicy(gait, PARAMS, DT)
    period_steps = round(gait.period_for(PARAMS) / DT)
    assert policy.period_steps == period_steps
    clock = np.arange(3 * period_steps)
    targets = np.stack([gait.target_at(k * DT, PARAMS) for k in clock])
    np.testing.assert_array_equal(policy.actions_at(clock), expected_actions(targets))
    np.testing.assert_array_equal(targets_to_action(targets, PARAMS), expected_actions(targets))
    # predict's k-th action of an episode is the target at t = k dt
    state, actions = None, []
    for k in clock:
        action, state = policy.predict(np.zeros(10), state, np.array([k == 0]))
        actions.append(action)
    np.testing.assert_array_equal(np.stack(actions), expected_actions(targets))


def test_actions_when_the_period_is_not_a_whole_number_of_steps():
    dt = 0.07  # period 3 s: 42.86 steps, no table
    gait = gaits.preset("circular_left", PARAMS)
    policy = GaitPolicy(gait, PARAMS, dt)
    assert policy.period_steps == math.ceil(gait.period_for(PARAMS) / dt)
    clock = np.arange(100)
    targets = np.stack([gait.target_at(k * dt, PARAMS) for k in clock])
    np.testing.assert_array_equal(policy.actions_at(clock), expected_actions(targets))


def test_episode_start_resets_the_gait_clock():
    policy = preset_policy("rectilinear", PARAMS, DT)
    obs = np.zeros(10)
    first, state = policy.predict(obs)
    np.testing.assert_array_equal(state, [1])
    state = state + 4  # one gait step (0.5 s = 5 control steps) on
    second, state = policy.predict(obs, state, np.array([False]))
    third, state = policy.predict(obs, state, np.array([False]))
    np.testing.assert_array_equal(state, [7])
    assert not np.array_equal(first, second) and not np.array_equal(first, third)
    again, state = policy.predict(obs, state, np.array([True]))
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(state, [1])
    # twice with the state from the start, then episode_start: the first action again
    a0, s = policy.predict(obs, None, np.array([True]))
    _, s = policy.predict(obs, s, np.array([False]))
    _, s = policy.predict(obs, s, np.array([False]))
    a3, s = policy.predict(obs, s, np.array([True]))
    np.testing.assert_array_equal(a3, a0)
    np.testing.assert_array_equal(s, [1])


def test_batch_predict_equals_single_predicts():
    policy = preset_policy("circular_left", PARAMS, DT)
    n = 7
    obs = np.random.default_rng(0).normal(size=(n, 35))
    clocks = np.array([0, 1, 5, 6, 29, 30, 1234])
    start = np.array([False, True, False, False, True, False, False])
    batch, batch_state = policy.predict(obs, clocks, start)
    assert batch.shape == (n, 2 * PARAMS.n_segments) and batch_state.shape == (n,)
    for i in range(n):
        single, single_state = policy.predict(obs[i], clocks[i:i + 1], start[i:i + 1])
        np.testing.assert_array_equal(batch[i], single)
        np.testing.assert_array_equal(batch_state[i:i + 1], single_state)


def test_controller_batch_predict_equals_single_predicts():
    env = gym.make("earthworm_gym/Waypoint-v0")
    names = env.unwrapped.observation_names
    controller = WaypointController(gaits.preset("rectilinear", PARAMS),
                                    gaits.preset("circular_left", PARAMS), PARAMS, DT, names)
    rng = np.random.default_rng(1)
    n = 6
    obs = np.stack([env.reset(seed=s)[0] for s in range(n)])
    obs[:, names.index("waypoint_left")] = rng.uniform(-0.5, 0.5, n)
    state = np.array([[0, 3, 30, 31, 7, 60], [-2, 0, 1, 2, 1, 0]])
    batch, batch_state = controller.predict(obs, state)
    for i in range(n):
        single, single_state = controller.predict(obs[i], state[:, i:i + 1])
        np.testing.assert_array_equal(batch[i], single)
        np.testing.assert_array_equal(batch_state[:, i:i + 1], single_state)
    env.close()


# ----------------------------------------------------------------------------- controllers
def test_turn_controller_reaches_the_target_heading():
    env = gym.make("earthworm_gym/Turn-v0")
    u = env.unwrapped
    controller = TurnController(gaits.preset("circular_left", u.params), u.params, u.dt,
                                u.observation_names)
    _, info = env.reset(seed=0)
    for delta in (0.8, -0.8):  # left (circular_left) and right (its mirror)
        target = info["head_heading"] + delta
        steps, terminated, truncated, last, _ = run_episode(
            env, controller, seed=0, options={"target_heading": target})
        assert terminated and not truncated
        assert last["is_success"]
        assert last["target_heading"] == target
        assert abs(last["heading_error"]) < math.radians(5.0)
        assert steps < 600
    env.close()


def test_turn_controller_does_not_chatter_near_the_target():
    # 45 degrees: near the target relaxing shifts the heading by about 1 degree; without the
    # hysteresis the controller would relax and restart the gait every step, never holding it
    env = gym.make("earthworm_gym/Turn-v0")
    u = env.unwrapped
    controller = TurnController(gaits.preset("circular_left", u.params), u.params, u.dt,
                                u.observation_names)
    _, info = env.reset(seed=0)
    _, terminated, _, last, states = run_episode(
        env, controller, seed=0,
        options={"target_heading": info["head_heading"] + math.radians(45.0)})
    choices = np.array([s[1, 0] for s in states])
    assert terminated and last["is_success"]
    assert np.count_nonzero(np.diff(choices)) <= 2
    env.close()


def test_waypoint_controller_reaches_the_first_waypoint():
    env = gym.make("earthworm_gym/Waypoint-v0")
    u = env.unwrapped
    controller = WaypointController(gaits.preset("rectilinear", u.params),
                                    gaits.preset("circular_left", u.params), u.params, u.dt,
                                    u.observation_names)
    steps, _, truncated, info, states = run_episode(
        env, controller, seed=0, stop=lambda info: info["waypoints_reached"] >= 1)
    assert info["waypoints_reached"] >= 1 and not truncated
    assert steps < 1000
    # a gait only gives way at the end of its period (30 steps for the presets)
    clocks = np.array([s[0, 0] for s in states])  # clock after the step: 1 at a gait's start
    restarts = np.flatnonzero(clocks == 1)[1:]
    assert np.all((clocks[restarts - 1] % 30) == 0)
    env.close()


def test_turn_controller_relaxes_inside_the_tolerance():
    env = gym.make("earthworm_gym/Turn-v0")
    u = env.unwrapped
    controller = TurnController(gaits.preset("circular_left", u.params), u.params, u.dt,
                                u.observation_names, tolerance_deg=3.0)
    assert controller.resume == pytest.approx(math.radians(6.0))
    obs, info = env.reset(seed=0, options={"target_heading": 0.0})
    names = u.observation_names
    obs = np.tile(obs, (3, 1))
    for i, err in enumerate(np.radians([1.0, 4.0, 10.0])):  # the robot is relaxed: no bends
        obs[i, names.index("target_heading_error_sin")] = math.sin(err)
        obs[i, names.index("target_heading_error_cos")] = math.cos(err)
    relaxed = np.full(3, TurnController.RELAXED)
    np.testing.assert_array_equal(controller.choose(obs, relaxed), [-1, -1, 0])
    np.testing.assert_array_equal(controller.choose(obs, np.zeros(3, np.int64)), [-1, 0, 0])
    actions, _ = controller.predict(obs)
    np.testing.assert_array_equal(actions[0], np.ones(2 * u.params.n_segments))  # relaxed
    env.close()


# ----------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize("dt", [0.0, -0.1, math.nan, math.inf])
def test_bad_dt_raises(dt):
    with pytest.raises(ValueError, match="dt"):
        GaitPolicy(gaits.preset("rectilinear", PARAMS), PARAMS, dt)


def test_mismatched_segments_raise():
    gait = gaits.preset("rectilinear", n_segments=5)
    with pytest.raises(ValueError, match="segments"):
        GaitPolicy(gait, PARAMS, DT)
    names = gym.make("earthworm_gym/Turn-v0").unwrapped.observation_names
    with pytest.raises(ValueError, match="segments"):
        TurnController(gait, PARAMS, DT, names)


@pytest.mark.parametrize("state", [np.zeros(2, np.int64), np.zeros((1, 3), np.int64),
                                   np.zeros(5, np.int64)])
def test_gait_policy_wrong_state_shape_raises(state):
    policy = preset_policy("rectilinear", PARAMS, DT)
    with pytest.raises(ValueError, match="state"):
        policy.predict(np.zeros((3, 10)), state)


@pytest.mark.parametrize("shape", [(2, 2), (3, 3), (3, 2), (6,), (2,)])
def test_controller_wrong_state_shape_raises(shape):
    names = gym.make("earthworm_gym/Turn-v0").unwrapped.observation_names
    controller = TurnController(gaits.preset("circular_left", PARAMS), PARAMS, DT, names)
    with pytest.raises(ValueError, match="state"):
        controller.predict(np.zeros((3, len(names))), np.zeros(shape, np.int64))


def test_bad_observation_and_tolerances_raise():
    policy = preset_policy("rectilinear", PARAMS, DT)
    with pytest.raises(ValueError, match="observation"):
        policy.predict(np.zeros((2, 3, 4)))
    names = gym.make("earthworm_gym/Turn-v0").unwrapped.observation_names
    left = gaits.preset("circular_left", PARAMS)
    for kwargs in ({"tolerance_deg": 0.0}, {"tolerance_deg": math.nan},
                   {"tolerance_deg": 3.0, "resume_deg": 2.0}):
        with pytest.raises(ValueError):
            TurnController(left, PARAMS, DT, names, **kwargs)
    with pytest.raises(ValueError, match="target_heading_error"):
        TurnController(left, PARAMS, DT, ["bend_1"])
