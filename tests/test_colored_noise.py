"""earthworm_gym.integrations.colored_noise: the noise has the asked spectrum and the policy
explores with it, as agents.train configures it."""

from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from agents import train
from agents.config import TrainConfig
from agents.run_folder import RunFolder
from earthworm_gym.integrations.colored_noise import ColoredNoisePolicy, powerlaw_noise

ROOT = Path(__file__).resolve().parent.parent


#: a tiny run: 192 steps of 3 robots, evaluated and checkpointed every 96
TINY = {"env": {"max_episode_steps": 20},
        "train": {"total_timesteps": 192, "eval_every": 96, "eval_episodes": 3,
                  "checkpoint_every": 96, "progress_bar": False}}


def _config(tmp_path: Path, sections: dict | None = None, **ppo) -> TrainConfig:
    """The Straight config on 3 robots, without a finetune stage, with ``ppo`` keys and
    ``sections`` (section -> keys) replaced."""
    cfg = yaml.safe_load((ROOT / "configs" / "ppo_straight.yaml").read_text())
    cfg["env"]["num_envs"] = 3
    cfg["ppo"].update({"batch_size": 96, "n_steps": 32, "noise_beta": 0.0, **ppo})
    cfg["finetune"] = {"total_timesteps": 0}
    for section, values in (sections or {}).items():
        cfg[section].update(values)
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

    cfg = _config(tmp_path, TINY, noise_beta=1.0, noise_steps=64, n_epochs=1)
    out = train.train(cfg, tmp_path / "run")
    model = PPO.load(out / "final_model.zip", device="cpu")
    assert isinstance(model.policy, ColoredNoisePolicy)
    assert (model.policy.noise_beta, model.policy.noise_steps) == (1.0, 64)
    assert train.load_config(out / "config.yaml").ppo.noise_beta == 1.0
    # the policy saved alone (SB3's policy.save / load) keeps its noise settings too
    model.policy.save(tmp_path / "policy.pth")
    alone = ColoredNoisePolicy.load(tmp_path / "policy.pth", device="cpu")
    assert (alone.noise_beta, alone.noise_steps, alone.noise_seed) == (
        1.0, 64, model.policy.noise_seed)


@pytest.mark.parametrize("ppo, finetune, match", [
    ({"noise_beta": 0.0}, {"total_timesteps": 10, "noise_beta": 1.0},
     "finetune.noise_beta = 1.0: needs coloured noise in the first stage"),
    ({}, {"total_timesteps": -1}, "finetune.total_timesteps = -1: must be >= 0"),
    ({}, {"learning_rat": 1e-4}, "unknown key finetune.learning_rat"),
    ({}, {"lr_schedule": "cosine"}, "finetune.lr_schedule = 'cosine': must be one of \\['constant', 'linear'\\]"),
])
def test_finetune_settings_are_validated(tmp_path, ppo, finetune, match):
    raw = yaml.safe_load((ROOT / "configs" / "ppo_straight.yaml").read_text())
    raw["ppo"].update(ppo)
    raw["finetune"] = finetune
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ValueError, match=match):
        train.load_config(path)


def _two_stage_config(tmp_path: Path) -> TrainConfig:
    """The tiny pink-noise run, then 192 steps of fine-tuning with white noise and a
    linear rate from 2e-5."""
    return _config(tmp_path, {**TINY, "finetune": {"total_timesteps": 192, "learning_rate": 2e-5,
                                                  "lr_schedule": "linear", "noise_beta": 0.0}},
                   noise_beta=1.0, noise_steps=64, n_epochs=1)


def _steps(log: Path) -> list[int]:
    return [int(r.split(",")[0]) for r in log.read_text().split()[1:]]


def _checkpoint_steps(run: RunFolder) -> list[int]:
    return [c.steps for c in run.checkpoints()]


@pytest.fixture(scope="module")
def two_stage_run(tmp_path_factory) -> tuple[TrainConfig, Path]:
    """(config, folder) of an uninterrupted two-stage training; tests work on copies."""
    tmp = tmp_path_factory.mktemp("two_stage")
    cfg = _two_stage_config(tmp)
    return cfg, train.train(cfg, tmp / "run")


def _copy(two_stage_run, tmp_path: Path) -> tuple[TrainConfig, Path]:
    cfg, out = two_stage_run
    shutil.copytree(out, tmp_path / "run")
    return cfg, tmp_path / "run"


def test_finetune_is_a_run_initialised_from_the_first_stage(two_stage_run):
    """With a finetune section the training is two runs: the first stage, an ordinary run
    in ``stage1/`` (the config without the finetune stage), then the run in the folder
    itself, initialised from the first stage's best model and statistics: its step count
    and evaluation log continue the first stage's, its checkpoints are its own, its final
    model has the finetune learning rate and noise colour and the first stage's
    architecture. The linear rate runs from lr0 down over the fine-tuning steps."""
    from stable_baselines3 import PPO

    cfg, out = two_stage_run
    run = RunFolder(out)
    first = run.first_stage
    assert [s.run for s in train.stages(cfg, out)] == [first, run]
    assert train.stages(cfg, out)[1].init_from == first
    assert train.load_config(run.config) == cfg
    assert train.load_config(first.config).finetune.total_timesteps == 0
    assert _steps(first.evaluations) == [96, 192] and _steps(run.evaluations) == [96, 192, 288, 384]
    assert run.evaluations.read_text().splitlines()[:3] == first.evaluations.read_text().splitlines()
    assert _checkpoint_steps(first) == [96, 192] and _checkpoint_steps(run) == [288, 384]
    stage1 = PPO.load(first.final_model, device="cpu")
    assert stage1.num_timesteps == 192 and stage1.policy.noise_beta == 1.0
    final = PPO.load(run.final_model, device="cpu")
    assert final.num_timesteps == 384 and final.policy.noise_beta == 0.0
    assert isinstance(final.policy, ColoredNoisePolicy) and final.policy.noise_steps == 64
    total = 384
    assert final.lr_schedule(1.0 - 192 / total) == pytest.approx(2e-5)  # the stage's start
    assert final.lr_schedule(1.0 - 288 / total) == pytest.approx(1e-5)  # half way


def _model_arrays(run: RunFolder) -> dict[str, np.ndarray]:
    """The final policy's weights and the final normalisation statistics of ``run``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    model = PPO.load(run.final_model, device="cpu")
    arrays = {k: v.numpy() for k, v in model.policy.state_dict().items()}
    with run.final_vecnormalize.open("rb") as fh:
        stats = pickle.load(fh)
    assert isinstance(stats, VecNormalize)
    arrays.update(obs_mean=stats.obs_rms.mean, obs_var=stats.obs_rms.var,
                  ret_var=np.asarray(stats.ret_rms.var))
    return arrays


def _without_wall(log: Path) -> list[list[str]]:
    return [row[:1] + row[2:] for row in (r.split(",") for r in log.read_text().splitlines())]


def _drop_second_stage(run: RunFolder) -> None:
    """The folder as a training stopped before the second stage's first checkpoint leaves it."""
    shutil.rmtree(run.checkpoint_dir)
    for path in (run.final_model, run.final_vecnormalize, run.best_model, run.best_vecnormalize):
        path.unlink()
    lines = run.evaluations.read_text().splitlines(keepends=True)
    run.evaluations.write_text("".join(lines[:-1]))  # its first evaluation (288) logged


def test_resume_before_the_second_stage_checkpoints_equals_the_uninterrupted_run(
        two_stage_run, tmp_path):
    """A training stopped after its first stage (before the fine-tuning run's first
    checkpoint) resumes by starting the fine-tuning run again from the first stage's best
    model, the ordinary start of a run initialised from another: the same evaluation log
    (wall clock aside), final weights and normalisation statistics as without the stop."""
    cfg, out = _copy(two_stage_run, tmp_path)
    run = RunFolder(out)
    _drop_second_stage(run)
    train.train(train.load_config(run.config), out, resume=True)
    assert _checkpoint_steps(run) == [288, 384]
    assert _without_wall(run.evaluations) == _without_wall(RunFolder(two_stage_run[1]).evaluations)
    want, got = _model_arrays(RunFolder(two_stage_run[1])), _model_arrays(run)
    assert want.keys() == got.keys()
    for key in want:
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)


@pytest.mark.parametrize("stopped", ["second stage", "first stage"])
def test_resume_within_either_run(two_stage_run, tmp_path, stopped):
    """A training stopped within a run resumes that run from its last checkpoint, as a
    single run does (not bit-identical: a checkpoint does not keep the generators' states),
    then goes on with the next one; the log stays one row per evaluation step and the
    training ends at the full step count with the fine-tuning settings."""
    from stable_baselines3 import PPO

    _, out = _copy(two_stage_run, tmp_path)
    run = RunFolder(out)
    if stopped == "second stage":  # after its checkpoint at 288
        lost = [run]
    else:  # after the first stage's checkpoint at 96
        _drop_second_stage(run)
        run.evaluations.unlink()
        lost = [run.first_stage]
    for r in lost:
        last = r.last_checkpoint()
        last.model.unlink()
        last.vecnormalize.unlink()
        r.final_model.unlink()
    train.train(train.load_config(run.config), out, resume=True)
    resumed = PPO.load(run.final_model, device="cpu")
    assert resumed.num_timesteps == 384 and resumed.policy.noise_beta == 0.0
    assert _steps(run.evaluations) == [96, 192, 288, 384]
    assert _steps(run.first_stage.evaluations) == [96, 192]
    assert PPO.load(run.first_stage.final_model, device="cpu").num_timesteps == 192


def _first_rollout_noise(monkeypatch) -> list[np.ndarray]:
    """Record, for every run ``agents.train`` trains, the exploration noise of its first
    rollout, ``(n_steps, n_envs, action_dim)``: ``(action - mean) / std`` of the rollout
    buffer's actions under the policy that sampled them (white or coloured alike)."""
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    found: list[np.ndarray] = []

    class FirstNoise(BaseCallback):
        def _on_training_start(self) -> None:
            self.done = False

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            if self.done:
                return
            self.done = True
            buf = self.model.rollout_buffer
            obs = torch.as_tensor(buf.observations.reshape(-1, buf.observations.shape[-1]))
            with torch.no_grad():
                gaussian = self.model.policy.get_distribution(obs).distribution
            eps = (buf.actions.reshape(-1, buf.actions.shape[-1]) - gaussian.mean.numpy()) \
                / gaussian.stddev.numpy()
            found.append(eps.reshape(buf.actions.shape))

    make = train.make_callbacks
    monkeypatch.setattr(train, "make_callbacks",
                        lambda *a, **k: CallbackList([make(*a, **k), FirstNoise()]))
    return found


@pytest.mark.parametrize("finetune_beta", [1.0, 0.0])
def test_finetuning_continues_the_noise_stream(tmp_path, monkeypatch, finetune_beta):
    """The fine-tuning run's first exploration noise differs from the first stage's (the
    same colour too: its generator is not restarted from the run's seed): the first stage
    draws from the seed, the fine-tuning run, starting at the first stage's last step count
    N, from ``(seed, N)``, as a resume at N does."""
    found = _first_rollout_noise(monkeypatch)
    cfg = _config(tmp_path, {**TINY, "finetune": {"total_timesteps": 96,
                                                 "noise_beta": finetune_beta}},
                  noise_beta=1.0, noise_steps=64, n_epochs=1)
    train.train(cfg, tmp_path / "run")
    first, fine = found
    n_steps, n_envs, dim = first.shape
    seed = cfg.train.seed

    def coloured(beta: float, rng: np.random.Generator) -> np.ndarray:
        block = powerlaw_noise(beta, n_envs * dim, 64, rng).reshape(n_envs, dim, 64)
        return block.transpose(2, 0, 1)[:n_steps]  # (step, robot, dimension)

    np.testing.assert_allclose(first, coloured(1.0, np.random.default_rng(seed)), atol=1e-4)
    np.testing.assert_allclose(fine, coloured(finetune_beta, np.random.default_rng([seed, 192])),
                               atol=1e-4)
    assert not np.allclose(fine, coloured(finetune_beta, np.random.default_rng(seed)), atol=0.1)
    assert not np.allclose(fine, first, atol=0.1)
