"""get_state / set_state: a robot's whole state, taken and restored bit for bit."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

from earthworm_gym.envs import ENV_IDS, RobotBatch, RobotState

# ids with the options that add state of their own (a floor generator, faults, a
# schedule, a frame history, the physics step and the robot drawn per episode)
CASES = [(env_id, {}) for env_id in ENV_IDS] + [
    ("earthworm_gym/Straight-v0", {"observation_history": 3, "gait_clock_period": 0.8,
                                   "randomize_physics_dt": (0.5, 1.0),
                                   "randomize_mass": (0.9, 1.1), "include_pose": True}),
    ("earthworm_gym/StraightTerrain-v0", {"observe_floor": True}),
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
    for state in (state, pickle.loads(pickle.dumps(state))):  # twice; and saved to a file
        np.testing.assert_array_equal(other.set_state(state), obs)
        restored = other.get_state()  # every field, at once
        for name, value in (*state.arrays.items(), *state.task_state.items()):
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(restored.arrays.get(
                    name, restored.task_state.get(name)), value, err_msg=name)
        assert restored.steps == state.steps and restored.fault == state.fault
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
    robots = env.robots
    out = {name: copy.deepcopy(v) for name, v in vars(robots).items()
           if isinstance(v, np.ndarray | list)}
    out.update({f"task.{name}": copy.deepcopy(v) for name, v in vars(robots.task).items()
                if isinstance(v, np.ndarray | list)})
    return out


def _assert_unchanged(before: dict, after: dict) -> None:
    assert before.keys() == after.keys()
    for name, value in before.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, after[name], err_msg=name)


@pytest.mark.parametrize(("source", "target", "message"), [
    (("earthworm_gym/Straight-v0", {}), ("earthworm_gym/Turn-v1", {}), "state.task"),
    (("earthworm_gym/StraightTerrain-v0", {}), ("earthworm_gym/Straight-v0", {}),
     "'plate_friction'"),
    (("earthworm_gym/Straight-v0", {"observation_history": 2}),
     ("earthworm_gym/Straight-v0", {"observation_history": 3}), "'_frames'"),
    (("earthworm_gym/Straight-v0", {"observation_history": 2}),
     ("earthworm_gym/Straight-v0", {}), "'_frames'"),
    (("earthworm_gym/Straight-v0", {"params": {"n_segments": 5}}),
     ("earthworm_gym/Straight-v0", {}), "'plan'"),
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
