"""Tests of the single-robot Gymnasium environments (earthworm_gym/envs)."""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import os
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # headless rendering, human mode included
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import earthworm_gym  # noqa: E402  (registers the ids)
from earthworm_gym import RobotParams  # noqa: E402
from earthworm_gym.envs import (  # noqa: E402
    ENV_IDS,
    CommandEnv,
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
from earthworm_gym.envs.base import EarthwormEnv  # noqa: E402
from earthworm_gym.envs.core import wrap_angle  # noqa: E402
from earthworm_gym.envs.options import EnvOptions  # noqa: E402
from earthworm_gym.envs.registration import STRAIGHT_FAULTS, STRAIGHT_TERRAIN  # noqa: E402
from earthworm_gym.params import P_INERTIA, P_MASS, P_V_MAX, P_XI_N, P_XI_TN, P_XI_TP  # noqa: E402

CLASSES = {"earthworm_gym/Straight-v0": StraightEnv, "earthworm_gym/Turn-v0": TurnEnv,
           "earthworm_gym/Turn-v1": TurnV1Env, "earthworm_gym/Waypoint-v0": WaypointEnv,
           # the registered defaults of StraightTerrain-v0 on the class
           "earthworm_gym/StraightTerrain-v0": functools.partial(StraightEnv,
                                                                 terrain=STRAIGHT_TERRAIN),
           "earthworm_gym/StraightFault-v0": functools.partial(StraightEnv,
                                                               actuator_faults=STRAIGHT_FAULTS),
           "earthworm_gym/Command-v0": CommandEnv}
PARAMS = RobotParams.default()
N_ACT = 2 * PARAMS.n_segments


def random_actions(n_steps: int, seed: int = 0, low: float = -1.0, high: float = 1.0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(low, high, (n_steps, N_ACT)).astype(np.float32)


def rollout(env, actions, seed):
    """[(obs, reward, terminated, truncated, info)] of reset(seed) then the actions."""
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info)]
    for a in actions:
        out.append(env.step(a))
    return out


def assert_same_rollouts(r1, r2):
    for k, (x, y) in enumerate(zip(r1, r2, strict=True)):
        assert np.array_equal(x[0], y[0]), f"obs differ at step {k}"
        assert x[1:4] == y[1:4], f"reward/flags differ at step {k}"
        assert x[4] == y[4], f"info differs at step {k}"


def gait_actions(name: str, n_steps: int, dt: float = 0.1) -> np.ndarray:
    """Actions that command a preset gait's targets (GAITS.md), one row per step."""
    gait = earthworm_gym.gaits.preset(name, PARAMS)
    rows = [gait.target_at(k * dt, PARAMS).reshape(-1) for k in range(n_steps)]
    return 2.0 * (np.array(rows) - PARAMS.length_contracted) / PARAMS.stroke - 1.0


# --------------------------------------------------------------------------- registration
@pytest.mark.parametrize("env_id,steps", [("earthworm_gym/Straight-v0", 300),
                                          ("earthworm_gym/Turn-v0", 600),
                                          ("earthworm_gym/Turn-v1", 600),
                                          ("earthworm_gym/Waypoint-v0", 1000),
                                          ("earthworm_gym/Command-v0", 600)])
def test_registered(env_id, steps):
    spec = gym.spec(env_id)
    assert spec.max_episode_steps == steps
    assert spec.vector_entry_point is not None
    env = gym.make(env_id)
    assert isinstance(env.unwrapped, CLASSES[env_id])
    assert env.spec.max_episode_steps == steps
    earthworm_gym.envs.register_envs()  # idempotent


# --------------------------------------------------------------------------- checkers
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env_on_make(env_id):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")
        warnings.filterwarnings("ignore", message=".*(wrapped|unwrapped).*")
        check_env(gym.make(env_id).unwrapped)
        check_env(gym.make(env_id, render_mode="rgb_array").unwrapped)
        check_env(gym.make(env_id))  # through the wrapper stack gym.make adds


@pytest.mark.parametrize("cls", [StraightEnv, TurnEnv, WaypointEnv])
def test_gymnasium_check_env_on_class(cls):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*(infinity|spec).*")
        check_env(cls())
        check_env(cls(gait_clock_period=3.0, include_pose=True, model="kinematic"))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # warnings are allowed, errors are not
        sb3_checker.check_env(gym.make(env_id))
        sb3_checker.check_env(CLASSES[env_id]())  # and the class itself


# --------------------------------------------------------------------------- spaces
@pytest.mark.parametrize("cls,extra", [(StraightEnv, 3), (TurnEnv, 2), (WaypointEnv, 3)])
def test_spaces_and_layout(cls, extra):
    n = PARAMS.n_segments
    env = cls()
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2 * n,), np.float32)
    assert env.observation_space.shape == (5 * n + 3 + extra,)
    assert env.observation_space.dtype == np.float32
    names = env.observation_names
    assert len(names) == env.observation_space.shape[0] and len(set(names)) == len(names)
    assert names[:2] == ("length_a1", "length_b1") and names[2 * n] == "rate_a1"
    assert names[4 * n] == "bend_1" and names[5 * n:5 * n + 3] == (
        "head_forward_velocity", "head_lateral_velocity", "yaw_rate")
    obs, _ = env.reset(seed=0)
    # at rest, relaxed: lengths +1, rates 0, no bend, no motion
    assert np.array_equal(obs[:2 * n], np.ones(2 * n, np.float32))
    assert np.array_equal(obs[2 * n:5 * n + 3], np.zeros(3 * n + 3, np.float32))
    assert env.observation_space.contains(obs)

    wide = cls(gait_clock_period=2.0, include_pose=True)
    assert wide.observation_space.shape == (5 * n + 3 + extra + 6,)
    assert wide.observation_names[-6:] == ("clock_sin", "clock_cos", "head_x", "head_y",
                                           "heading_sin", "heading_cos")
    obs, info = wide.reset(seed=0)
    assert obs[-6] == 0.0 and obs[-5] == 1.0  # clock at t = 0
    assert obs[-4] == np.float32(info["head_x"]) and obs[-3] == np.float32(info["head_y"])
    assert obs[-2] == np.float32(math.sin(info["head_heading"]))
    for _ in range(5):
        obs, *_ = wide.step(wide.action_space.sample())
    phase = 2.0 * math.pi * 0.5 / 2.0  # t = 5 steps * 0.1 s
    assert obs[-6] == pytest.approx(math.sin(phase), abs=1e-6)
    assert obs[-5] == pytest.approx(math.cos(phase), abs=1e-6)


def goal_columns(env, head):
    """The task's goal columns from their definitions (class docstrings), with numpy."""
    task, bl = env.task, PARAMS.body_length
    if isinstance(env, StraightEnv):
        psi = task.direction[0]
        rel = env.robots.body[0, 0:2] - task.origin[0]
        offset = rel @ np.array([-math.sin(psi), math.cos(psi)])
        return [math.sin(psi - head[2]), math.cos(psi - head[2]), offset / bl]
    if isinstance(env, TurnEnv):
        err = float(wrap_angle(np.array(task.target[0] - head[2])))
        return [math.sin(err), math.cos(err)]
    point = task.waypoints[0, min(task.reached[0], task.n_waypoints - 1)]
    dx, dy = point - head[0:2]
    c, s = math.cos(head[2]), math.sin(head[2])
    return [(c * dx + s * dy) / bl, (c * dy - s * dx) / bl, math.hypot(dx, dy) / bl]


@pytest.mark.parametrize("cls", [StraightEnv, TurnEnv, WaypointEnv])
def test_observation_kernel_equals_numpy_from_the_observables(cls):
    """kernels.assemble against the observation table computed with numpy, bit for bit
    (float64 arithmetic, then the float32 cast), from the robot's observables."""
    n = PARAMS.n_segments
    env = cls(gait_clock_period=1.7, include_pose=True, randomize_actuator_speed=(0.7, 1.4))
    obs, _ = env.reset(seed=3)
    r = env.robots
    for t, a in enumerate(random_actions(25, seed=8)):
        obs, *_ = env.step(a)
        head = r.head[0]
        expected = np.concatenate([
            (r.s[0] - PARAMS.length_contracted) * (2.0 / PARAMS.stroke) - 1.0,
            r.sdot[0] / PARAMS.actuator_speed,  # nominal v_max, even when randomised
            r.beta[0, :-1] - r.beta[0, 1:],
            head[3:5] / PARAMS.body_length, head[5:6],
            goal_columns(env, head),
            [math.sin((t + 1) * (2.0 * math.pi * 0.1 / 1.7)),  # steps * rad per step
             math.cos((t + 1) * (2.0 * math.pi * 0.1 / 1.7))],
            head[0:2], [math.sin(head[2]), math.cos(head[2])],
        ])
        assert expected.shape == obs.shape == (5 * n + 3 + len(env.task.obs_columns) + 6,)
        # the length column is computed as s * (2 / stroke) + offset in the kernel: equal
        # to the float32 rounding, the rest exactly
        assert np.allclose(obs[:2 * n], expected[:2 * n].astype(np.float32), rtol=0, atol=6e-8)
        assert np.array_equal(obs[2 * n:5 * n + 3], expected[2 * n:5 * n + 3].astype(np.float32))
        assert np.array_equal(obs[-6:], expected[-6:].astype(np.float32))
        goal = slice(5 * n + 3, -6)
        assert np.allclose(obs[goal], expected[goal].astype(np.float32), rtol=1e-6, atol=1e-7)


def test_info_value_types():
    """The task's int and bool info values are Python int and bool in the single
    environment, int64 and bool arrays in the vector one; the rest floats."""
    for cls in (StraightEnv, TurnEnv, WaypointEnv):
        env = cls()
        _, info0 = env.reset(seed=0)
        *_, info = env.step(random_actions(1)[0])
        assert set(info0) < set(info)
        for key, value in info.items():
            want = {"is_success": bool, "waypoints_reached": int}.get(key, float)
            assert type(value) is want, (cls.__name__, key, type(value))
            if key in info0:
                assert type(info0[key]) is want
    venv = WaypointVectorEnv(num_envs=3)
    venv.reset(seed=0)
    *_, infos = venv.step(np.zeros((3, N_ACT), np.float32))
    assert infos["is_success"].dtype == np.bool_ and infos["waypoints_reached"].dtype == np.int64
    assert infos["distance_to_waypoint"].dtype == np.float64


def test_params_dt_and_model_arguments():
    env = StraightEnv(params={"n_segments": 4}, dt=0.05)
    assert env.action_space.shape == (8,)
    assert env.observation_space.shape == (5 * 4 + 3 + 3,)
    assert env.robots.n_sub.tolist() == [PARAMS.substeps(0.05)]
    assert env.robots.h[0] == pytest.approx(0.05 / env.robots.n_sub[0])
    assert env.robots.h[0] <= PARAMS.physics_dt
    assert env.metadata["render_fps"] == 20
    env2 = StraightEnv(params=PARAMS.replace(plate_mass=0.2))
    assert env2.params.plate_mass == 0.2
    # the kinematic model moves differently from the dynamic one under the same gait
    actions = gait_actions("circular_left", 60)
    finals = []
    for model in ("dynamic", "kinematic"):
        env = TurnEnv(model=model, start_heading=0.0)
        env.reset(seed=0)
        for a in actions:
            *_, info = env.step(a)
        finals.append(info["head_heading"])
    assert finals[0] > 0.0 and finals[1] > 0.0 and finals[0] != finals[1]


@pytest.mark.parametrize("kwargs", [
    dict(dt=0.0), dict(dt=float("nan")), dict(model="explicit"), dict(render_mode="ansi"),
    dict(params={"no_such_field": 1.0}), dict(randomize_friction=(0.5,)),
    dict(randomize_friction=(1.2, 0.8)), dict(randomize_friction={"xi_zz": (0.1, 0.2)}),
    dict(randomize_mass=(0.0, 1.0)), dict(randomize_actuator_speed=(0.0, 1.0)),
    dict(randomize_actuator_speed=(1.2, 0.8)), dict(randomize_actuator_speed=(0.5, float("inf"))),
    dict(randomize_physics_dt=(0.5, 1.5)), dict(randomize_physics_dt=(0.01, 1.0)),
    dict(randomize_physics_dt=(0.8, 0.5)), dict(observation_history=0),
    dict(observation_history=65), dict(observation_history=2.5),
    dict(ctrl_cost_weight=-1.0), dict(gait_clock_period=0.0),
    dict(lateral_cost_weight=-0.1),
])
def test_invalid_arguments_raise(kwargs):
    with pytest.raises(ValueError):
        StraightEnv(**kwargs)


def test_invalid_task_arguments_raise():
    with pytest.raises(ValueError):
        TurnEnv(turn_range_deg=(90.0, 270.0))
    with pytest.raises(ValueError):
        TurnEnv(success_tolerance_deg=0.0)
    with pytest.raises(ValueError):
        WaypointEnv(n_waypoints=0)
    with pytest.raises(ValueError):
        WaypointEnv(reach_radius=-0.05)
    with pytest.raises(TypeError):
        WaypointEnv(turn_range_deg=(45, 90))  # another task's argument


def _choice_fields():
    """(field, call) for each field whose value is one name of a fixed list."""
    from earthworm_gym.faults import ActuatorFault
    from earthworm_gym.gaits import gait_from_dict, preset
    from earthworm_gym.simulate import simulate
    from earthworm_gym.terrain import terrain_from_spec

    P = RobotParams.default()
    return [
        ("model", lambda v: StraightEnv(model=v)),
        ("render_mode", lambda v: StraightEnv(render_mode=v)),
        ("render_mode", lambda v: StraightVectorEnv(2, render_mode=v)),
        ("energy_cost", lambda v: gym.make("earthworm_gym/Command-v0", energy_cost=v)),
        ("model", lambda v: simulate(P, np.full((2, 2 * P.n_segments), P.length_relaxed), 0.1, model=v)),
        ("gait type", lambda v: gait_from_dict({"type": v})),
        ("gait preset", lambda v: preset(v)),
        ("fault side", lambda v: ActuatorFault(segment=1, side=v, kind="slow", value=0.5)),
        ("terrain.kind", lambda v: terrain_from_spec({"kind": v})),
        ("Stripes.orientation",
         lambda v: terrain_from_spec({"kind": "stripes", "orientation": v})),
    ]


@pytest.mark.parametrize("value", ["no_such_name", ["a", "list"], np.zeros(2)],
                         ids=["unknown", "unhashable", "array"])
def test_a_choice_field_refuses_what_it_does_not_list(value):
    """Every field that takes one name of a list (checks.one_of) answers an unknown name, an
    unhashable value or an array with ValueError naming the field and listing the names,
    never TypeError from the membership test or the truth value of an array."""
    for field, call in _choice_fields():
        with pytest.raises(ValueError, match=rf"{re.escape(field)} = .*: must be one of \["):
            call(value)


# --------------------------------------------------------------------------- determinism
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_rollout(env_id):
    actions = random_actions(50, seed=1)
    kw = dict(randomize_friction=(0.8, 1.2), randomize_mass=(0.9, 1.1))
    r1 = rollout(gym.make(env_id, **kw), actions, seed=42)
    r2 = rollout(gym.make(env_id, **kw), actions, seed=42)
    assert_same_rollouts(r1, r2)
    r3 = rollout(gym.make(env_id, **kw), actions, seed=43)
    # other start heading and goal (Straight's reset observation is the same for all seeds:
    # it holds no absolute pose), other friction and mass, so other rollouts
    assert r1[0][4]["head_heading"] != r3[0][4]["head_heading"]
    assert not np.array_equal(r1[-1][0], r3[-1][0]) and r1[-1][1] != r3[-1][1]
    # a second episode in the same env differs from the first (the generator moves on)
    env = gym.make(env_id)
    _, first = env.reset(seed=5)
    _, second = env.reset()
    assert first["head_heading"] != second["head_heading"]


def test_start_heading_fixed_and_uniform():
    env = StraightEnv(start_heading=0.7)
    for seed in range(3):
        _, info = env.reset(seed=seed)
        assert info["head_heading"] == 0.7 and info["goal_direction"] == 0.7
        assert info["head_x"] == pytest.approx(0.0, abs=1e-15)
        assert info["head_y"] == pytest.approx(0.0, abs=1e-15)
    env = StraightEnv()
    headings = [env.reset(seed=s)[1]["head_heading"] for s in range(200)]
    assert min(headings) >= -math.pi and max(headings) < math.pi
    assert min(headings) < -2.5 and max(headings) > 2.5  # spread over the circle
    # the draw is rng.uniform(-pi, pi) from the env's generator, as documented
    assert headings[3] == np.random.default_rng(3).uniform(-math.pi, math.pi)


def test_domain_randomisation_edits_the_parameter_row():
    env = StraightEnv(randomize_friction=(0.5, 1.5), randomize_mass=(0.8, 1.25))
    rows = []
    for seed in range(20):
        env.reset(seed=seed)
        rows.append(env.robots.phys[0].copy())
    rows = np.array(rows)
    nominal = PARAMS.to_array()
    for col in (P_XI_TP, P_XI_TN, P_XI_N):
        ratio = rows[:, col] / nominal[col]
        assert ratio.min() >= 0.5 and ratio.max() <= 1.5 and ratio.std() > 0.1
    mass_ratio = rows[:, P_MASS] / nominal[P_MASS]
    assert mass_ratio.min() >= 0.8 and mass_ratio.max() <= 1.25 and mass_ratio.std() > 0.05
    # J = m r^2 / 3 with the drawn mass
    np.testing.assert_allclose(rows[:, P_INERTIA],
                               rows[:, P_MASS] * PARAMS.plate_radius**2 / 3.0, rtol=1e-14)
    # the factors are independent per coefficient
    assert not np.allclose(rows[:, P_XI_TP] / nominal[P_XI_TP], rows[:, P_XI_N] / nominal[P_XI_N])
    # explicit ranges: absolute values, unlisted coefficients stay nominal
    env = StraightEnv(randomize_friction={"xi_tn": (0.3, 0.4)})
    env.reset(seed=1)
    row = env.robots.phys[0]
    assert 0.3 <= row[P_XI_TN] <= 0.4
    assert row[P_XI_TP] == nominal[P_XI_TP] and row[P_XI_N] == nominal[P_XI_N]
    # no randomisation: the nominal row
    env = StraightEnv()
    env.reset(seed=1)
    assert np.array_equal(env.robots.phys[0], nominal)


def test_actuator_speed_randomisation_slows_the_servos_and_widens_the_rate_bounds():
    nominal = PARAMS.to_array()
    env = StraightEnv(randomize_actuator_speed=(0.5, 1.5))
    factors = []
    for seed in range(20):
        env.reset(seed=seed)
        row = env.robots.phys[0]
        factors.append(row[P_V_MAX] / nominal[P_V_MAX])
        others = np.arange(len(row)) != P_V_MAX
        assert np.array_equal(row[others], nominal[others])  # only v_max is drawn
    factors = np.array(factors)
    assert factors.min() >= 0.5 and factors.max() <= 1.5 and factors.std() > 0.15
    # the draw comes after the (absent) friction and mass draws and before the heading
    rng = np.random.default_rng(7)
    factor = rng.uniform(0.5, 1.5)
    _, info = env.reset(seed=7)
    assert env.robots.phys[0, P_V_MAX] == nominal[P_V_MAX] * factor
    assert info["head_heading"] == rng.uniform(-math.pi, math.pi)
    # the drawn limit is the one the actuators obey: contracting from rest at full command,
    # the observed rate (nominal v_max = 1) saturates at the drawn factor
    names = env.observation_names
    rate = names.index("rate_a1")
    assert env.observation_space.low[rate] == -1.5 and env.observation_space.high[rate] == 1.5
    peak = 0.0
    for _ in range(4):
        obs, *_ = env.step(-np.ones(N_ACT, dtype=np.float32))
        assert env.observation_space.contains(obs)
        peak = max(peak, -float(obs[rate]))
    assert peak == pytest.approx(factor, rel=1e-6)
    # slower only: the declared rate bounds stay [-1, 1]
    assert StraightEnv(randomize_actuator_speed=(0.6, 1.0)).observation_space.high[rate] == 1.0


# --------------------------------------------------------------------------- actions
@pytest.mark.parametrize("bad", [
    np.full(N_ACT, np.nan), np.r_[np.zeros(N_ACT - 1), np.inf], np.r_[-np.inf, np.zeros(N_ACT - 1)],
    np.zeros(N_ACT - 1), np.zeros((1, N_ACT)), np.zeros(N_ACT + 1), "not an action",
    ["0.5"] * N_ACT, np.ones(N_ACT, dtype=bool), np.full(N_ACT, 0.5 + 0.5j),  # not real numbers
])
def test_bad_action_raises_and_leaves_state(bad):
    actions = random_actions(12, seed=2)
    env, twin = TurnEnv(), TurnEnv()
    env.reset(seed=9)
    twin.reset(seed=9)
    for a in actions[:6]:
        env.step(a)
        twin.step(a)
    with pytest.raises(ValueError):
        env.step(bad)
    for a in actions[6:]:
        r1, r2 = env.step(a), twin.step(a)
        assert np.array_equal(r1[0], r2[0]) and r1[1:] == r2[1:]


def test_a_name_in_an_array_is_not_the_name():
    """A one-element array compares equal to its string; it is refused, as a task name of
    another type is by agents.tasks.task_spec (which looks it up in the registry first)."""
    from agents.tasks import task_spec
    from earthworm_gym import checks

    assert checks.one_of("model", "dynamic", ("dynamic", "kinematic")) == "dynamic"
    with pytest.raises(ValueError, match=r"model = array\(\['dynamic'\]"):
        checks.one_of("model", np.array(["dynamic"]), ("dynamic", "kinematic"))
    with pytest.raises(ValueError, match=r"task = \['turn'\]: must be one of"):
        task_spec(["turn"])


def test_arguments_of_the_wrong_kind_get_an_error_naming_them():
    """Values of the wrong kind where a user plausibly puts them get ValueError naming the
    argument, not AttributeError or TypeError from deep inside."""
    from earthworm_gym.gaits import gait_from_dict, preset
    from earthworm_gym.simulate import simulate

    P = RobotParams.default()
    for n in (-1, 0, None, 2.5):
        with pytest.raises(ValueError, match=rf"num_envs = {n}: must be an integer"):
            gym.make_vec("earthworm_gym/Straight-v0", num_envs=n,
                         vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match=r"gait = \[\]: must be a mapping with 'type'"):
        gait_from_dict([])
    with pytest.raises(ValueError, match=r"params = \{'n_segments': 6\}: must be a RobotParams"):
        preset("rectilinear", {"n_segments": 6})
    with pytest.raises(ValueError, match=r"targets must be an array .* got DiscreteGait \(a gait"):
        simulate(P, preset("rectilinear", P), 0.1)
    for key, value in (("segments", 3), ("sides", "left"), ("kinds", None)):
        with pytest.raises(ValueError, match=rf"actuator_faults {key} = .*: must be a list"):
            StraightEnv(actuator_faults={key: value})
    with pytest.raises(ValueError, match=r"actuator_faults must be None, 'default'"):
        StraightEnv(actuator_faults=np.array([1, 2]))


_REFUSED_RESETS = [  # (id, reset keywords a reset must refuse)
    ("earthworm_gym/Turn-v0", dict(options={"target_heading": float("nan")})),
    ("earthworm_gym/Waypoint-v0", dict(options={"waypoints": [[1.0, 2.0]]})),
    ("earthworm_gym/Waypoint-v0", dict(options={"waypoints": "abc"})),
    ("earthworm_gym/Command-v0", dict(options={"command": (1.0, 0.0)})),
    ("earthworm_gym/Command-v0", dict(options={"schedule": [(0.0, 0.05, 0.0), (1e19, 0.1, 0.0)]})),
    ("earthworm_gym/Command-v0", dict(options={"schedule": [(-1.0, 0.05, 0.0)]})),
    ("earthworm_gym/StraightFault-v0", dict(options={"actuator_fault": "bogus"})),
    ("earthworm_gym/Straight-v0", dict(seed=-1)),
    ("earthworm_gym/Straight-v0", dict(seed=True)),
    ("earthworm_gym/Straight-v0", dict(seed=1.5)),
]


@pytest.mark.parametrize("env_id, kwargs", _REFUSED_RESETS)
@pytest.mark.parametrize("vector", [False, True], ids=["single", "vector"])
def test_a_refused_reset_changes_nothing(env_id, kwargs, vector):
    """A reset whose seed or options are refused raises ValueError before it seeds or
    changes anything: the episode goes on exactly as its twin's, which was not asked to
    reset (the same observations, rewards and infos), and a later seeded reset is as usual."""
    def make():
        if vector:
            return gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
        return gym.make(env_id).unwrapped

    env, twin = make(), make()
    shape = env.action_space.shape
    actions = np.random.default_rng(3).uniform(-1.0, 1.0, (10, *shape))
    env.reset(seed=9)
    twin.reset(seed=9)
    for a in actions[:5]:
        env.step(a)
        twin.step(a)
    with pytest.raises(ValueError, match=r"seed|options"):
        env.reset(**kwargs)
    for a in actions[5:]:
        r1, r2 = env.step(a), twin.step(a)
        assert np.array_equal(r1[0], r2[0]) and np.array_equal(r1[1], r2[1])
        assert all(np.array_equal(r1[4][k], r2[4][k]) for k in r2[4] if k != "episode")
    o1, _ = env.reset(seed=4)
    o2, _ = twin.reset(seed=4)
    assert np.array_equal(o1, o2)


def test_a_schedule_may_be_read_once():
    """A schedule given as an iterator (of iterators) is read once, in the check before the
    reset, and gives the episode the same list gives; a first time a little below 0 (float
    arithmetic) still rounds to step 0."""
    rows = [(0.0, 0.05, 0.0), (1.0, 0.1, 0.02)]
    results = []
    for schedule in (rows, iter(rows), (iter(r) for r in rows),
                     [(-1e-12, 0.05, 0.0), rows[1]]):
        env = gym.make("earthworm_gym/Command-v0").unwrapped
        obs, _ = env.reset(seed=0, options={"schedule": schedule})
        for _ in range(15):
            obs, *_ = env.step(np.zeros(env.action_space.shape))
        results.append(obs)
    assert all(np.array_equal(r, results[0]) for r in results[1:])


def test_vector_seeds_are_checked_before_any_robot_is_seeded():
    """A seed list is checked whole (each None or an int >= 0, NumPy ints and a 1-d array
    too) before the first robot is seeded; seed = s gives s, s + 1, ..."""
    vec, twin = StraightVectorEnv(3), StraightVectorEnv(3)
    _, a = vec.reset(seed=np.arange(4, 7))
    _, b = twin.reset(seed=[4, np.int64(5), 6])
    assert np.array_equal(a["head_heading"], b["head_heading"])
    with pytest.raises(ValueError, match=r"seed\[1\] = -1: must be an integer >= 0"):
        vec.reset(seed=[0, -1, 2])
    with pytest.raises(ValueError, match=r"seed = 1.5: must be None, an integer >= 0"):
        vec.reset(seed=1.5)
    with pytest.raises(ValueError, match=r"seed\[0\] = True: must be an integer"):
        vec.reset(seed=[True, 1, 2])
    _, a = vec.reset()  # the generators go on from seeds 4, 5, 6 in both
    _, b = twin.reset()
    assert np.array_equal(a["head_heading"], b["head_heading"])


def test_nonfinite_action_error_names_the_indices():
    env = StraightEnv()
    env.reset(seed=0)
    bad = np.zeros(N_ACT, np.float32)
    bad[3], bad[7] = np.nan, -np.inf
    with pytest.raises(ValueError, match=r"NaN or infinite values at index \[\(3,\), \(7,\)\]"):
        env.step(bad)
    with pytest.raises(ValueError, match=r"index \[\(3,\), \(7,\)\]"):
        env.step(bad.tolist())  # the list path too
    venv = StraightVectorEnv(num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"index \[\(1, 3\), \(1, 7\)\]"):
        venv.step(np.vstack([np.zeros(N_ACT, np.float32), bad]))


def test_out_of_range_actions_equal_clipped():
    actions = random_actions(30, seed=3, low=-3.0, high=3.0)
    assert (np.abs(actions) > 1).any()
    r1 = rollout(StraightEnv(), actions, seed=4)
    r2 = rollout(StraightEnv(), np.clip(actions, -1.0, 1.0), seed=4)
    assert_same_rollouts(r1, r2)


def test_action_to_target_mapping():
    env = StraightEnv()
    env.reset(seed=0)
    a = np.linspace(-1.0, 1.0, N_ACT)
    a[0], a[-1] = -1.0, 1.0
    env.step(a)
    targets = env.robots.targets[0]
    expected = PARAMS.length_contracted + (a + 1.0) / 2.0 * PARAMS.stroke
    np.testing.assert_allclose(targets, expected, rtol=0, atol=1e-15)
    assert targets[-1] == PARAMS.length_relaxed  # exactly relaxed
    assert targets[0] == pytest.approx(PARAMS.length_contracted, abs=1e-16)
    assert targets.min() >= PARAMS.length_contracted
    # the actuators follow at most v_max: after one step the contracted one moved v_max dt at most
    obs, *_ = env.step(a)
    length = PARAMS.length_contracted + (obs[0] + 1.0) / 2.0 * PARAMS.stroke
    assert PARAMS.length_relaxed - length <= PARAMS.actuator_speed * 0.2 + 1e-6
    assert obs[0] < 1.0 and obs[2 * PARAMS.n_segments] < 0.0  # shortening


def test_actions_are_not_modified():
    env = StraightEnv()
    env.reset(seed=0)
    a = np.full(N_ACT, 5.0)
    env.step(a)
    assert (a == 5.0).all()


# --------------------------------------------------------------------------- task semantics
def test_relaxed_hold_does_not_move():
    env = StraightEnv()
    obs0, info0 = env.reset(seed=11)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(np.ones(N_ACT, np.float32))
        assert reward == 0.0 and info["reward_progress"] == 0.0 and info["reward_ctrl"] == 0.0
        assert info["dissipation"] == 0.0
        assert not terminated and not truncated
        assert np.array_equal(obs, obs0)
        for key in ("head_x", "head_y", "head_heading", "com_x", "com_y"):
            assert info[key] == info0[key], key
        assert info["com_vx"] == info["com_vy"] == info["yaw_rate"] == 0.0


def test_straight_progress_and_lateral_rewards_exact():
    env = StraightEnv(forward_reward_weight=2.0, lateral_cost_weight=0.3, ctrl_cost_weight=0.05)
    actions = np.vstack([gait_actions("sidewinding", 40), random_actions(20, seed=5)])
    _, info = env.reset(seed=6)
    psi = info["head_heading"]
    u = np.array([math.cos(psi), math.sin(psi)])
    v = np.array([-u[1], u[0]])
    start = np.array([info["com_x"], info["com_y"]])
    prev = start.copy()
    prev_action = np.ones(N_ACT)
    bl = PARAMS.body_length
    total_progress = 0.0
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        com = np.array([info["com_x"], info["com_y"]])
        progress = 2.0 * (com - prev) @ u / 0.1 / bl
        offset = (com - start) @ v
        ctrl = -0.05 * np.mean(((np.clip(a, -1, 1) - prev_action) / 2.0) ** 2)
        assert info["reward_progress"] == pytest.approx(progress, rel=1e-9, abs=1e-13)
        assert info["lateral_offset"] == pytest.approx(offset, rel=1e-9, abs=1e-13)
        assert info["reward_lateral"] == pytest.approx(-0.3 * abs(offset) / bl, rel=1e-9, abs=1e-13)
        assert info["reward_ctrl"] == pytest.approx(ctrl, rel=1e-12, abs=1e-16)
        assert reward == pytest.approx(info["reward_progress"] + info["reward_lateral"]
                                       + info["reward_ctrl"], rel=1e-12, abs=1e-16)
        assert obs[-1] == pytest.approx(offset / bl, rel=1e-6, abs=1e-7)
        err = psi - info["head_heading"]
        assert obs[-3] == pytest.approx(math.sin(err), abs=1e-6)
        assert obs[-2] == pytest.approx(math.cos(err), abs=1e-6)
        assert not terminated and not truncated
        total_progress += progress
        prev = com
        prev_action = np.clip(a, -1, 1)
    assert info["forward_distance"] == pytest.approx((prev - start) @ u, rel=1e-9)
    assert total_progress > 0.0  # the gait moves the robot forward
    assert abs(info["lateral_offset"]) > 1e-3  # sidewinding drifts sideways


def test_straight_never_terminates_and_time_limit_truncates():
    env = gym.make("earthworm_gym/Straight-v0", max_episode_steps=7)
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample())[2:4] for _ in range(7)]
    assert flags[:-1] == [(False, False)] * 6 and flags[-1] == (False, True)


def test_turn_heading_reward_exact_and_target_range():
    env = TurnEnv(heading_reward_weight=1.5)
    lo, hi = math.radians(45.0), math.radians(180.0)
    offsets = []
    for seed in range(40):
        _, info = env.reset(seed=seed)
        off = info["target_heading"] - info["head_heading"]
        offsets.append(off)
        assert lo - 1e-12 <= abs(off) <= hi + 1e-12
        assert info["heading_error"] == wrap_angle(np.array(off))
        assert info["is_success"] is False
    assert min(offsets) < 0.0 < max(offsets)  # both directions

    _, info = env.reset(seed=3)
    target = info["target_heading"]
    prev = abs(wrap_angle(np.array(target - info["head_heading"])))
    for a in np.vstack([gait_actions("circular_left", 30), random_actions(30, seed=6)]):
        obs, reward, terminated, _, info = env.step(a)
        err = float(wrap_angle(np.array(target - info["head_heading"])))
        assert -math.pi <= err < math.pi
        assert info["heading_error"] == pytest.approx(err, abs=1e-15)
        assert info["reward_heading"] == pytest.approx(1.5 * (prev - abs(err)), rel=1e-12,
                                                        abs=1e-15)
        assert obs[-2] == pytest.approx(math.sin(err), abs=1e-6)
        assert obs[-1] == pytest.approx(math.cos(err), abs=1e-6)
        assert info["reward_success"] == 0.0 and not terminated
        prev = abs(err)


def test_turn_success_after_hold():
    env = TurnEnv(success_tolerance_deg=5.0, success_hold_time=0.45, success_bonus=3.0)
    _, info = env.reset(seed=0, options={"target_heading": 0.0})
    start = info["head_heading"]
    # aim at the current heading plus 3 degrees: inside the tolerance, the robot at rest
    _, info = env.reset(seed=0, options={"target_heading": start + math.radians(3.0)})
    assert env.task.hold_steps == 5
    rewards, flags = [], []
    for _ in range(5):
        _, reward, terminated, _, info = env.step(np.ones(N_ACT))
        rewards.append(info["reward_success"])
        flags.append((terminated, info["is_success"]))
    assert rewards == [0.0, 0.0, 0.0, 0.0, 3.0]
    assert flags == [(False, False)] * 4 + [(True, True)]
    assert reward == 3.0
    # outside the tolerance the hold never completes
    env.reset(seed=0, options={"target_heading": start + math.radians(6.0)})
    assert not any(env.step(np.ones(N_ACT))[2] for _ in range(8))


def test_waypoint_at_head_is_reached_on_the_first_step():
    env = WaypointEnv(n_waypoints=3, reach_bonus=2.5)
    _, info = env.reset(seed=0)
    head = np.array([info["head_x"], info["head_y"]])
    far = head + np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])
    obs, info = env.reset(seed=0, options={"waypoints": far})
    assert info["distance_to_waypoint"] == 0.0 and info["waypoints_reached"] == 0
    obs, reward, terminated, _, info = env.step(np.ones(N_ACT))
    assert info["reward_reach"] == 2.5 and reward == 2.5
    assert info["waypoints_reached"] == 1 and not terminated and not info["is_success"]
    assert (info["waypoint_x"], info["waypoint_y"]) == tuple(far[1])
    assert info["distance_to_waypoint"] == pytest.approx(5.0, abs=1e-12)
    # observation: the next waypoint 5 m ahead of... the head, in the head frame
    heading = info["head_heading"]
    d = far[1] - head
    fwd = (math.cos(heading) * d[0] + math.sin(heading) * d[1]) / PARAMS.body_length
    left = (math.cos(heading) * d[1] - math.sin(heading) * d[0]) / PARAMS.body_length
    assert obs[-3:] == pytest.approx([fwd, left, 5.0 / PARAMS.body_length], rel=1e-6)
    # not reached again
    _, reward, _, _, info = env.step(np.ones(N_ACT))
    assert info["reward_reach"] == 0.0 and info["waypoints_reached"] == 1 and reward == 0.0

    # all three at the head: one per step, then termination with success
    env.reset(seed=0, options={"waypoints": np.tile(head, (3, 1))})
    out = [env.step(np.ones(N_ACT)) for _ in range(3)]
    assert [o[4]["waypoints_reached"] for o in out] == [1, 2, 3]
    assert [o[2] for o in out] == [False, False, True]
    assert out[-1][4]["is_success"] is True


def test_waypoint_progress_reward_exact_and_sampling():
    env = WaypointEnv(progress_reward_weight=0.7, waypoint_distance_range=(0.3, 0.4),
                      waypoint_angle_range_deg=(-20.0, 20.0))
    _, info = env.reset(seed=8)
    wps = env.task.waypoints[0]
    head = np.array([info["head_x"], info["head_y"]])
    # chained annulus: each waypoint 0.3-0.4 m beyond the previous, legs turning <= 20 degrees
    legs = np.diff(np.vstack([head, wps]), axis=0)
    lengths = np.hypot(legs[:, 0], legs[:, 1])
    assert ((lengths >= 0.3 - 1e-12) & (lengths <= 0.4 + 1e-12)).all()
    angles = np.arctan2(legs[:, 1], legs[:, 0])
    turns = wrap_angle(np.diff(np.r_[info["head_heading"], angles]))
    assert (np.abs(turns) <= math.radians(20.0) + 1e-9).all()
    prev = info["distance_to_waypoint"]
    assert prev == pytest.approx(lengths[0], rel=1e-12)
    for a in np.vstack([gait_actions("rectilinear", 40), random_actions(20, seed=9)]):
        _, _, _, _, info = env.step(a)
        wp = wps[info["waypoints_reached"]]
        d = math.hypot(wp[0] - info["head_x"], wp[1] - info["head_y"])
        assert info["distance_to_waypoint"] == pytest.approx(d, rel=1e-12)
        if info["reward_reach"] == 0.0:
            assert info["reward_progress"] == pytest.approx(
                0.7 * (prev - d) / PARAMS.body_length, rel=1e-9, abs=1e-14)
        prev = d


# --------------------------------------------------------------------------- rendering
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rgb_array_frames(env_id):
    pytest.importorskip("pygame")
    env = gym.make(env_id, render_mode="rgb_array", render_width=320, render_height=240)
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (240, 320, 3) and first.dtype == np.uint8
    for a in gait_actions("rectilinear", 30):
        env.step(a)
    later = env.render()
    assert later.shape == first.shape and later.dtype == np.uint8
    assert (first != later).any(axis=-1).mean() > 0.01  # the robot moved
    assert env.metadata["render_fps"] == 10
    assert len(env.unwrapped.robots.trail_of(0)) == 31  # reset + 30 steps
    env.close()


def test_render_without_mode_warns_and_human_mode_headless():
    env = StraightEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning):
        assert env.render() is None
    pytest.importorskip("pygame")
    env = StraightEnv(render_mode="human", render_width=160, render_height=120, dt=0.02)
    assert env.metadata["render_fps"] == 50
    env.reset(seed=0)
    assert env.step(np.zeros(N_ACT))[0].shape == env.observation_space.shape
    assert env.render() is None
    env.close()


def test_record_video_writes_mp4(tmp_path):
    pytest.importorskip("pygame")
    pytest.importorskip("moviepy", reason="moviepy is needed by gymnasium's RecordVideo")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("earthworm_gym/Waypoint-v0", render_mode="rgb_array",
                               render_width=160, render_height=128),
                      str(tmp_path / "videos"), episode_trigger=lambda e: True,
                      disable_logger=True)
    env.reset(seed=0)
    for _ in range(15):
        env.step(env.action_space.sample())
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 0


# --------------------------------------------------------------------------- pickling, SB3
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_continues_identically(env_id):
    actions = random_actions(40, seed=10)
    env = gym.make(env_id, render_mode="rgb_array", render_width=64, render_height=48,
                   randomize_mass=(0.9, 1.1))
    env.reset(seed=12)
    for a in actions[:15]:
        env.step(a)
    env.render()  # a live renderer must not break pickling
    copy = pickle.loads(pickle.dumps(env))
    for a in actions[15:]:
        r1, r2 = env.step(a), copy.step(a)
        assert np.array_equal(r1[0], r2[0]) and r1[1:] == r2[1:]
    assert copy.render().shape == (48, 64, 3)


def test_sb3_subproc_vec_env():
    pytest.importorskip("stable_baselines3")
    import multiprocessing as mp

    from stable_baselines3.common.vec_env import SubprocVecEnv

    # not "fork": the parent has run Numba's parallel kernels, and forking a process that
    # uses GNU OpenMP (Numba's threading layer here) aborts the child. forkserver is SB3's
    # default on Linux.
    method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    # "module:id" makes gym.make import earthworm_gym (and so register the ids) in the child
    make = lambda: gym.make("earthworm_gym:earthworm_gym/Straight-v0", max_episode_steps=5)  # noqa: E731
    vec = SubprocVecEnv([make] * 2, start_method=method)
    try:
        vec.seed(3)
        obs = vec.reset()
        assert obs.shape == (2, 5 * PARAMS.n_segments + 6)
        for step in range(1, 7):
            obs, rewards, dones, infos = vec.step(np.stack([vec.action_space.sample()] * 2))
            assert np.isfinite(obs).all() and np.isfinite(rewards).all()
            assert dones.tolist() == [step == 5] * 2  # the time limit, then SB3's autoreset
            if step == 5:
                assert infos[0]["TimeLimit.truncated"] and "terminal_observation" in infos[0]
    finally:
        vec.close()


def test_sb3_dummy_vec_env():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    vec = DummyVecEnv([lambda: gym.make("earthworm_gym/Turn-v0", max_episode_steps=3)] * 2)
    vec.seed(0)
    obs = vec.reset()
    for _ in range(3):
        obs, rewards, dones, infos = vec.step(np.zeros((2, N_ACT), np.float32))
    assert dones.all() and obs.shape == (2, 5 * PARAMS.n_segments + 5)
    assert infos[0]["terminal_observation"].shape == (5 * PARAMS.n_segments + 5,)


# --------------------------------------------------------------------------- documentation
def _arguments(fn) -> list[str]:
    ps = inspect.signature(fn).parameters
    return [n for n, p in ps.items() if n != "self" and p.kind is not p.VAR_KEYWORD]


@pytest.mark.parametrize("single, vector", [
    (StraightEnv, StraightVectorEnv), (TurnEnv, TurnVectorEnv),
    (TurnV1Env, TurnV1VectorEnv), (WaypointEnv, WaypointVectorEnv),
])
def test_every_constructor_argument_is_tabled_and_the_twins_agree(single, vector):
    """Each environment's docstring names every argument it takes (the common options of
    EnvOptions and its task's, as swimmer_v5.py does); the vector twin takes the same
    options object plus its own arguments, which its base class tables; both route keyword
    arguments into one validated EnvOptions, with one set of defaults."""
    task_args = [n for n in _arguments(single.task_class.__init__)
                 if n not in ("num_robots", "params", "dt")]
    own = [f.name for f in dataclasses.fields(EnvOptions)]
    assert [n for n in own + task_args if f"`{n}`" not in single.__doc__] == []
    assert _arguments(EarthwormEnv.__init__) == ["options"]
    extra = _arguments(vector.__init__)
    assert extra == ["num_envs", "max_episode_steps", "autoreset_mode", "options"]
    for name in extra[:3] + ["render_mode"]:
        assert f"`{name}`" in EarthwormVectorEnv.__doc__
    kwargs = dict(dt=0.05, ctrl_cost_weight=0.25, include_pose=True, randomize_mass=(0.9, 1.1))
    env, vec = single(**kwargs), vector(2, **kwargs)
    assert env.options == vec.options == EnvOptions(**kwargs)
    assert env.robots.options is env.options and vec.robots.options is vec.options
    ready = EnvOptions(**kwargs)
    assert single(ready).options is ready and vector(2, options=ready).options is ready
    with pytest.raises(ValueError, match="ctrl_cost_weight = -1"):
        single(ctrl_cost_weight=-1)
    with pytest.raises(ValueError, match="ctrl_cost_weight = -1"):
        vector(2, ctrl_cost_weight=-1)


def test_physics_step_randomisation_draws_each_episode_its_step():
    """randomize_physics_dt: each episode's physics step is params.physics_dt times a
    U(low, high) factor, as the integer n_sub = substeps(dt) of that step (drawn after the
    actuator-speed factor, before the heading); the episode is then exactly the one of a
    robot whose params.physics_dt is that step."""
    env = StraightEnv(randomize_physics_dt=(0.3, 0.9))
    n_subs = []
    for seed in range(12):
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        factor = rng.uniform(0.3, 0.9)
        expected = PARAMS.replace(physics_dt=PARAMS.physics_dt * factor).substeps(0.1)
        assert env.robots.n_sub[0] == expected
        assert env.robots.h[0] == 0.1 / expected
        _, info = env.reset(seed=seed)
        assert info["head_heading"] == pytest.approx(rng.uniform(-np.pi, np.pi), abs=1e-12)
        n_subs.append(expected)
    nominal = PARAMS.substeps(0.1)
    assert min(n_subs) >= nominal / 0.9 - 1 and max(n_subs) <= nominal / 0.3 + 1
    assert len(set(n_subs)) > 6  # it varies
    assert StraightEnv().robots.n_sub.tolist() == [nominal]  # unset: the nominal step

    drawn = StraightEnv(randomize_physics_dt=(0.3, 0.9), start_heading=0.2)
    drawn.reset(seed=3)
    h = float(drawn.robots.h[0])
    fixed = StraightEnv(params={"physics_dt": h}, start_heading=0.2)
    fixed.reset(seed=3)
    assert fixed.robots.n_sub[0] == drawn.robots.n_sub[0] != nominal
    rng = np.random.default_rng(0)
    for _ in range(15):
        a = rng.uniform(-1, 1, drawn.action_space.shape).astype(np.float32)
        o1, r1, *_ = drawn.step(a)
        o2, r2, *_ = fixed.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observation_history_stacks_the_last_frames(env_id):
    """observation_history = k: the observation is the last k frames of the environment
    without it (same seed, same actions), oldest first; a reset repeats its frame k times;
    the newest frame keeps the plain names, as controllers read them."""
    k = 3
    plain, stacked = gym.make(env_id).unwrapped, gym.make(env_id, observation_history=k).unwrapped
    D = plain.observation_space.shape[0]
    assert stacked.observation_space.shape == (k * D,)
    np.testing.assert_array_equal(stacked.observation_space.low,
                                  np.tile(plain.observation_space.low, k))
    names = stacked.observation_names
    assert len(names) == k * D and names[-D:] == plain.observation_names
    assert names[:D] == tuple(f"{c}_prev2" for c in plain.observation_names)
    o1, _ = plain.reset(seed=4)
    o3, _ = stacked.reset(seed=4)
    frames = [o1] * k
    np.testing.assert_array_equal(o3, np.concatenate(frames))
    rng = np.random.default_rng(1)
    for _ in range(6):
        a = rng.uniform(-1, 1, plain.action_space.shape).astype(np.float32)
        o1, r1, *_ = plain.step(a)
        o3, r3, *_ = stacked.step(a)
        frames = frames[1:] + [o1]
        np.testing.assert_array_equal(o3, np.concatenate(frames))
        assert r1 == r3 and stacked.observation_space.contains(o3)
    o3, _ = stacked.reset(seed=5)  # a new episode forgets the old one's frames
    np.testing.assert_array_equal(o3, np.tile(o3[-D:], k))
