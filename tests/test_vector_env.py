"""Tests of the native vector environments (earthworm_gym/envs/vector.py)."""

from __future__ import annotations

import functools
import os
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from helpers import reset_alongside, step_alongside

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import earthworm_gym  # noqa: E402, F401  (registers the ids)
from earthworm_gym.envs import (  # noqa: E402
    ENV_IDS,
    CommandEnv,
    CommandVectorEnv,
    EarthwormVectorEnv,
    StraightEnv,
    StraightVectorEnv,
    TurnEnv,
    TurnV1Env,
    TurnV1VectorEnv,
    TurnVectorEnv,
    WaypointEnv,
    WaypointVectorEnv,
)
from earthworm_gym.envs.registration import STRAIGHT_FAULTS, STRAIGHT_TERRAIN  # noqa: E402

SINGLE = {"earthworm_gym/Straight-v0": StraightEnv, "earthworm_gym/Turn-v0": TurnEnv,
          "earthworm_gym/Turn-v1": TurnV1Env, "earthworm_gym/Waypoint-v0": WaypointEnv,
          # StraightTerrain-v0: the class with the id's registered terrain
          "earthworm_gym/StraightTerrain-v0": functools.partial(StraightEnv,
                                                                terrain=STRAIGHT_TERRAIN),
          "earthworm_gym/StraightFault-v0": functools.partial(StraightEnv,
                                                              actuator_faults=STRAIGHT_FAULTS),
          "earthworm_gym/Command-v0": CommandEnv}
VECTOR = {"earthworm_gym/Straight-v0": StraightVectorEnv, "earthworm_gym/Turn-v0": TurnVectorEnv,
          "earthworm_gym/Turn-v1": TurnV1VectorEnv, "earthworm_gym/Waypoint-v0": WaypointVectorEnv,
          "earthworm_gym/StraightTerrain-v0": StraightVectorEnv,
          "earthworm_gym/StraightFault-v0": StraightVectorEnv,
          "earthworm_gym/Command-v0": CommandVectorEnv}
# task settings under which episodes also *terminate* within a few steps (Turn: a target a
# fraction of a degree away; Waypoint: waypoints a few cm apart), besides truncating (Turn-v1:
# random actions hardly turn the body, so a tighter tolerance lets some episodes truncate)
QUICK_END = {
    "earthworm_gym/Straight-v0": {},
    "earthworm_gym/StraightTerrain-v0": {},
    "earthworm_gym/StraightFault-v0": {},
    "earthworm_gym/Turn-v0": dict(turn_range_deg=(0.5, 1.0), success_hold_time=0.2),
    "earthworm_gym/Turn-v1": dict(turn_range_deg=(0.5, 1.0), success_tolerance_deg=0.5,
                                  success_hold_time=0.2),
    "earthworm_gym/Waypoint-v0": dict(waypoint_distance_range=(0.005, 0.02), reach_radius=0.05),
    # Command never terminates; commands change every 0.3 s on average (draws within steps)
    "earthworm_gym/Command-v0": dict(mean_command_interval=0.3),
}
#: ids whose episodes never terminate (only truncate)
NEVER_TERMINATE = ("earthworm_gym/Straight-v0", "earthworm_gym/StraightTerrain-v0",
                   "earthworm_gym/StraightFault-v0", "earthworm_gym/Command-v0")
N_ACT = 12


def make_vec(env_id, num_envs, **kwargs):
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        **kwargs)


def assert_infos_equal(a, b, path=""):
    assert set(a) == set(b), (path, sorted(set(a) ^ set(b)))
    for key in a:
        if isinstance(a[key], dict):
            assert_infos_equal(a[key], b[key], f"{path}{key}/")
        elif a[key].dtype == object:  # final_obs
            for x, y in zip(a[key], b[key], strict=True):
                assert (x is None and y is None) or np.array_equal(x, y), (path, key)
        else:
            assert a[key].dtype == b[key].dtype, (path, key, a[key].dtype, b[key].dtype)
            assert np.array_equal(a[key], b[key]), (path, key, a[key], b[key])


# --------------------------------------------------------------------------- construction
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_vec_builds_native_vector_env(env_id):
    vec = make_vec(env_id, 3, dt=0.05, ctrl_cost_weight=0.5)
    env = vec.unwrapped
    assert type(env) is VECTOR[env_id] and isinstance(env, EarthwormVectorEnv)
    assert env.num_envs == 3
    assert env.max_episode_steps == gym.spec(env_id).max_episode_steps  # from the spec
    assert env.dt == 0.05 and env.robots.ctrl_cost_weight == 0.5  # kwargs passed through
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP  # Gymnasium's default
    assert env.metadata["render_fps"] == 20
    for mode in (AutoresetMode.SAME_STEP, "same_step", "DISABLED"):
        chosen = make_vec(env_id, 2, autoreset_mode=mode).metadata["autoreset_mode"]
        assert chosen == (mode if isinstance(mode, AutoresetMode) else AutoresetMode[mode.upper()])
    assert type(env).metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP  # class untouched
    with pytest.raises(ValueError, match="autoreset_mode"):
        make_vec(env_id, 2, autoreset_mode="sometimes")
    single = SINGLE[env_id]()
    assert env.single_observation_space == single.observation_space
    assert env.single_action_space == single.action_space
    assert env.observation_space.shape == (3, *single.observation_space.shape)
    assert env.action_space.shape == (3, N_ACT)
    assert make_vec(env_id, 2, max_episode_steps=17).unwrapped.max_episode_steps == 17
    assert VECTOR[env_id](2).max_episode_steps == gym.spec(env_id).max_episode_steps
    assert VECTOR[env_id](2, max_episode_steps=None).max_episode_steps is None
    with pytest.raises(ValueError):
        VECTOR[env_id](2, render_mode="human")
    with pytest.raises(ValueError):
        VECTOR[env_id](0)


# --------------------------------------------------------------------------- equivalence
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_equals_single_envs_through_autoresets(env_id):
    """N = 4 robots equal 4 single envs seeded s..s+3, step for step, across autoresets
    (each robot with its own physics step, drawn per episode, and an observation history
    that an autoreset must clear)."""
    n, limit, seed = 4, 20, 100
    kw = dict(QUICK_END[env_id], randomize_friction=(0.8, 1.2), randomize_mass=(0.9, 1.1),
              randomize_actuator_speed=(0.7, 1.2), randomize_physics_dt=(0.5, 1.0),
              observation_history=2)
    vec = make_vec(env_id, n, max_episode_steps=limit, autoreset_mode=AutoresetMode.SAME_STEP,
                   **kw)
    singles = [SINGLE[env_id](**kw) for _ in range(n)]
    reset_alongside(vec, singles, seed)
    ends = step_alongside(vec, singles, limit, steps=45)
    assert sum(ends.values()) >= n  # at least one autoreset per robot on average
    if env_id in NEVER_TERMINATE:
        assert ends["truncated"] >= 2 * n and ends["terminated"] == 0
    else:
        assert ends["terminated"] > 0


AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED)


def reset_done(env, done, seed=None):
    """DISABLED mode: the caller resets the finished envs (Gymnasium's reset_mask)."""
    if done.any():
        return env.reset(seed=seed, options={"reset_mask": done.copy()})
    return None


@pytest.mark.parametrize("mode", AUTORESET_MODES, ids=lambda m: m.name)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_equals_sync_vector_env_exactly(env_id, mode):
    """Same obs, rewards, flags and infos (keys, masks, dtypes, final_obs/final_info) as
    gym.make_vec(..., "sync", vector_kwargs={"autoreset_mode": mode}) over TimeLimit-wrapped
    single envs, through terminations and truncations, in each autoreset mode."""
    n, limit = 3, 12
    kw = QUICK_END[env_id]
    vec = make_vec(env_id, n, max_episode_steps=limit, autoreset_mode=mode, **kw)
    sync = gym.make_vec(env_id, n, vectorization_mode="sync", max_episode_steps=limit,
                        vector_kwargs={"autoreset_mode": mode}, **kw)
    assert vec.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == mode
    ends = {"terminated": 0, "truncated": 0}
    for seed in (5, [9, None, 11]):
        r_vec, r_sync = vec.reset(seed=seed), sync.reset(seed=seed)
        if seed == 5:
            assert np.array_equal(r_vec[0], r_sync[0])
            assert_infos_equal(r_vec[1], r_sync[1])
        rng = np.random.default_rng(1)
        for _ in range(30):
            actions = rng.uniform(-1, 1, (n, N_ACT))
            a, b = vec.step(actions), sync.step(actions)
            if seed == 5:  # with a None seed robot 1 has fresh entropy in each
                for x, y in zip(a[:4], b[:4], strict=True):
                    assert np.array_equal(x, y)
                assert_infos_equal(a[4], b[4])
                ends["terminated"] += int(a[2].sum())
                ends["truncated"] += int((a[3] & ~a[2]).sum())
            if mode is AutoresetMode.DISABLED:
                done = a[2] | a[3]
                ra, rb = reset_done(vec, done), reset_done(sync, b[2] | b[3])
                if seed == 5 and ra is not None:
                    assert np.array_equal(ra[0], rb[0])
                    assert_infos_equal(ra[1], rb[1])
    # Straight and Command never terminate, Waypoint's quick episodes always do, Turn has both
    assert (ends["truncated"] > 0) == (env_id != "earthworm_gym/Waypoint-v0"), ends
    assert (ends["terminated"] > 0) == (env_id not in NEVER_TERMINATE), ends
    # partial reset with reset_mask resets only those robots, as SyncVectorEnv does
    mask = np.array([False, True, False])
    a, b = vec.reset(seed=3, options={"reset_mask": mask}), sync.reset(
        seed=3, options={"reset_mask": mask.copy()})
    assert np.array_equal(a[0][1], b[0][1])
    assert_infos_equal(a[1], b[1])


def test_next_step_ignores_the_action_of_a_robot_it_resets():
    """NEXT_STEP: the step after an episode's end resets the robot whatever its action
    (even NaN) and returns reward 0 and both flags False; DISABLED refuses to step it."""
    vec = StraightVectorEnv(2, max_episode_steps=3)
    _, first = vec.reset(seed=0)
    for _ in range(3):
        *_, truncated, _ = vec.step(np.zeros((2, N_ACT)))
    assert truncated.all()
    actions = np.zeros((2, N_ACT))
    actions[0] = np.nan  # robot 0 is reset: its action is not used
    obs, reward, terminated, truncated, infos = vec.step(actions)
    fresh, _ = StraightVectorEnv(2).reset(seed=0)
    assert np.array_equal(obs, fresh)  # both at rest, relaxed, on their goal axes
    assert infos["_head_heading"].all()  # reset infos: the generators continued
    assert (infos["head_heading"] != first["head_heading"]).all()
    assert reward.tolist() == [0.0, 0.0] and not terminated.any() and not truncated.any()
    assert "dissipation" not in infos and "reward_progress" not in infos  # step-only keys
    disabled = StraightVectorEnv(2, max_episode_steps=1, autoreset_mode="disabled")
    disabled.reset(seed=0)
    disabled.step(np.zeros((2, N_ACT)))
    with pytest.raises(gym.error.ResetNeeded, match=r"robots \[0, 1\]"):
        disabled.step(np.zeros((2, N_ACT)))
    disabled.reset(options={"reset_mask": np.array([True, True])})
    disabled.step(np.zeros((2, N_ACT)))


def _wrapped(env):
    from gymnasium.wrappers import vector as vw

    env = vw.RecordEpisodeStatistics(env)
    env = vw.ClipAction(env)
    env = vw.NormalizeObservation(env)
    env = vw.NormalizeReward(env)
    env = vw.TransformObservation(env, lambda o: np.clip(o, -5.0, 5.0))
    return vw.TransformReward(env, lambda r: 2.0 * r)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_vector_wrappers_on_the_native_env(env_id):
    """Gymnasium's vector wrappers (default arguments) stack on the native env and give
    exactly what they give on SyncVectorEnv; the episode statistics match the rewards."""
    n, limit = 3, 10
    kw = QUICK_END[env_id]
    vec = _wrapped(gym.make_vec(env_id, n, vectorization_mode="vector_entry_point",
                                max_episode_steps=limit, **kw))
    sync = _wrapped(gym.make_vec(env_id, n, vectorization_mode="sync",
                                 max_episode_steps=limit, **kw))
    raw = gym.make_vec(env_id, n, vectorization_mode="vector_entry_point",
                       max_episode_steps=limit, **kw)
    a, b = vec.reset(seed=4), sync.reset(seed=4)
    raw.reset(seed=4)
    assert np.array_equal(a[0], b[0])
    rng = np.random.default_rng(2)
    returns, episodes = np.zeros(n), 0
    for _ in range(25):
        actions = rng.uniform(-1.5, 1.5, (n, N_ACT))  # ClipAction clips to [-1, 1]
        x, y, z = vec.step(actions), sync.step(actions), raw.step(actions)
        for u, v in zip(x[:4], y[:4], strict=True):
            assert np.array_equal(u, v)
        assert np.abs(x[0]).max() <= 5.0
        returns += z[1]
        if "episode" in x[4]:
            ended = x[4]["_episode"]
            assert np.array_equal(ended, z[2] | z[3])
            assert np.allclose(x[4]["episode"]["r"][ended], returns[ended], rtol=1e-6)
            assert np.array_equal(y[4]["episode"]["r"], x[4]["episode"]["r"])
            returns[ended] = 0.0
            episodes += int(ended.sum())
    assert episodes >= n


def test_seed_semantics():
    vec = StraightVectorEnv(3)
    _, i1 = vec.reset(seed=[4, 5, 6])
    _, i2 = vec.reset(seed=4)
    assert np.array_equal(i1["head_heading"], i2["head_heading"])
    _, i3 = vec.reset()  # generators continue: new headings
    assert not np.array_equal(i2["head_heading"], i3["head_heading"])
    single = StraightEnv()
    assert single.reset(seed=6)[1]["head_heading"] == i2["head_heading"][2]
    with pytest.raises(ValueError):
        vec.reset(seed=[1, 2])
    with pytest.raises(ValueError):
        vec.reset(options={"reset_mask": np.zeros(3, dtype=bool)})
    fresh = StraightVectorEnv(2)
    with pytest.raises(gym.error.ResetNeeded):
        fresh.step(np.zeros((2, N_ACT)))


def test_task_options_on_vector_reset():
    vec = TurnVectorEnv(2, start_heading=0.5)
    _, infos = vec.reset(seed=0, options={"target_heading": 1.25})
    assert infos["target_heading"].tolist() == [1.25, 1.25]


# --------------------------------------------------------------------------- actions
@pytest.mark.parametrize("bad", [
    np.full((4, N_ACT), np.nan), np.zeros((4, N_ACT - 1)), np.zeros((3, N_ACT)), np.zeros(N_ACT),
    np.ones((4, N_ACT), dtype=bool), np.full((4, N_ACT), "0.5"),
])
def test_bad_actions_raise_and_leave_state(bad):
    actions = np.random.default_rng(2).uniform(-1, 1, (10, 4, N_ACT))
    bad = bad.copy()
    if bad.shape == (4, N_ACT):
        bad[2, 5] = np.inf
    vec, twin = WaypointVectorEnv(4), WaypointVectorEnv(4)
    vec.reset(seed=1)
    twin.reset(seed=1)
    for a in actions[:5]:
        vec.step(a)
        twin.step(a)
    with pytest.raises(ValueError):
        vec.step(bad)
    for a in actions[5:]:
        x, y = vec.step(a), twin.step(a)
        for u, v in zip(x[:4], y[:4], strict=True):
            assert np.array_equal(u, v)
        assert_infos_equal(x[4], y[4])


def test_returned_arrays_are_not_reused():
    vec = StraightVectorEnv(2)
    obs0, _ = vec.reset(seed=0)
    obs1, rew1, *_ , info1 = vec.step(np.zeros((2, N_ACT)))
    keep = (obs0.copy(), obs1.copy(), rew1.copy(), info1["com_x"].copy())
    vec.step(-np.ones((2, N_ACT)))
    assert np.array_equal(obs0, keep[0]) and np.array_equal(obs1, keep[1])
    assert np.array_equal(rew1, keep[2]) and np.array_equal(info1["com_x"], keep[3])


# --------------------------------------------------------------------------- soak
def test_soak_100k_random_steps_finite_and_in_space():
    """100 robots x 1000 steps of random actions (with domain randomisation, autoresets,
    optional observation columns): everything finite, observations inside the space."""
    n, steps = 100, 1000
    vec = WaypointVectorEnv(n, max_episode_steps=250, autoreset_mode=AutoresetMode.SAME_STEP,
                            randomize_friction=(0.5, 1.5),
                            randomize_mass=(0.7, 1.3), randomize_actuator_speed=(0.5, 1.5),
                            gait_clock_period=3.0, include_pose=True)
    space = vec.single_observation_space
    low, high = space.low, space.high
    obs, _ = vec.reset(seed=0)
    rng = np.random.default_rng(0)
    extreme = np.zeros((n, space.shape[0]), dtype=np.float32)
    for _ in range(steps):
        obs, rewards, terminated, truncated, infos = vec.step(rng.uniform(-1, 1, (n, N_ACT)))
        assert np.isfinite(obs).all() and np.isfinite(rewards).all()
        assert ((obs >= low) & (obs <= high)).all()
        # a step that ends every episode has its step-only keys in final_info alone
        step_info = infos if "dissipation" in infos else infos["final_info"]
        assert np.isfinite(step_info["dissipation"]).all() and (step_info["dissipation"] >= 0).all()
        np.maximum(extreme, np.abs(obs), out=extreme)
    assert vec.observation_space.contains(obs)
    # the actuator lengths used their whole range; the rates (over the nominal v_max) went
    # past 1 on robots drawn with faster servos, up to the declared bound 1.5
    assert extreme[:, :12].max() == 1.0
    assert 1.0 < extreme[:, 12:24].max() <= 1.5
    assert int(vec.robots.global_step) == steps


# --------------------------------------------------------------------------- render, pickle
def test_render_returns_one_frame_per_robot():
    pytest.importorskip("pygame")
    vec = TurnVectorEnv(2, render_mode="rgb_array", render_width=96, render_height=64)
    vec.reset(seed=0)
    frames = vec.render()
    assert isinstance(frames, tuple) and len(frames) == 2
    assert all(f.shape == (64, 96, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # different headings and targets
    assert StraightVectorEnv(1).render() is None
    vec.close()


def test_vector_env_pickles_and_continues():
    vec = StraightVectorEnv(3, max_episode_steps=8)
    vec.reset(seed=2)
    actions = np.random.default_rng(3).uniform(-1, 1, (20, 3, N_ACT))
    for a in actions[:5]:
        vec.step(a)
    copy = pickle.loads(pickle.dumps(vec))
    for a in actions[5:]:
        x, y = vec.step(a), copy.step(a)
        for u, v in zip(x[:4], y[:4], strict=True):
            assert np.array_equal(u, v)
        assert_infos_equal(x[4], y[4])


def test_the_environments_finish_the_robots_a_step_kernel_defers(monkeypatch):
    """A robot whose control period needs the friction solve's rare stages is left by the
    step kernel (``deferred``) for ``finish_deferred`` to run with the whole solve; the
    environments must always finish it. With a kernel that defers every robot every step,
    a single environment and a vector environment (on a terrain: the floor passed through)
    give the same bits as with the real kernels."""
    from earthworm_gym.physics import dynamics

    def run(vector: bool) -> list[np.ndarray]:
        if vector:
            env = gym.make_vec("earthworm_gym/StraightTerrain-v0", num_envs=3,
                               vectorization_mode="vector_entry_point")
        else:
            env = gym.make("earthworm_gym/Straight-v0")
        obs, _ = env.reset(seed=5)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(12):
            obs, reward, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape))
            out += [obs, np.asarray(reward)]
        env.close()
        return out

    reference = {vector: run(vector) for vector in (False, True)}
    calls = []

    def defer_all(*args):
        calls.append(1)
        deferred = args[-1]
        deferred[:] = 1  # every robot left as it was, for finish_deferred
        return len(deferred)

    monkeypatch.setitem(dynamics.STEP_KERNELS, "dynamic", (defer_all, defer_all))
    for vector in (False, True):
        for a, b in zip(run(vector), reference[vector], strict=True):
            np.testing.assert_array_equal(a, b)
    assert len(calls) == 24  # the patched kernels did run, every step
