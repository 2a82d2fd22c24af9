"""get_state / set_state: a robot's whole state, taken and restored bit for bit."""

from __future__ import annotations

import copy
import dataclasses
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

from earthworm_gym.envs import ENV_IDS, RobotBatch, RobotState
from earthworm_gym.terrain import FrictionField

# ids with the options that add state of their own (a floor generator, faults, a
# schedule, a frame history, the physics step and the robot drawn per episode)
CASES = [(env_id, {}) for env_id in ENV_IDS] + [
    ("earthworm_gym/Straight-v0", {"observation_history": 3, "gait_clock_period": 0.8,
                                   "randomize_physics_dt": (0.5, 1.0),
                                   "randomize_mass": (0.9, 1.1), "include_pose": True}),
    ("earthworm_gym/StraightTerrain-v0", {"observe_floor": True}),
    ("earthworm_gym/Command-v0", {"mean_command_interval": 0.5, "error_integral_time": 5.0}),
]


def _actions(env: gym.Env, steps: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, (steps, *env.action_space.shape)).astype(np.float32)


def _rollout(env: gym.Env, actions: np.ndarray) -> list:
    """Every step's (obs, reward, terminated, info), the state's arrays after the last one
    (the friction warm start too, which rarely shows in 25 steps), then a reset's (its
    draws come from the robot's generator, which the state carries)."""
    out = []
    for a in actions:
        obs, reward, terminated, _, info = env.step(a)
        out.append((obs.copy(), reward, terminated, info))
    state = env.get_state()
    out.append((np.zeros(0), 0.0, False, {**state.arrays, **{
        f"task.{k}": v for k, v in state.task_state.items() if isinstance(v, np.ndarray)}}))
    obs, info = env.reset()
    out.append((obs, 0.0, False, info))
    return out


def _assert_same(ref: list, got: list) -> None:
    assert len(ref) == len(got)
    for (o1, r1, t1, i1), (o2, r2, t2, i2) in zip(ref, got, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert (r1, t1) == (r2, t2)
        assert i1.keys() == i2.keys()
        for key in i1:
            np.testing.assert_array_equal(i1[key], i2[key], err_msg=key)


@pytest.mark.parametrize(("env_id", "kwargs"), CASES)
def test_a_restored_state_continues_bit_for_bit(env_id, kwargs):
    env = gym.make(env_id, **kwargs).unwrapped
    env.reset(seed=3)
    for a in _actions(env, 6, 0):
        obs, *_ = env.step(a)
    state = env.get_state()
    actions = _actions(env, 25, 1)
    ref = _rollout(env, actions)
    # another environment, on another episode, twice from the same state object
    other = gym.make(env_id, **kwargs).unwrapped
    other.reset(seed=99)
    for a in _actions(other, 3, 2):
        other.step(a)
    for restore in (state, pickle.loads(pickle.dumps(state))):  # twice; and saved to a file
        np.testing.assert_array_equal(other.set_state(restore), obs)
        restored = other.get_state()  # every field, at once
        for name, value in (*restore.arrays.items(), *restore.task_state.items()):
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(restored.arrays.get(
                    name, restored.task_state.get(name)), value, err_msg=name)
        assert restored.steps == restore.steps and restored.fault == restore.fault
        _assert_same(ref, _rollout(other, actions))
    # and into the environment the state was taken from, after its episode moved on
    np.testing.assert_array_equal(env.set_state(state), obs)
    _assert_same(ref, _rollout(env, actions))


@pytest.mark.parametrize("env_id", ["earthworm_gym/Straight-v0", "earthworm_gym/Command-v0"])
def test_a_vector_robot_takes_a_single_environments_state_and_gives_its_own(env_id):
    single = gym.make(env_id).unwrapped
    single.reset(seed=5)
    for a in _actions(single, 4, 0):
        single.step(a)
    state = single.get_state()
    actions = _actions(single, 20, 1)
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point").unwrapped
    untouched = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point").unwrapped
    vec.reset(seed=10)
    untouched.reset(seed=10)
    obs = vec.set_state(1, state)
    np.testing.assert_array_equal(obs, single.robots._assemble(np.zeros(1, np.int64))[0][0])
    others = _actions(single, 20, 2)
    taken = None
    for k, a in enumerate(actions):
        batch = np.stack([others[k], a, others[k]])
        o, r, t, _, info = vec.step(batch)
        ou, ru, *_ = untouched.step(batch)
        os_, rs, ts, _, infos = single.step(a)
        np.testing.assert_array_equal(o[1], os_)
        assert (r[1], t[1]) == (rs, ts)
        for key, value in infos.items():
            assert info[key][1] == value, key
        np.testing.assert_array_equal(o[[0, 2]], ou[[0, 2]])  # the others unchanged
        np.testing.assert_array_equal(r[[0, 2]], ru[[0, 2]])
        if k == 9:
            taken = vec.get_state(1), single.get_state()
    # a vector robot's state in a single environment
    fresh = gym.make(env_id).unwrapped
    fresh.reset(seed=0)
    fresh.set_state(taken[0])
    single.set_state(taken[1])
    _assert_same(_rollout(single, actions[:8]), _rollout(fresh, actions[:8]))


def _robot_arrays(env: gym.Env) -> dict:
    """Every attribute of the robots and their task that a restore could write (arrays;
    lists and counters by their pickles), and the environment's generator's state."""
    robots = env.robots
    out: dict = {}
    for prefix, obj in (("", robots), ("task.", robots.task)):
        for name, v in vars(obj).items():
            if isinstance(v, np.ndarray):
                out[prefix + name] = v.copy()
            elif isinstance(v, list | int | bool):
                out[prefix + name] = pickle.dumps(v)
    out["np_random"] = pickle.dumps(env.np_random.bit_generator.state)
    return out


def _assert_unchanged(before: dict, after: dict) -> None:
    assert before.keys() == after.keys()
    for name, value in before.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, after[name], err_msg=name)
        else:
            assert value == after[name], name


_FIELD_A = FrictionField.uniform(0.5)
_FIELD_B = FrictionField.uniform(0.8)


@pytest.mark.parametrize(("source", "target", "message"), [
    (("earthworm_gym/Straight-v0", {}), ("earthworm_gym/Turn-v1", {}), "state.task"),
    (("earthworm_gym/StraightTerrain-v0", {}), ("earthworm_gym/Straight-v0", {}),
     r"built_with\['floor'\]"),
    (("earthworm_gym/StraightTerrain-v0", {}),
     ("earthworm_gym/Straight-v0", {"terrain": _FIELD_A}), r"built_with\['floor'\]"),
    (("earthworm_gym/Straight-v0", {"terrain": _FIELD_A}),
     ("earthworm_gym/Straight-v0", {"terrain": _FIELD_B}), r"built_with\['floor'\]"),
    (("earthworm_gym/Straight-v0", {"params": {"length_contracted": 0.03}}),
     ("earthworm_gym/Straight-v0", {}), r"built_with\['params'\]"),
    (("earthworm_gym/Straight-v0", {"dt": 0.05}), ("earthworm_gym/Straight-v0", {}),
     r"built_with\['dt'\]"),
    (("earthworm_gym/Straight-v0", {"model": "kinematic"}), ("earthworm_gym/Straight-v0", {}),
     r"built_with\['model'\]"),
    (("earthworm_gym/Straight-v0", {"observation_history": 2}),
     ("earthworm_gym/Straight-v0", {"observation_history": 3}), "'_frames'"),
    (("earthworm_gym/Straight-v0", {"observation_history": 2}),
     ("earthworm_gym/Straight-v0", {}), "'_frames'"),
    (("earthworm_gym/Straight-v0", {"params": {"n_segments": 5}}),
     ("earthworm_gym/Straight-v0", {}), r"built_with\['params'\]"),
    (("earthworm_gym/Waypoint-v0", {"n_waypoints": 2}), ("earthworm_gym/Waypoint-v0", {}),
     "'waypoints'"),
    (("earthworm_gym/StraightFault-v0", {}), ("earthworm_gym/Straight-v0", {}), "'_stuck'"),
])
def test_a_state_another_environment_cannot_hold_raises_naming_the_field_and_changes_nothing(
        source, target, message):
    src = gym.make(source[0], **source[1]).unwrapped
    src.reset(seed=1)
    state = src.get_state()
    dst = gym.make(target[0], **target[1]).unwrapped
    dst.reset(seed=2)
    dst.step(dst.action_space.sample())
    before = _robot_arrays(dst)
    with pytest.raises(ValueError, match=message):
        dst.set_state(state)
    _assert_unchanged(before, _robot_arrays(dst))


def test_state_arguments_are_checked():
    env = gym.make("earthworm_gym/Straight-v0").unwrapped
    with pytest.raises(ResetNeeded):
        env.get_state()
    env.reset(seed=0)
    with pytest.raises(TypeError, match="RobotState"):
        env.set_state({"body": np.zeros(6)})
    vec = gym.make_vec("earthworm_gym/Straight-v0", num_envs=2,
                       vectorization_mode="vector_entry_point").unwrapped
    vec.reset(seed=0)
    for bad in (2, -1, 1.5):
        with pytest.raises(ValueError, match="robot index"):
            vec.get_state(bad)
        with pytest.raises(ValueError, match="robot index"):
            vec.set_state(bad, env.get_state())
    # a state's arrays with another shape or dtype are refused by name
    state = env.get_state()
    for name, value in (("body", np.zeros(5)), ("n_sub", np.array(2.0))):
        broken = RobotState(**{**vars(state), "arrays": {**state.arrays, name: value}})
        with pytest.raises(ValueError, match=f"'{name}'"):
            env.set_state(broken)


def test_a_restored_robot_whose_episode_ended_is_reset_by_the_next_step():
    kwargs = {"num_envs": 2, "vectorization_mode": "vector_entry_point", "max_episode_steps": 5}
    vec = gym.make_vec("earthworm_gym/Straight-v0", **kwargs).unwrapped
    vec.reset(seed=0)
    actions = np.ones((2, 12), dtype=np.float32)
    for _ in range(5):
        *_, truncated, _ = vec.step(actions)
    assert truncated.all()
    ended = vec.get_state(0)
    other = gym.make_vec("earthworm_gym/Straight-v0", **kwargs).unwrapped
    other.reset(seed=7)
    other.set_state(0, ended)
    obs, reward, terminated, truncated, info = other.step(actions)
    assert reward[0] == 0.0 and not terminated[0] and not truncated[0]  # NEXT_STEP's reset
    np.testing.assert_array_equal(other.robots.steps, [0, 1])
    # the reset drew from the state's generator: as robot 0 of the original did
    obs_ref, *_ = vec.step(actions)
    np.testing.assert_array_equal(obs[0], obs_ref[0])


@pytest.mark.parametrize(("env_id", "kwargs"), CASES)
def test_every_per_robot_attribute_is_in_the_state_or_declared_apart(env_id, kwargs):
    """A new per-robot array must be added to the state (or declared apart): a batch of 7
    robots' attributes with first axis 7, or lists of 7, are all accounted for."""
    vec = gym.make_vec(env_id, num_envs=7, vectorization_mode="vector_entry_point",
                       **kwargs).unwrapped
    vec.reset(seed=0)
    robots, task = vec.robots, vec.robots.task

    def per_robot(obj):
        return {name for name, v in vars(obj).items()
                if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == 7
                or isinstance(v, list) and len(v) == 7}

    assert per_robot(robots) <= set(RobotBatch.STATE_ARRAYS) | set(RobotBatch.STATE_APART)
    assert per_robot(task) <= {"goal_obs", "info_values", *type(task).state_fields}


def test_command_schedules_of_other_lengths_restore_alike():
    """A scheduled robot's state (5 entries) into a robot of a batch that holds an 8-entry
    schedule and into one that draws its commands, and the 8-entry one back: each
    continues as its source, command changes included."""
    def schedule(k):
        return [(0.5 * j, 0.01 * (j % 4), 0.02 * (-1) ** j) for j in range(k)]

    vec = gym.make_vec("earthworm_gym/Command-v0", num_envs=3,
                       vectorization_mode="vector_entry_point").unwrapped
    vec.reset(seed=0, options={"schedule": schedule(5)})
    other = gym.make_vec("earthworm_gym/Command-v0", num_envs=3,
                         vectorization_mode="vector_entry_point").unwrapped
    other.reset(seed=4, options={"schedule": schedule(8)})
    long_state = other.get_state(2)
    short_state = vec.get_state(0)
    single = gym.make("earthworm_gym/Command-v0").unwrapped
    single.reset(seed=9)  # random commands
    actions = _actions(single, 40, 3)
    into_single = copy.deepcopy(single)
    into_single.set_state(short_state)
    other.set_state(1, short_state)
    vec.set_state(2, long_state)
    ref_long = copy.deepcopy(other)
    for a in actions:
        batch = np.stack([a, a, a])
        o_vec, r_vec, *_, i_vec = vec.step(batch)
        o_other, r_other, *_, i_other = other.step(batch)
        o_ref, *_ = ref_long.step(batch)
        o_single, r_single, *_, i_single = into_single.step(a)
        np.testing.assert_array_equal(o_vec[0], o_other[1])  # the 5-entry schedule, twice
        np.testing.assert_array_equal(o_vec[0], o_single)
        assert r_vec[0] == r_other[1] == r_single
        assert i_vec["command_changes"][0] == i_single["command_changes"]
        np.testing.assert_array_equal(o_vec[2], o_ref[2])  # the 8-entry one, moved
    assert i_single["command_changes"] == 4 and i_vec["command_changes"][2] == 7


def test_the_head_trail_moves_with_the_state_between_rendering_environments():
    env = gym.make("earthworm_gym/Straight-v0", render_mode="rgb_array").unwrapped
    env.reset(seed=0)
    for a in _actions(env, 12, 0):
        env.step(a)
    state = env.get_state()
    same = gym.make("earthworm_gym/Straight-v0", render_mode="rgb_array").unwrapped
    same.reset(seed=1)
    same.set_state(state)
    np.testing.assert_array_equal(same.robots.trail_of(0), env.robots.trail_of(0))
    assert len(same.robots.trail_of(0)) == 13
    plain = gym.make("earthworm_gym/Straight-v0").unwrapped  # keeps no trail
    plain.reset(seed=1)
    plain.set_state(state)
    shorter = gym.make("earthworm_gym/Straight-v0", render_mode="rgb_array",
                       trail_length=5).unwrapped
    shorter.reset(seed=1)
    shorter.set_state(plain.get_state())  # no trail in the state: restarts at the head
    np.testing.assert_array_equal(shorter.robots.trail_of(0), env.robots.head[:1, 0:2])


def test_a_state_taken_after_a_termination_and_its_reset_is_a_fresh_episode():
    """Waypoint-v0 with its one waypoint at the start terminates on the first step; the
    next step (NEXT_STEP) resets the robot. Its state then is a fresh episode: restored
    into another vector environment, the robot steps on (it is not reset again)."""
    kwargs = {"num_envs": 2, "vectorization_mode": "vector_entry_point", "n_waypoints": 1}
    vec = gym.make_vec("earthworm_gym/Waypoint-v0", **kwargs).unwrapped
    vec.reset(seed=0, options={"waypoints": np.zeros((1, 2))})
    actions = np.ones((2, 12), dtype=np.float32)
    _, _, terminated, *_ = vec.step(actions)
    assert terminated.all()
    vec.step(actions)  # the autoreset
    fresh = vec.get_state(0)
    assert fresh.steps == 0 and not fresh.arrays["_terminated"]
    other = gym.make_vec("earthworm_gym/Waypoint-v0", **kwargs).unwrapped
    other.reset(seed=5)
    other.set_state(0, fresh)
    moving = np.random.default_rng(0).uniform(-1, 1, (2, 12)).astype(np.float32)
    obs, reward, *_ = other.step(moving)
    obs_ref, reward_ref, *_ = vec.step(moving)
    np.testing.assert_array_equal(obs[0], obs_ref[0])
    assert reward[0] == reward_ref[0] != 0.0
    np.testing.assert_array_equal(other.robots.steps, [1, 1])


@pytest.mark.parametrize("mode", ["same_step", "disabled"])
def test_an_ended_state_in_the_other_autoreset_modes(mode):
    kwargs = {"num_envs": 2, "vectorization_mode": "vector_entry_point", "max_episode_steps": 3}
    vec = gym.make_vec("earthworm_gym/Straight-v0", **kwargs).unwrapped
    vec.reset(seed=0)
    actions = np.ones((2, 12), dtype=np.float32)
    for _ in range(3):
        vec.step(actions)
    ended = vec.get_state(1)
    target = gym.make_vec("earthworm_gym/Straight-v0", autoreset_mode=mode, **kwargs).unwrapped
    target.reset(seed=3)
    if mode == "same_step":
        before = _robot_arrays(target)
        with pytest.raises(ValueError, match="SAME_STEP"):
            target.set_state(1, ended)
        _assert_unchanged(before, _robot_arrays(target))
    else:
        target.set_state(1, ended)
        with pytest.raises(ResetNeeded):
            target.step(actions)
        target.reset(options={"reset_mask": np.array([False, True])})
        target.step(actions)
        np.testing.assert_array_equal(target.robots.steps, [1, 1])


def test_malformed_states_are_refused_before_anything_is_written():
    env = gym.make("earthworm_gym/StraightTerrain-v0").unwrapped
    env.reset(seed=0)
    env.step(env.action_space.sample())
    state = env.get_state()
    draw = state.floor
    bad = [({"steps": -5}, "state.steps"), ({"rng": None}, "state.rng"),
           ({"fault": "stuck"}, "state.fault"),
           ({"floor": dataclasses.replace(draw, geom=draw.geom[:3])}, "state.floor"),
           ({"floor": None}, "state.floor"),
           ({"task_state": {**state.task_state, "origin": np.zeros(3)}}, "'origin'"),
           ({"arrays": {**state.arrays, "body": np.where(np.arange(state.arrays["body"].size)
                                                          == 2, np.nan, state.arrays["body"])}},
            r"robot state field 'body': NaN or infinite values at \[\[2\]\]")]
    target = gym.make("earthworm_gym/StraightTerrain-v0").unwrapped
    target.reset(seed=1)
    before = _robot_arrays(target)
    for change, message in bad:
        with pytest.raises(ValueError, match=message):
            target.set_state(RobotState(**{**vars(state), **change}))
        _assert_unchanged(before, _robot_arrays(target))
