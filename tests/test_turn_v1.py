"""Tests of Turn-v1 (earthworm_gym/envs/turn.py): the body heading, the mean heading of the
plates, is scored instead of the head plate's (Turn-v0)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from helpers import reset_alongside, step_alongside

import earthworm_gym  # noqa: F401  (registers the ids)
from earthworm_gym import RobotParams, gaits
from earthworm_gym.envs import (
    ENV_IDS,
    BodyTurnTask,
    TurnEnv,
    TurnV1Env,
    TurnV1VectorEnv,
)
from earthworm_gym.envs.core import wrap_angle
from earthworm_gym.envs.turn import MAX_EPISODE_STEPS, body_heading_batch
from earthworm_gym.policies import TurnController

V1 = "earthworm_gym/Turn-v1"
PARAMS = RobotParams.default()
N = PARAMS.n_segments
TOLERANCE = math.radians(5.0)  # the default success tolerance
#: Left actuators a_j fully contracted, right b_j relaxed: the body bends left and stays so.
BEND_LEFT = np.tile([-1.0, 1.0], N).astype(np.float32)


def run(env, policy, options=None, seed=0, limit=MAX_EPISODE_STEPS):
    """One episode of ``policy(obs, state, start) -> (action, state)`` on a single env, cut at
    ``limit`` steps. Returns (steps, terminated, last info)."""
    obs, info = env.reset(seed=seed, options=options)
    state, start = None, np.array([True])
    for step in range(1, limit + 1):
        action, state = policy(obs, state, start)
        start = np.array([False])
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return step, terminated, info
    return limit, False, info


def hold(action):
    return lambda obs, state, start: (action, state)


def plate_arrays(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``RobotBatch.head`` (B, 6) and ``beta`` (B, N) of robots with plate headings theta (B, N)."""
    head = np.zeros((len(theta), 6))
    head[:, 2] = theta[:, 0]
    return head, theta - theta[:, :1]


def body_headings(head: np.ndarray, beta: np.ndarray) -> np.ndarray:
    out = np.empty(len(head))
    body_heading_batch(head, beta, out)
    return out


# ----------------------------------------------------------------------------- registration
def test_registered_beside_v0():
    assert V1 in ENV_IDS and "earthworm_gym/Turn-v0" in ENV_IDS
    assert gym.spec(V1).max_episode_steps == gym.spec("earthworm_gym/Turn-v0").max_episode_steps
    env = gym.make(V1)
    assert type(env.unwrapped) is TurnV1Env and isinstance(env.unwrapped.task, BodyTurnTask)
    vec = gym.make_vec(V1, num_envs=2, vectorization_mode="vector_entry_point")
    assert type(vec.unwrapped) is TurnV1VectorEnv
    assert vec.unwrapped.max_episode_steps == MAX_EPISODE_STEPS
    names = env.unwrapped.observation_names
    assert names[5 * N + 3:5 * N + 5] == ("target_body_heading_error_sin",
                                          "target_body_heading_error_cos")
    assert "target_heading_error_sin" not in names
    assert TurnEnv().observation_names[5 * N + 3] == "target_heading_error_sin"  # v0 as it was
    assert env.observation_space == TurnEnv().observation_space  # same shape and bounds


# ----------------------------------------------------------------------------- (1) bending
def test_bending_alone_succeeds_on_v0_but_never_on_v1():
    """Held from rest, a one-sided contraction bends the robot left and turns its head plate
    by about 51 degrees, the body by about 4: with the target at the head plate's settled
    heading v0 reports success, v1 never does within the episode."""
    probe = TurnEnv(start_heading=0.0)
    steps, terminated, _ = run(probe, hold(BEND_LEFT), {"target_heading": math.pi}, limit=100)
    assert not terminated
    settled = float(probe.robots.head[0, 2])
    assert math.radians(40.0) < settled < math.radians(60.0)  # the head plate turned left

    v0 = TurnEnv(start_heading=0.0)
    steps, terminated, info = run(v0, hold(BEND_LEFT), {"target_heading": settled})
    assert terminated and info["is_success"] and steps < MAX_EPISODE_STEPS

    v1 = gym.make(V1, start_heading=0.0)
    steps, terminated, info = run(v1, hold(BEND_LEFT), {"target_heading": settled})
    assert steps == MAX_EPISODE_STEPS and not terminated and not info["is_success"]
    assert abs(info["head_heading_error"]) < TOLERANCE  # v0 would count this as done
    assert info["heading_error"] > math.radians(40.0)  # the body has hardly turned
    assert abs(info["body_heading"]) < math.radians(10.0)
    assert info["total_bend"] > math.radians(80.0)  # bent left by the six segments

    # a target 45 degrees to that side: v1 does not succeed either
    _, terminated, info = run(gym.make(V1, start_heading=0.0), hold(BEND_LEFT),
                              {"target_heading": math.radians(45.0)})
    assert not terminated and info["heading_error"] > math.radians(30.0)


# ----------------------------------------------------------------------------- (2) heading
def test_rigid_rotation_adds_its_angle_to_the_body_heading():
    rng = np.random.default_rng(0)
    theta = rng.uniform(-1.0, 1.0, (6, N + 1)).cumsum(axis=1)  # bent in every way
    body = body_headings(*plate_arrays(theta))
    np.testing.assert_allclose(body, theta.mean(axis=1), rtol=0, atol=1e-12)
    head, beta = plate_arrays(theta)
    for angle in (0.3, -2.0, 7.0 * math.pi + 0.3):  # unwrapped: several turns stay several
        turned = head.copy()
        turned[:, 2] += angle  # every plate turned by angle: the offsets stay
        np.testing.assert_allclose(body_headings(turned, beta) - body, angle, rtol=0,
                                   atol=1e-12)


@pytest.mark.parametrize("n", [2, 4, 6, 8])
def test_posture_symmetric_about_the_middle_plate_heads_as_that_plate(n):
    """Bends symmetric about the middle plate (n even): phi_j = phi_{n+1-j}."""
    rng = np.random.default_rng(n)
    half = rng.uniform(-0.5, 0.5, (5, n // 2))
    phi = np.concatenate([half, half[:, ::-1]], axis=1)
    theta1 = rng.uniform(-4.0, 4.0, (5, 1))
    theta = np.concatenate([theta1, theta1 - phi.cumsum(axis=1)], axis=1)
    np.testing.assert_allclose(body_headings(*plate_arrays(theta)), theta[:, n // 2], rtol=0,
                               atol=1e-12)


def test_step_reports_the_body_heading_and_its_error():
    """Goal columns, reward and info against their definitions, from the robot's plates."""
    env = TurnV1Env(heading_reward_weight=1.5)
    obs, info = env.reset(seed=3)
    assert info["body_heading"] == info["head_heading"]  # at rest, relaxed: not bent
    assert info["total_bend"] == 0.0 and not math.copysign(1.0, info["total_bend"]) < 0
    prev = abs(info["heading_error"])
    actions = np.random.default_rng(1).uniform(-1.0, 1.0, (40, 2 * N))
    for a in np.vstack([actions, np.tile(BEND_LEFT, (20, 1))]):
        obs, reward, _, _, info = env.step(a)
        r = env.robots
        body = r.head[0, 2] + r.beta[0].sum() / (N + 1)
        assert info["body_heading"] == pytest.approx(body, rel=0, abs=1e-12)
        target = env.task.target[0]
        err = float(wrap_angle(np.array(target - info["body_heading"])))
        assert info["heading_error"] == err
        assert info["head_heading_error"] == float(wrap_angle(np.array(target - r.head[0, 2])))
        bends = obs[4 * N:5 * N]
        assert info["total_bend"] == pytest.approx(float(bends.sum()), abs=1e-5)
        assert info["total_bend"] == r.beta[0, 0] - r.beta[0, -1]
        assert obs[5 * N + 3] == np.float32(math.sin(err))
        assert obs[5 * N + 4] == np.float32(math.cos(err))
        assert info["reward_heading"] == pytest.approx(1.5 * (prev - abs(err)), abs=1e-15)
        prev = abs(err)
    assert info["total_bend"] > math.radians(45.0)


# ----------------------------------------------------------------------------- (3) vector
def test_vector_env_equals_single_envs_through_terminations():
    """4 robots equal 4 single envs seeded s..s+3, step for step, through terminations and
    truncations (a target a fraction of a degree away, a tight tolerance)."""
    n, limit, seed = 4, 15, 100
    kw = dict(turn_range_deg=(0.5, 1.0), success_tolerance_deg=0.5, success_hold_time=0.2,
              randomize_friction=(0.8, 1.2), randomize_actuator_speed=(0.7, 1.2))
    vec = gym.make_vec(V1, num_envs=n, vectorization_mode="vector_entry_point",
                       max_episode_steps=limit, autoreset_mode=AutoresetMode.SAME_STEP, **kw)
    singles = [TurnV1Env(**kw) for _ in range(n)]
    reset_alongside(vec, singles, seed)
    ends = step_alongside(vec, singles, limit, steps=60)
    assert ends["terminated"] > 0 and ends["truncated"] > 0, ends


# ----------------------------------------------------------------------------- (4) controller
def controller_for(env) -> TurnController:
    u = env.unwrapped
    return TurnController(gaits.preset("circular_left", u.params), u.params, u.dt,
                          u.observation_names)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_turn_controller_succeeds_on_v1(seed):
    env = gym.make(V1)
    controller = controller_for(env)
    assert controller.body_error
    _, info = env.reset(seed=seed)
    for delta in (math.radians(45.0), -math.radians(45.0), math.radians(20.0)):
        target = info["body_heading"] + delta
        steps, terminated, last = run(env, controller.predict, {"target_heading": target},
                                      seed=seed)
        assert terminated and last["is_success"] and steps < MAX_EPISODE_STEPS
        assert abs(last["heading_error"]) < TOLERANCE
        assert last["target_heading"] == target


def test_turn_controller_reads_each_version_s_columns():
    """The same robot state seen through v0 (head plate error, corrected with the bends) and
    v1 (body error, taken as given): the controller steers by the same error."""
    v0, v1 = TurnEnv(), TurnV1Env()
    c0, c1 = controller_for(v0), controller_for(v1)
    assert not c0.body_error and c1.body_error
    o0, _ = v0.reset(seed=4)
    o1, _ = v1.reset(seed=4)
    gap = 0.0  # largest head-minus-body difference seen: what a second correction would add
    for a in np.vstack([np.random.default_rng(2).uniform(-1, 1, (15, 2 * N)),
                        np.tile(BEND_LEFT, (15, 1))]):
        o0, *_ = v0.step(a)
        o1, *_ = v1.step(a)
        e0, e1 = c0.heading_error(o0[None]), c1.heading_error(o1[None])
        assert e0 == pytest.approx(e1, abs=1e-5)
        sin, cos = o1[5 * N + 3], o1[5 * N + 4]
        assert e1[0] == np.arctan2(sin, cos)  # no head-minus-body correction on v1
        gap = max(gap, abs(float(np.arctan2(o0[5 * N + 3], o0[5 * N + 4]) - e1[0])))
    assert gap > math.radians(20.0)


# ----------------------------------------------------------------------------- evaluation
def test_task_registry_and_default_policy(tmp_path, monkeypatch):
    """``turn`` is Turn-v1 and ``turn_v0`` Turn-v0, with the same metrics and baselines, each
    with its shipped policy; a task whose policy folder is empty is evaluated on the
    baselines only, and says so."""
    from agents import train
    from agents.evaluate import evaluate_task, learned
    from agents.tasks import task_for_env_id, task_spec
    from earthworm_gym import pretrained

    turn, turn_v0 = task_spec("turn"), task_spec("turn_v0")
    assert turn.env_id == V1 and turn_v0.env_id == "earthworm_gym/Turn-v0"
    assert (turn.metrics, turn.baselines, turn.threshold) == (
        turn_v0.metrics, turn_v0.baselines, turn_v0.threshold)
    assert task_for_env_id(V1) is turn and task_for_env_id("earthworm_gym/Turn-v0") is turn_v0
    assert "turn" in pretrained.TASKS and "turn_v0" in pretrained.TASKS
    for task in ("turn", "turn_v0"):
        assert learned.default_policy_path(task) == pretrained.model_path(task)
    assert train.load_config(pretrained.policy_dir("turn") / "config.yaml").env.id == V1
    with pytest.raises(ValueError, match="task = 'crawl'"):
        pretrained.policy_dir("crawl")

    # a task without a shipped policy: its would-be folder is empty
    monkeypatch.setattr(pretrained, "TASKS", tuple(t for t in pretrained.TASKS if t != "turn"))
    monkeypatch.setattr(learned, "resources", SimpleNamespace(files=lambda package: tmp_path))
    logged: list[str] = []
    res = evaluate_task("turn", None, 2, "dynamic", search=False, max_episode_steps=20,
                        env_overrides={"turn_range_deg": (1.0, 2.0), "success_hold_time": 0.5},
                        plots=False, log=logged.append)
    assert res["learned"] is None and [r["policy"] for r in res["rows"]] == ["circular_left",
                                                                          "cmaes_turn",
                                                                          "table_turn"]
    assert any("no learned policy" in line and "baselines only" in line for line in logged)
    assert res["rows"][0]["mean"]["success_rate"] == 1.0


# ----------------------------------------------------------------------------- (5) bad input
@pytest.mark.parametrize("kwargs, field", [
    ({"turn_range_deg": (90.0, 270.0)}, "turn_range_deg"),
    ({"turn_range_deg": (60.0, 30.0)}, "turn_range_deg"),
    ({"heading_reward_weight": -1.0}, "heading_reward_weight"),
    ({"success_tolerance_deg": 0.0}, "success_tolerance_deg"),
    ({"success_tolerance_deg": 181.0}, "success_tolerance_deg"),
    ({"success_hold_time": math.nan}, "success_hold_time"),
    ({"success_bonus": -0.5}, "success_bonus"),
])
def test_bad_arguments_raise_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        TurnV1Env(**kwargs)
    with pytest.raises(ValueError, match=field):
        TurnV1VectorEnv(2, **kwargs)
    with pytest.raises(ValueError, match=field):
        gym.make(V1, **kwargs)


def test_bad_reset_options_and_kernel_shapes_raise():
    env = TurnV1Env()
    with pytest.raises(ValueError, match="target_heading"):
        env.reset(seed=0, options={"target_heading": math.inf})
    head, beta = plate_arrays(np.zeros((3, N + 1)))
    with pytest.raises(ValueError, match="body_heading_batch"):
        body_heading_batch(head, beta[:2], np.empty(3))
    with pytest.raises(ValueError, match="target_heading_error"):
        TurnController(gaits.preset("circular_left", PARAMS), PARAMS, 0.1, ["bend_1"])
