"""The left-right mirror: the physics and the tasks are mirror-symmetric, the observation's
and the action's mirror maps, and the mirror-symmetric policy and statistics of
earthworm_gym.integrations.mirror (as agents.train builds them with ppo.mirror_symmetric)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize

import earthworm_gym  # noqa: F401  (registers the environments)
from agents import train
from agents.config import ConfigError
from earthworm_gym.envs.core import mirrored_column
from earthworm_gym.integrations.mirror import (
    MirroredRunningMeanStd,
    MirrorSymmetricPolicy,
    check_mirror,
)

ROOT = Path(__file__).resolve().parent.parent
COMMAND = {"dt": 0.1, "gait_clock_period": 0.8, "start_heading": 0.0}


def _mirror(env: gym.Env) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    robots = env.unwrapped.robots
    return (*robots.observation_mirror(), robots.action_mirror())


TWINS = [
    ("earthworm_gym/Command-v0", {"dt": 0.1, "gait_clock_period": 0.8, "error_integral_time": 5.0,
                                  "heading_drift_time": 5.0},
     {"command": (0.05, 0.1)}, {"command": (0.05, -0.1)}),
    ("earthworm_gym/Straight-v0", {"dt": 0.1}, None, None),
]


@pytest.mark.parametrize(("env_id", "kwargs", "options", "mirrored_options"), TWINS)
@pytest.mark.parametrize("heading", [0.0, 0.9])
def test_mirrored_robot_moves_as_the_mirror_image(env_id, kwargs, options, mirrored_options,
                                                   heading):
    """Two robots from mirrored starts (start headings +-heading, the head's pose observed;
    Command: commands (v, w) and (v, -w)), one driven by random actions a, the other by
    their mirror: every observation column (the physics, the pose, the task's goal columns,
    Command's error integrals and heading drift) is the other's mirror, and the rewards are
    equal, to 1e-12 for 200 steps, bit for bit at heading 0."""
    env, twin = (gym.make(env_id, **kwargs, include_pose=True, start_heading=h)
                 for h in (heading, -heading))
    perm, sign, act = _mirror(env)
    obs, _ = env.reset(seed=3, options=options)
    mirrored, _ = twin.reset(seed=3, options=mirrored_options)
    tol = 0.0 if heading == 0.0 else 1e-12
    np.testing.assert_allclose(mirrored, sign * obs[perm], rtol=0, atol=tol)
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
        obs, reward, *_ = env.step(a)
        mirrored, twin_reward, *_ = twin.step(a[act])
        np.testing.assert_allclose(mirrored, (sign * obs[perm]).astype(np.float32), rtol=0,
                                   atol=tol)
        assert twin_reward == pytest.approx(reward, rel=0, abs=tol)
    assert np.abs(obs[24:30]).max() > 0.01  # the bends moved: not a trivial symmetric state


def test_observation_mirror_maps_columns_by_name():
    env = gym.make("earthworm_gym/Command-v0", **COMMAND, error_integral_time=5.0,
                   observation_history=2)
    names = env.unwrapped.observation_names
    perm, sign, act = _mirror(env)
    where = {n: i for i, n in enumerate(names)}
    for a, b, s in (("length_a1", "length_b1", 1), ("rate_b6_prev1", "rate_a6_prev1", 1),
                    ("bend_3", "bend_3", -1), ("head_lateral_velocity", "head_lateral_velocity", -1),
                    ("command_yaw_rate", "command_yaw_rate", -1),
                    ("target_forward_speed", "target_forward_speed", 1),
                    ("yaw_rate_error_integral_prev1", "yaw_rate_error_integral_prev1", -1),
                    ("clock_cos", "clock_cos", 1)):
        assert perm[where[a]] == where[b] and sign[where[a]] == s
    np.testing.assert_array_equal(perm[perm], np.arange(len(names)))  # its own inverse
    np.testing.assert_array_equal(act, [1, 0, 3, 2, 5, 4, 7, 6, 9, 8, 11, 10])
    assert mirrored_column("floor_4", {}) == ("floor_4", 1.0)


def test_a_task_without_a_declared_mirror_is_refused_naming_the_column():
    env = gym.make("earthworm_gym/Turn-v1")
    with pytest.raises(ValueError, match="observation column '.*': its left-right mirror is not"):
        env.unwrapped.robots.observation_mirror()


@pytest.mark.parametrize(("perm", "sign", "match"), [
    ([1, 2, 0], None, "its own inverse"),
    ([0, 0], None, "permutation of 0..1"),
    ([1, 0], [1.0, -1.0], "share a sign"),
    ([0, 1], [1.0, 0.5], "each \\+1 or -1"),
    ([], None, "non-empty"),
])
def test_check_mirror_refuses_what_is_not_a_signed_involution(perm, sign, match):
    with pytest.raises(ValueError, match=match):
        check_mirror(perm, sign)


def test_mirrored_statistics_are_symmetric_and_commute_with_normalisation():
    """After updates with asymmetric batches the statistics are exactly symmetric, equal (to
    rounding) to plain statistics of the batches with their mirror images, and normalising
    a mirrored observation gives the mirrored normalised one exactly."""
    perm, sign = np.array([1, 0, 2, 3]), np.array([1.0, 1.0, -1.0, 1.0])
    rms, plain = MirroredRunningMeanStd(perm, sign, shape=(4,)), RunningMeanStd(shape=(4,))
    rng = np.random.default_rng(1)
    for _ in range(5):
        batch = rng.normal([1.0, -2.0, 0.7, 3.0], [0.5, 2.0, 1.0, 0.1], size=(16, 4))
        rms.update(batch)
        plain.update(np.concatenate([batch, sign * batch[:, perm]]))
    np.testing.assert_array_equal(rms.mean, sign * rms.mean[perm])
    np.testing.assert_array_equal(rms.var, rms.var[perm])
    assert rms.mean[2] == 0.0
    np.testing.assert_allclose(rms.mean, plain.mean, atol=1e-12)
    np.testing.assert_allclose(rms.var, plain.var, rtol=1e-12)
    x = rng.normal(size=(8, 4))
    norm = lambda v: np.clip((v - rms.mean) / np.sqrt(rms.var + 1e-8), -10, 10)  # noqa: E731
    np.testing.assert_array_equal(norm(sign * x[:, perm]), sign * norm(x)[:, perm])
    with pytest.raises(ValueError, match="3 columns for statistics of shape"):
        MirroredRunningMeanStd([0, 1, 2], [1, 1, 1], shape=(4,))


def _mirror_config(tmp_path: Path, **ppo):
    cfg = yaml.safe_load((ROOT / "configs" / "ppo_command_mirror.yaml").read_text())
    cfg["env"].update(num_envs=3, max_episode_steps=30)
    cfg["ppo"].update(batch_size=96, n_steps=32, n_epochs=1, **ppo)
    cfg["finetune"] = {"total_timesteps": 0}
    cfg["train"].update(total_timesteps=192, eval_every=96, eval_episodes=3, checkpoint_every=96)
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_mirror_symmetric_training_saves_a_symmetric_policy_that_loads_plainly(tmp_path):
    """A tiny ppo.mirror_symmetric run: the saved model loads with plain PPO.load as a
    MirrorSymmetricPolicy, its statistics with VecNormalize.load as mirrored ones (exactly
    symmetric); its action mean is equivariant and its value invariant exactly, its
    standard deviations tied; and from a straight start under a zero yaw-rate command the
    robot it drives does not turn (yaw rate and bends 0 for 100 steps: exactly at start
    heading 0, within 1e-12 at a drawn one)."""
    out = train.train(train.load_config(_mirror_config(tmp_path)), tmp_path / "run")
    model = PPO.load(out / "best_model.zip", device="cpu")
    policy = model.policy
    assert isinstance(policy, MirrorSymmetricPolicy)
    env = gym.make("earthworm_gym/Command-v0", **COMMAND)
    perm, sign, act = _mirror(env)
    stats = VecNormalize.load(str(out / "best_vecnormalize.pkl"),
                              train.make_vec_env(train.load_config(out / "config.yaml"), 1, 0))
    stats.training = False
    assert isinstance(stats.obs_rms, MirroredRunningMeanStd) and stats.obs_rms.count > 100
    np.testing.assert_array_equal(stats.obs_rms.mean, sign * stats.obs_rms.mean[perm])
    np.testing.assert_array_equal(stats.obs_rms.var, stats.obs_rms.var[perm])

    obs, _ = env.reset(seed=2, options={"command": (0.06, 0.1)})
    rows = [obs]
    rng = np.random.default_rng(0)
    for _ in range(40):
        rows.append(env.step(rng.uniform(-1, 1, 12).astype(np.float32))[0])
    x = stats.normalize_obs(np.array(rows))
    mx = stats.normalize_obs(sign * np.array(rows)[:, perm])
    np.testing.assert_array_equal(mx, (sign * x[:, perm]).astype(np.float32))
    with torch.no_grad():
        mean = lambda v: policy.get_distribution(torch.as_tensor(v)).distribution.mean  # noqa: E731
        value = lambda v: policy.predict_values(torch.as_tensor(v))  # noqa: E731
        assert torch.equal(mean(mx), mean(x)[:, act])
        assert torch.equal(value(mx), value(x))
        assert not torch.allclose(mean(x), mean(x)[:, act])  # not trivially symmetric
        std = policy.get_distribution(torch.as_tensor(x)).distribution.stddev
        assert torch.equal(std, std[:, act])

    for heading in (0.0, None):  # None: drawn at reset, as in training
        straight = gym.make("earthworm_gym/Command-v0", **{**COMMAND, "start_heading": heading})
        obs, _ = straight.reset(seed=5, options={"command": (0.05, 0.0)})
        for _ in range(100):
            action, _ = model.predict(stats.normalize_obs(obs[None]), deterministic=True)
            obs, _, _, _, info = straight.step(action[0])
            assert abs(info["body_yaw_rate"]) <= 1e-12
        assert np.abs(obs[24:30]).max() <= 1e-12 and info["mean_forward_speed"] != 0.0
        if heading == 0.0:
            assert np.all(obs[24:30] == 0.0)


def test_mirror_symmetric_needs_coloured_noise_and_a_declared_mirror(tmp_path):
    with pytest.raises(ConfigError, match="ppo.mirror_symmetric = true: needs coloured noise"):
        train.load_config(_mirror_config(tmp_path, noise_beta=0.0))
    cfg = yaml.safe_load((ROOT / "configs" / "ppo_turn.yaml").read_text())
    cfg["env"]["num_envs"] = 2
    cfg["ppo"].update(mirror_symmetric=True, noise_beta=1.0, batch_size=64)
    path = tmp_path / "turn.yaml"
    path.write_text(yaml.safe_dump(cfg))
    config = train.load_config(path)
    with pytest.raises(ValueError, match="its left-right mirror is not declared"):
        train.build_ppo(config, train.make_vec_env(config, 2, seed=0), 0, tmp_path)


@pytest.mark.parametrize("start_symmetric", [True, False])
def test_a_run_cannot_switch_symmetry_when_it_starts_from_a_saved_model(tmp_path, start_symmetric):
    """train.init_from a symmetric model under a plain config, or a plain model under
    ppo.mirror_symmetric, is refused naming the model and the key, before any training."""
    first = yaml.safe_load(_mirror_config(tmp_path).read_text())
    first["ppo"]["mirror_symmetric"] = start_symmetric
    (tmp_path / "first.yaml").write_text(yaml.safe_dump(first))
    out = train.train(train.load_config(tmp_path / "first.yaml"), tmp_path / "first")
    second = dict(first, ppo={**first["ppo"], "mirror_symmetric": not start_symmetric},
                  train={**first["train"], "init_from": str(out / "best_model.zip")})
    (tmp_path / "second.yaml").write_text(yaml.safe_dump(second))
    kind = "a mirror-symmetric" if start_symmetric else "a non-mirror-symmetric"
    with pytest.raises(ValueError, match=f"best_model.zip': {kind} policy, but the config has "
                                         f"ppo.mirror_symmetric = {str(not start_symmetric).lower()}"):
        train.train(train.load_config(tmp_path / "second.yaml"), tmp_path / "second")
    assert not (tmp_path / "second" / "final_model.zip").exists()


def test_mirror_symmetric_refuses_episodes_not_known_to_be_symmetric(tmp_path):
    raw = yaml.safe_load(_mirror_config(tmp_path).read_text())
    raw["env"]["residual"] = {"controller": "command_controller", "scale": 0.25}
    raw["env"]["kwargs"]["gait_clock_period"] = None
    (tmp_path / "residual.yaml").write_text(yaml.safe_dump(raw))
    config = train.load_config(tmp_path / "residual.yaml")
    with pytest.raises(ValueError, match="ppo.mirror_symmetric = true with env.residual"):
        train.build_ppo(config, train.make_vec_env(config, 3, seed=0), 0, tmp_path)
