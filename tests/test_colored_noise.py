"""earthworm_gym.integrations.colored_noise: the noise has the asked spectrum and the policy
explores with it, as agents.train configures it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from agents import train
from earthworm_gym.integrations.colored_noise import ColoredNoisePolicy, powerlaw_noise

ROOT = Path(__file__).resolve().parent.parent


def _config(tmp_path: Path, **ppo) -> dict:
    cfg = yaml.safe_load((ROOT / "configs" / "ppo_straight.yaml").read_text())
    cfg["env"]["num_envs"] = 3
    cfg["ppo"].update({"batch_size": 96, "n_steps": 32, "noise_beta": 0.0, **ppo})
    cfg["finetune"] = {"total_timesteps": 0}
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return train.load_config(path)


@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_powerlaw_noise_spectrum_and_moments(beta):
    """Each sequence has mean 0 and variance 1 exactly; the periodogram averaged over many
    sequences falls as f^-beta (least-squares slope in log-log within 0.1)."""
    x = powerlaw_noise(beta, 400, 1024, np.random.default_rng(0))
    assert x.shape == (400, 1024)
    np.testing.assert_allclose(x.mean(axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(x.std(axis=1), 1.0, rtol=1e-12)
    psd = np.mean(np.abs(np.fft.rfft(x, axis=1)) ** 2, axis=0)
    f = np.fft.rfftfreq(1024)
    band = (f > 2e-3) & (f < 0.25)
    slope = np.polyfit(np.log(f[band]), np.log(psd[band]), 1)[0]
    assert slope == pytest.approx(-beta, abs=0.1)


def test_powerlaw_noise_seeded_and_checked():
    a = powerlaw_noise(1.0, 3, 64, np.random.default_rng(5))
    np.testing.assert_array_equal(a, powerlaw_noise(1.0, 3, 64, np.random.default_rng(5)))
    assert not np.array_equal(a, powerlaw_noise(1.0, 3, 64, np.random.default_rng(6)))
    with pytest.raises(ValueError, match=r"beta = 3.5: must be in \[0.0, 3.0\]"):
        powerlaw_noise(3.5, 3, 64, np.random.default_rng(0))


def test_policy_samples_mean_plus_std_times_the_coloured_sequence(tmp_path):
    """Rollout actions are mean + std * eps_t, with eps_t the consecutive columns of the
    sequences an independent generator with the run's seed produces, one per robot and
    action dimension; log-probabilities are the diagonal Gaussian's; deterministic
    actions are the mean."""
    cfg = _config(tmp_path, noise_beta=1.0, noise_steps=16)
    model = train.build_ppo(cfg, train.make_vec_env(cfg, 3, seed=0), 7, tmp_path)
    policy = model.policy
    assert isinstance(policy, ColoredNoisePolicy) and policy.noise_beta == 1.0
    dim = model.action_space.shape[0]
    expected = powerlaw_noise(1.0, 3 * dim, 16, np.random.default_rng(7)).reshape(3, dim, 16)
    obs = torch.as_tensor(np.random.default_rng(1).normal(size=(3,) + model.observation_space.shape),
                          dtype=torch.float32)
    with torch.no_grad():
        gaussian = policy.get_distribution(obs).distribution
        for t in range(3):
            actions, _, log_prob = policy(obs)
            np.testing.assert_allclose(
                actions.numpy(), (gaussian.mean + gaussian.stddev
                                  * torch.as_tensor(expected[:, :, t], dtype=torch.float32)).numpy(),
                rtol=0, atol=1e-6)
            np.testing.assert_allclose(log_prob.numpy(), gaussian.log_prob(actions).sum(-1).numpy(),
                                       rtol=1e-6)
        det, _, _ = policy(obs, deterministic=True)
    np.testing.assert_allclose(det.numpy(), gaussian.mean.numpy(), rtol=0, atol=0)


def test_white_noise_keeps_sb3_policy_and_bad_combinations_fail(tmp_path):
    cfg = _config(tmp_path)
    model = train.build_ppo(cfg, train.make_vec_env(cfg, 3, seed=0), 0, tmp_path)
    assert type(model.policy).__name__ == "ActorCriticPolicy"  # noise_beta 0: SB3's own
    with pytest.raises(ValueError, match=r"ppo.noise_beta = 4.0: must be in \[0, 3\]"):
        _config(tmp_path, noise_beta=4.0)
    with pytest.raises(ValueError, match="ppo.noise_beta = 1.0 with ppo.use_sde"):
        _config(tmp_path, noise_beta=1.0, use_sde=True)
    with pytest.raises(ValueError, match="ppo.noise_steps = 2: must be >= 4"):
        _config(tmp_path, noise_steps=2)


def test_coloured_noise_run_saves_and_reloads(tmp_path):
    """A tiny run with pink noise saves a model that PPO.load rebuilds with the same
    policy class, noise settings and weights."""
    from stable_baselines3 import PPO

    cfg = _config(tmp_path, noise_beta=1.0, noise_steps=64, n_epochs=1)
    cfg["env"]["max_episode_steps"] = 20
    cfg["train"].update(total_timesteps=192, eval_every=96, eval_episodes=3,
                        checkpoint_every=96, progress_bar=False)
    out = train.train(cfg, tmp_path / "run")
    model = PPO.load(out / "final_model.zip", device="cpu")
    assert isinstance(model.policy, ColoredNoisePolicy)
    assert (model.policy.noise_beta, model.policy.noise_steps) == (1.0, 64)
    assert train.load_config(out / "config.yaml")["ppo"]["noise_beta"] == 1.0


def test_finetune_stage_continues_the_run_with_its_own_rate_and_noise(tmp_path):
    """With a finetune section the run goes on from the first stage's best model: the
    step count, the evaluation log and the checkpoints continue, the final model has the
    second stage's learning rate and noise colour and the first stage's architecture."""
    from stable_baselines3 import PPO

    cfg = _config(tmp_path, noise_beta=1.0, noise_steps=64, n_epochs=1)
    cfg["env"]["max_episode_steps"] = 20
    cfg["train"].update(total_timesteps=192, eval_every=96, eval_episodes=3,
                        checkpoint_every=96, progress_bar=False)
    cfg["finetune"].update(total_timesteps=192, learning_rate=2e-5, noise_beta=0.0)
    out = train.train(cfg, tmp_path / "run")
    final = PPO.load(out / "final_model.zip", device="cpu")
    assert final.num_timesteps == 384
    assert final.policy.noise_beta == 0.0 and final.learning_rate == pytest.approx(2e-5)
    assert final.lr_schedule(0.5) == pytest.approx(2e-5)
    steps = [int(r.split(",")[0]) for r in (out / "evaluations.csv").read_text().split()[1:]]
    assert steps == [96, 192, 288, 384]
    assert {int(p.stem.split("_")[1]) for p in (out / "checkpoints").glob("ppo_*_steps.zip")} \
        == {96, 192, 288, 384}


@pytest.mark.parametrize("ppo, finetune, match", [
    ({"noise_beta": 0.0}, {"total_timesteps": 10, "noise_beta": 1.0},
     "finetune.noise_beta = 1.0: needs coloured noise in the first stage"),
    ({}, {"total_timesteps": -1}, "finetune.total_timesteps = -1: must be >= 0"),
    ({}, {"learning_rat": 1e-4}, "unknown key finetune.learning_rat"),
    ({}, {"lr_schedule": "cosine"}, "finetune.lr_schedule = 'cosine': must be constant or linear"),
])
def test_finetune_settings_are_validated(tmp_path, ppo, finetune, match):
    raw = yaml.safe_load((ROOT / "configs" / "ppo_straight.yaml").read_text())
    raw["ppo"].update(ppo)
    raw["finetune"] = finetune
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ValueError, match=match):
        train.load_config(path)


def _two_stage_config(tmp_path: Path) -> dict:
    cfg = _config(tmp_path, noise_beta=1.0, noise_steps=64, n_epochs=1)
    cfg["env"]["max_episode_steps"] = 20
    cfg["train"].update(total_timesteps=192, eval_every=96, eval_episodes=3,
                        checkpoint_every=96, progress_bar=False)
    cfg["finetune"].update(total_timesteps=192, learning_rate=2e-5, lr_schedule="linear",
                           noise_beta=0.0)
    return cfg


@pytest.mark.parametrize("lost", [[384], [288, 384]])
def test_resume_into_and_within_the_second_stage(tmp_path, lost):
    """A run that stopped in its second stage resumes there: from its last stage-2
    checkpoint, or, if it stopped before the first one, from the first stage's best model
    again (not from a best_model.zip that stage-2 evaluations replaced); the evaluation
    log stays one row per evaluation step and the run ends at the full step count with
    the second stage's settings. The linear rate runs from lr0 down over that stage."""
    from stable_baselines3 import PPO

    cfg = _two_stage_config(tmp_path)
    out = train.train(cfg, tmp_path / "run")
    assert json.loads((out / train.STAGE2_MARKER).read_text()) == {"steps": 192}
    final = PPO.load(out / "final_model.zip", device="cpu")
    total = 384
    assert final.lr_schedule(1.0 - 192 / total) == pytest.approx(2e-5)  # the stage's start
    assert final.lr_schedule(1.0 - 288 / total) == pytest.approx(1e-5)  # half way
    for steps in lost:  # as if the run had stopped before these checkpoints
        (out / "checkpoints" / f"ppo_{steps}_steps.zip").unlink()
        (out / "checkpoints" / f"ppo_vecnormalize_{steps}_steps.pkl").unlink()
    (out / "final_model.zip").unlink()
    train.train(train.load_config(out / "config.yaml"), out, resume=True)
    resumed = PPO.load(out / "final_model.zip", device="cpu")
    assert resumed.num_timesteps == total and resumed.policy.noise_beta == 0.0
    steps = [int(r.split(",")[0]) for r in (out / "evaluations.csv").read_text().split()[1:]]
    assert steps == [96, 192, 288, 384]
