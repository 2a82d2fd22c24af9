"""Residual control (earthworm_gym.wrappers, agents.residual): a zero residual is the
controller, the vector wrapper equals single ones, the evaluation's ResidualPolicy equals
the training wrapper, and bad input is refused by name."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import earthworm_gym  # noqa: F401  (registers the ids)
from earthworm_gym import RobotParams, gaits
from earthworm_gym.policies import HeadingFeedbackController
from earthworm_gym.wrappers import (
    ResidualAction,
    ResidualPolicy,
    ResidualVectorAction,
    residual_action,
)

P = RobotParams.default()
ID = "earthworm_gym/StraightFault-v0"
FAULT = {"segment": 3, "side": "left", "kind": "stuck", "value": -1.0}


def _controller(env) -> HeadingFeedbackController:
    gait = gaits.SegmentGait(period=0.8, phases=(0.0,) * P.n_segments,
                             duties=(0.5,) * P.n_segments)
    return HeadingFeedbackController(gait, P, 0.1, env.unwrapped.observation_names)


class _Fixed:
    """A residual 'policy': a fixed affine map of the observation, clipped (deterministic)."""

    def __init__(self, dim_obs: int, dim_act: int) -> None:
        self.w = np.random.default_rng(1).normal(0, 0.3, (dim_obs, dim_act))

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.tanh(np.asarray(obs, float) @ self.w).astype(np.float32), None


def test_residual_action_adds_clips_and_refuses_nan():
    base = np.array([[1.0, -1.0, 0.2]])
    out = residual_action(base, np.array([[1.0, -3.0, 0.5]]), 0.5)
    np.testing.assert_array_equal(out, np.array([[1.0, -1.0, 0.45]], np.float32))
    assert residual_action(base, np.array([[-1.0, 1.0, 0.0]]), 0.5)[0, 0] == 0.5
    with pytest.raises(ValueError, match="finite"):
        residual_action(base, np.array([[np.nan, 0.0, 0.0]]), 0.5)
    with pytest.raises(ValueError, match=r"shape \(1, 2\), the controller's actions have \(1, 3\)"):
        residual_action(base, np.zeros((1, 2)), 0.5)


def test_zero_residual_plays_the_controller_bit_for_bit():
    plain = gym.make(ID, actuator_faults=FAULT)
    wrapped = ResidualAction(gym.make(ID, actuator_faults=FAULT), _controller(plain), 0.5)
    ctrl = _controller(plain)
    obs, _ = plain.reset(seed=4)
    wobs, _ = wrapped.reset(seed=4)
    state = None
    for t in range(30):
        action, state = ctrl.predict(obs, state, np.array([t == 0]))
        obs, r, *_ = plain.step(action)
        wobs, wr, _, _, info = wrapped.step(np.zeros(2 * P.n_segments, np.float32))
        assert np.array_equal(obs, wobs) and r == wr
        np.testing.assert_array_equal(info["controller_action"], action)
    assert abs(obs[list(plain.unwrapped.observation_names).index("lateral_offset")]) > 0


@pytest.mark.parametrize("mode", [gym.vector.AutoresetMode.SAME_STEP,
                                  gym.vector.AutoresetMode.NEXT_STEP])
def test_vector_wrapper_equals_single_wrappers_across_episode_ends(mode):
    n, limit = 3, 7
    vec = gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point",
                       max_episode_steps=limit, autoreset_mode=mode, actuator_faults=FAULT)
    vec = ResidualVectorAction(vec, _controller(vec), 0.5)
    singles = [gym.make(ID, max_episode_steps=limit, actuator_faults=FAULT) for _ in range(n)]
    singles = [ResidualAction(e, _controller(e), 0.5) for e in singles]
    obs, _ = vec.reset(seed=10)
    single_obs = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    rng = np.random.default_rng(0)
    resets = 0
    pending = np.zeros(n, bool)  # NEXT_STEP: the robot resets in this step
    for _ in range(20):
        a = rng.uniform(-1, 1, (n, 2 * P.n_segments)).astype(np.float32)
        obs, rew, term, trunc, _ = vec.step(a)
        for i, e in enumerate(singles):
            if pending[i]:
                single_obs[i] = e.reset()[0]
                resets += 1
                assert np.array_equal(obs[i], single_obs[i])
                continue
            o, r, te, tr, _ = e.step(a[i])
            assert r == rew[i] and te == term[i] and tr == trunc[i]
            if (te or tr) and mode == gym.vector.AutoresetMode.SAME_STEP:
                o = e.reset()[0]
                resets += 1
            assert np.array_equal(obs[i], o)
        pending = (term | trunc) if mode == gym.vector.AutoresetMode.NEXT_STEP else pending
    assert resets >= n  # every robot went through an episode end


def test_residual_policy_on_the_plain_env_equals_the_training_wrapper():
    n = 2
    plain = gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point",
                         autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, actuator_faults=FAULT)
    vec = ResidualVectorAction(
        gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point",
                     autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, actuator_faults=FAULT),
        _controller(plain), 0.3)
    learner = _Fixed(plain.single_observation_space.shape[0], 2 * P.n_segments)
    full = ResidualPolicy(learner, _controller(plain), 0.3)
    obs, _ = plain.reset(seed=2)
    wobs, _ = vec.reset(seed=2)
    state, start = None, np.ones(n, bool)
    for _ in range(25):
        action, state = full.predict(obs, state, start)
        obs, *_ = plain.step(action)
        wobs, *_ = vec.step(learner.predict(wobs)[0])
        start = np.zeros(n, bool)
        assert np.array_equal(obs, wobs)


def test_bad_scale_and_controller_are_named():
    env = gym.make(ID)
    with pytest.raises(ValueError, match="scale"):
        ResidualAction(env, _controller(env), 0.0)
    with pytest.raises(ValueError, match="controller must have predict"):
        ResidualAction(env, object(), 0.5)
    with pytest.raises(RuntimeError, match="reset"):
        ResidualAction(env, _controller(env), 0.5).step(np.zeros(2 * P.n_segments))


# ----------------------------------------------------------------------------- agents
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("residual, match", [
    ({"controller": "nope", "scale": 0.5}, r"env.residual.controller = 'nope'"),
    ({"controller": "heading_feedback", "scale": 0.0}, r"env.residual.scale = 0.0"),
    ({"controller": "heading_feedback"}, r"env.residual = .*exactly the keys"),
])
def test_config_refuses_a_bad_residual_by_name(residual, match):
    from agents.config import ConfigError, TrainConfig

    cfg = yaml.safe_load((ROOT / "configs" / "ppo_straight_fault.yaml").read_text())
    cfg["env"]["residual"] = residual
    with pytest.raises(ConfigError, match=match):
        TrainConfig.from_dict(cfg)


def test_config_residual_builds_the_feedback_baseline_under_the_learner():
    from agents import residual
    from agents.config import TrainConfig

    cfg = TrainConfig.from_yaml(ROOT / "configs" / "ppo_straight_fault.yaml")
    env = cfg.env.make_vector_env(2, cfg.robot.params())
    assert isinstance(env, ResidualVectorAction) and env.scale == cfg.env.residual["scale"]
    names = env.unwrapped.observation_names
    ref = residual.CONTROLLERS["heading_feedback"](cfg.robot.params(), 0.1, names)
    obs, _ = env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros((2, 2 * P.n_segments), np.float32))
    np.testing.assert_array_equal(info["controller_action"],
                                  ref.predict(obs, None, np.ones(2, bool))[0])
    assert ref.gain == 4.0 and ref.lookahead == 2.0  # agents.evaluate.faults.FEEDBACK


def test_tiny_residual_run_reloads_as_the_controller_plus_its_correction(tmp_path):
    from agents import train
    from agents.evaluate import load_learned_policy
    from agents.evaluate.rollouts import run_episodes

    cfg = yaml.safe_load((ROOT / "configs" / "ppo_straight_fault.yaml").read_text())
    cfg["env"].update(num_envs=4, max_episode_steps=16)
    cfg["ppo"].update(n_steps=32, batch_size=64, n_epochs=1)
    cfg["train"].update(total_timesteps=128, eval_every=128, eval_episodes=4,
                        checkpoint_every=128)
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(cfg))
    out = train.train(train.load_config(path), tmp_path / "run")
    policy, kwargs, info = load_learned_policy("straight_fault", out / "best_model.zip")
    assert isinstance(policy, ResidualPolicy) and info["residual"] == cfg["env"]["residual"]
    assert policy.model.observation_space.shape == (38,)  # 36 columns and the gait clock's 2
    # the evaluation's full policy (controller + correction, on the plain environment)
    # replays the training evaluation (on the wrapper): the speed logged for the saved
    # best model equals a rerun on the same reset seeds
    ro = run_episodes(policy, "straight_fault", kwargs, 4, train.EVAL_SEED_OFFSET, 16)
    speed = np.mean(1e3 * ro.last("forward_distance") / (16 * 0.1))
    logged = float((out / "evaluations.csv").read_text().splitlines()[1].split(",")[3])
    assert speed == pytest.approx(logged, abs=1e-4)
    # the fault evaluation loads it with the observation columns it was trained with
    from agents.evaluate.faults import fault_metrics, learned_policies

    (name, (full, obs_kwargs)), = learned_policies([out]).items()
    assert name == "run" and obs_kwargs == {"gait_clock_period": 0.8}
    m = fault_metrics(full, {**obs_kwargs, "params": P, "actuator_faults": FAULT}, 1, 0, steps=8)
    assert np.isfinite(m["speed_mm_s"]).all()


def test_the_open_loop_residual_controller_is_the_cmaes_square_wave():
    from agents import optimize_gait, residual
    from earthworm_gym.policies import GaitPolicy

    gait = optimize_gait.load_result("straight")["best"]["gait_object"]
    ctrl = residual.CONTROLLERS["straight_gait"](P, 0.1, ())
    ref = GaitPolicy(gait, P, 0.1)
    obs = np.zeros((2, 36), np.float32)
    state = None
    for t in range(12):  # 1.2 s: a period and a half of the 0.8 s square wave
        a, state = ctrl.predict(obs, state, np.array([t == 0] * 2))
        np.testing.assert_array_equal(a, ref.actions_at(np.full(2, t)))
    assert gait.period_for(P) == pytest.approx(0.8)


def test_the_command_residual_controller_is_command_controller_with_its_defaults():
    from agents import residual
    from agents.config import TrainConfig
    from earthworm_gym.policies import CommandController

    cfg = TrainConfig.from_yaml(ROOT / "configs" / "ppo_command_residual.yaml")
    env = cfg.env.make_vector_env(2, cfg.robot.params())
    names = env.unwrapped.observation_names
    ctrl = residual.CONTROLLERS["command_controller"](P, 0.1, names)
    ref = CommandController(P, 0.1, names)
    assert isinstance(ctrl, CommandController)
    assert (ctrl.speed_gain, ctrl.yaw_rate_gain, ctrl.settle_steps, ctrl.max_correction) == \
        (ref.speed_gain, ref.yaw_rate_gain, ref.settle_steps, ref.max_correction)
    obs, _ = env.reset(seed=0, options={"command": (0.1, 0.0)})
    _, _, _, _, info = env.step(np.zeros((2, 2 * P.n_segments), np.float32))
    np.testing.assert_array_equal(info["controller_action"],
                                  ref.predict(obs, None, np.ones(2, bool))[0])
