"""agents/train.py and agents/config.py: config validation and a tiny end-to-end training run."""

from __future__ import annotations

import csv
import dataclasses
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents import train
from agents.config import ConfigError, EnvConfig, PPOConfig, TrainConfig, TrainLoopConfig
from agents.run_folder import (
    Evaluation,
    EvaluationLog,
    RunFolder,
    best_score,
    best_so_far,
    model_steps,
)
from earthworm_gym import RobotParams
from earthworm_gym.yaml_files import dump_yaml, load_yaml

ROOT = Path(__file__).resolve().parent.parent


def write_config(tmp_path: Path, **sections) -> Path:
    cfg = yaml.safe_load((ROOT / "configs" / "ppo_straight.yaml").read_text())
    cfg["finetune"]["total_timesteps"] = 0  # tiny runs: the first stage only
    for sec, vals in sections.items():
        cfg.setdefault(sec, {}).update(vals)
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def write_tiny_config(tmp_path: Path, max_episode_steps: int, eval_episodes: int) -> Path:
    """The Straight config cut to a run of 256 steps on 4 robots: two PPO updates, an
    evaluation and a checkpoint every 128 steps."""
    return write_config(
        tmp_path,
        env={"num_envs": 4, "max_episode_steps": max_episode_steps},
        ppo={"n_steps": 32, "batch_size": 64, "n_epochs": 1},
        train={"total_timesteps": 256, "eval_every": 128, "eval_episodes": eval_episodes,
               "checkpoint_every": 128, "progress_bar": False},
    )


COMMITTED = sorted(p.name for p in (ROOT / "configs").glob("ppo_*.yaml"))


@pytest.mark.parametrize("name", COMMITTED)
def test_committed_configs_are_valid(name):
    cfg = train.load_config(ROOT / "configs" / name)
    assert isinstance(cfg, TrainConfig)
    assert cfg.env.id.startswith("earthworm_gym/")
    assert cfg.ppo.batch_size <= cfg.ppo.n_steps * cfg.env.num_envs


def test_load_config_builds_no_environment(monkeypatch):
    """Validation checks the environment's arguments without making one: no gymnasium
    environment, vector environment or physics is built while a config loads."""
    import gymnasium as gym

    def refuse(*args, **kwargs):
        raise AssertionError("load_config built an environment")

    monkeypatch.setattr(gym, "make", refuse)
    monkeypatch.setattr(gym, "make_vec", refuse)
    monkeypatch.setattr(EnvConfig, "make_vector_env", refuse)
    for name in COMMITTED:
        assert isinstance(train.load_config(ROOT / "configs" / name), TrainConfig)
    with pytest.raises(ValueError, match="dt"):  # the task's own checks still run
        train.load_config(ROOT / "configs" / "ppo_straight.yaml", {"env": {"kwargs": {"dt": -0.1}}})


@pytest.mark.parametrize(
    "sections, match",
    [
        ({"ppo": {"learning_rat": 1e-3}}, "unknown key ppo.learning_rat"),
        ({"ppo": {"gamma": 1.5}}, r"ppo.gamma = 1.5: must be in \(0, 1\]"),
        ({"ppo": {"n_steps": -4}}, "ppo.n_steps = -4: must be > 0"),
        ({"train": {"total_timesteps": "many"}}, "train.total_timesteps = 'many': must be of type int"),
        ({"env": {"id": "earthworm_gym/Swim-v0"}}, "env.id = 'earthworm_gym/Swim-v0': must be one of"),
        ({"env": {"kwargs": {"dt": -0.1}}}, "dt"),
        ({"robot": {"overrides": {"xi_tp": -1.0}}}, "xi_tp"),
        ({"robot": {"overrides": {"plate_size": 1.0}}}, "plate_size"),
        ({"ppo": {"batch_size": 10**6}}, "ppo.batch_size"),
        ({"optimizer": {"lr": 1}}, "unknown section 'optimizer'"),
        ({"ppo": {"lr_schedule": "cosine"}}, "ppo.lr_schedule = 'cosine': must be one of \\['constant', 'linear'\\]"),
        ({"ppo": {"sde_sample_freq": 0}}, "ppo.sde_sample_freq = 0: must be -1 or > 0"),
        ({"ppo": {"net_arch": {"pi": [64]}}}, "ppo.net_arch"),
        ({"ppo": {"net_arch": [64, 0]}}, "ppo.net_arch"),
        ({"ppo": {"use_sde": 1}}, "ppo.use_sde"),
        ({"env": {"kwargs": {"params": {"plate_mass": 5.0}}}},
         r"env.kwargs.params: not an environment argument here: the robot is the robot section"),
        ({"env": {"kwargs": {"autoreset_mode": "next_step"}}}, "env.kwargs.autoreset_mode"),
    ],
)
def test_bad_config_fails_before_training_naming_it(tmp_path, sections, match):
    path = write_config(tmp_path, **sections)
    with pytest.raises(ValueError, match=match):
        train.load_config(path)


def test_config_files_read_as_yaml_1_2_numbers_and_name_the_file_they_refuse(tmp_path):
    """``3e-4`` (no dot: a string to YAML 1.1) reads as the float 0.0003 in a training config,
    a robot file and a sweep's --set; a malformed, binary, missing or folder path gives
    ValueError naming the file (and the line), not a parser's traceback."""
    from agents import sweep

    text = (ROOT / "configs" / "ppo_straight.yaml").read_text()
    assert "learning_rate: 0.0003" in text
    path = tmp_path / "exp.yaml"
    path.write_text(text.replace("learning_rate: 0.0003", "learning_rate: 3e-4"))
    assert train.load_config(path) == train.load_config(ROOT / "configs" / "ppo_straight.yaml")
    robot = (ROOT / "configs" / "robot.yaml").read_text()
    mass = RobotParams.default().plate_mass
    (tmp_path / "robot.yaml").write_text(
        re.sub(r"(?m)^plate_mass: .*$", f"plate_mass: {mass * 1e2:.6g}e-2", robot))
    assert RobotParams.from_yaml(tmp_path / "robot.yaml") == RobotParams.default()
    assert sweep.parse_set("ppo.learning_rate=1e-4,.5E3,'2e-4'")[2] == [1e-4, 500.0, 2e-4]
    saved = tmp_path / "saved.yaml"  # what a run writes reads back equal: a string that
    plain = {**train.load_config(path).to_dict(), "notes": {"tag": "1e5"}}  # looks like a
    with saved.open("w") as fh:  # number is quoted
        dump_yaml(plain, fh)
    assert "tag: '1e5'" in saved.read_text() and load_yaml("config file", saved) == plain
    (tmp_path / "bad.yaml").write_text("ppo:\n  gamma: [0.9\n")
    (tmp_path / "binary.yaml").write_bytes(b"\xff\xfe\x00")
    for name, match in (("bad.yaml", r"config file .*bad.yaml' is not valid YAML: .* line 3"),
                        ("binary.yaml", r"config file .*binary.yaml' is not UTF-8 text"),
                        ("missing.yaml", r"config file .*missing.yaml' does not exist"),
                        ("", r"config file .* is a folder, not a file")):
        with pytest.raises(ValueError, match=match):
            train.load_config(tmp_path / name)
    with pytest.raises(ValueError, match=r"robot parameter file .* is a folder, not a file"):
        RobotParams.from_yaml(tmp_path)
    with pytest.raises(ValueError, match=r"robot parameter file .*bad.yaml' is not valid YAML"):
        RobotParams.from_yaml(tmp_path / "bad.yaml")


def test_a_missing_start_model_is_refused_before_anything_is_written(tmp_path, capsys):
    path = write_config(tmp_path, train={"init_from": str(tmp_path / "none" / "model.zip")})
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exit_:
        train.main([str(path), "--out", str(out)])
    assert exit_.value.code == 2 and not out.exists()
    assert "error: train.init_from = " in capsys.readouterr().err
    with pytest.raises(ValueError, match="train.init_from"):
        train.train(train.load_config(path), out)
    assert not out.exists()


def test_typed_config_reads_writes_and_equals_the_plain_sections():
    path = ROOT / "configs" / "ppo_straight.yaml"
    config = TrainConfig.from_yaml(path)
    assert config.ppo.gamma == 0.995 and config.env.num_envs == 64 and config.train.seed == 1
    plain = config.to_dict()
    assert list(plain) == ["env", "robot", "ppo", "normalize", "finetune", "train"]
    assert train.load_config(path) == config
    assert TrainConfig.from_dict(plain) == config  # a saved config.yaml reads back equal
    plain["env"]["kwargs"]["dt"] = 0.2  # the config keeps its own copies
    assert TrainConfig.from_dict(plain).env.kwargs["dt"] == 0.2 and config.env.kwargs["dt"] == 0.1
    assert config.env.control_dt == 0.1
    more = TrainConfig.from_yaml(path, {"train": {"total_timesteps": 10}, "finetune": {"noise_beta": 1.0}})
    assert more.train.total_timesteps == 10 and more.finetune.noise_beta == 1.0


def test_sections_built_in_code_are_validated():
    assert PPOConfig(learning_rate=1).learning_rate == 1.0  # an int is taken for a float
    assert isinstance(PPOConfig(learning_rate=1).learning_rate, float)
    with pytest.raises(ConfigError, match=r"ppo.gamma = 1.5: must be in \(0, 1\]") as info:
        PPOConfig(gamma=1.5, n_steps=True)
    assert info.value.errors == ["ppo.n_steps = True: must be of type int",  # every bad key,
                                 "ppo.gamma = 1.5: must be in (0, 1]"]  # in field order
    env = EnvConfig(id="earthworm_gym/Straight-v0", num_envs=2)
    loop = TrainLoopConfig(total_timesteps=10)
    config = TrainConfig(env=env, train=loop)
    assert config.robot.config is None and config.ppo == PPOConfig()
    with pytest.raises(ValueError, match=r"ppo.batch_size = 512: must be <= n_steps \* num_envs = 256"):
        dataclasses.replace(config, ppo=PPOConfig(batch_size=512))
    by_task = dataclasses.replace(config, train=dataclasses.replace(loop, best_by="task"))
    assert best_score(by_task.train.best_by, by_task.env.id)(Evaluation(8, 1.0, 5.0, 2.0, 3.0)) == (2.0,)


@pytest.mark.parametrize("sections, match", [
    ({"env": {"id": "earthworm_gym/Straight-v0"}}, "missing required key train.total_timesteps"),
    ({"train": {"total_timesteps": 8}}, "missing required key env.id"),
    ({"env": {"id": "earthworm_gym/Straight-v0", "max_episode_steps": 0}, "train": {"total_timesteps": 8}},
     "env.max_episode_steps = 0: must be > 0 or null"),
    ({"env": {"id": "earthworm_gym/Straight-v0"}, "train": {"total_timesteps": 8}, "ppo": [64]},
     "section 'ppo' must be a mapping"),
    ({"env": {"id": "earthworm_gym/Straight-v0"}, "train": {"total_timesteps": 8},
      "ppo": {"clip_range": float("inf")}}, "ppo.clip_range = inf: must be finite"),
])
def test_missing_and_bad_keys_of_a_mapping_are_named(sections, match):
    with pytest.raises(ConfigError, match=match):
        TrainConfig.from_dict(sections)


def test_robot_config_null_is_the_package_default_and_paths_are_from_the_cwd(tmp_path, monkeypatch):
    raw = {"env": {"id": "earthworm_gym/Straight-v0", "num_envs": 2}, "train": {"total_timesteps": 8}}
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(raw))
    cfg = train.load_config(path)
    assert cfg.robot.to_dict() == {"config": None, "overrides": {}}
    assert cfg.robot.params() == RobotParams.default()
    light = {**raw, "robot": {"config": "robot.yaml", "overrides": {"plate_mass": 0.01}}}
    (tmp_path / "robot.yaml").write_text((ROOT / "configs" / "robot.yaml").read_text())
    path.write_text(yaml.safe_dump(light))
    monkeypatch.chdir(tmp_path)  # "robot.yaml" is tmp_path's
    assert train.load_config(path).robot.params() == RobotParams.default(plate_mass=0.01)
    monkeypatch.chdir(ROOT)
    with pytest.raises(ValueError, match="robot.config = 'robot.yaml': no such file"):
        train.load_config(path)


def test_command_line_rejects_bad_config_before_building_anything(tmp_path):
    path = write_config(tmp_path, ppo={"gamma": 1.5, "learning_rat": 1e-3})
    out = subprocess.run([sys.executable, "-m", "agents.train", str(path), "--out",
                          str(tmp_path / "run")], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 2
    assert "invalid config" in out.stderr
    assert "ppo.gamma = 1.5" in out.stderr and "ppo.learning_rat" in out.stderr  # all named
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("schedule", ["constant", "linear"])
def test_learning_rate_schedule(tmp_path, schedule):
    cfg = train.load_config(write_config(tmp_path, env={"num_envs": 2},
                                         ppo={"lr_schedule": schedule, "learning_rate": 1e-3,
                                              "batch_size": 64}))
    model = train.build_ppo(cfg, train.make_vec_env(cfg, 2, seed=0), 0, tmp_path)
    # SB3 calls the schedule with the fraction of training remaining, 1 -> 0
    assert model.lr_schedule(1.0) == pytest.approx(1e-3)
    assert model.lr_schedule(0.25) == pytest.approx(1e-3 if schedule == "constant" else 2.5e-4)


def test_state_dependent_exploration_reaches_ppo(tmp_path):
    cfg = train.load_config(write_config(tmp_path, env={"num_envs": 2},
                                         ppo={"use_sde": True, "sde_sample_freq": 4,
                                              "batch_size": 64, "noise_beta": 0.0}))
    model = train.build_ppo(cfg, train.make_vec_env(cfg, 2, seed=0), 0, tmp_path)
    assert model.use_sde and model.sde_sample_freq == 4
    assert model.policy.use_sde  # the policy samples its noise from the state features
    default = train.build_ppo(train.load_config(write_config(tmp_path, env={"num_envs": 2},
                                                             ppo={"batch_size": 64})),
                              train.make_vec_env(cfg, 2, seed=0), 0, tmp_path)
    assert not default.use_sde


def test_separate_actor_and_critic_networks(tmp_path):
    """``net_arch: {pi: [], vf: [64, 64]}`` gives a linear actor over the (normalised)
    observation and a 64-64 critic."""
    import torch

    cfg = train.load_config(write_config(tmp_path, env={"num_envs": 2},
                                         ppo={"net_arch": {"pi": [], "vf": [64, 64]},
                                              "batch_size": 64}))
    model = train.build_ppo(cfg, train.make_vec_env(cfg, 2, seed=0), 0, tmp_path)
    policy = model.policy
    obs_dim = model.observation_space.shape[0]
    assert not any(isinstance(m, torch.nn.Linear) for m in policy.mlp_extractor.policy_net.modules())
    assert policy.action_net.in_features == obs_dim
    critic = [m for m in policy.mlp_extractor.value_net.modules() if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in critic] == [(obs_dim, 64), (64, 64)]


def test_missing_config_file_is_named(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        train.load_config(tmp_path / "nope.yaml")


class _EpisodeLengthsVecEnv:
    """A stand-in SB3 vec env: robot i's episodes last ``lengths[i]`` steps, and every
    step of an episode rewards its robot's index (so an episode's return names it)."""

    def __init__(self, lengths):
        self.lengths = np.asarray(lengths)
        self.num_envs = len(lengths)
        self.t = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self):
        self.t[:] = 0
        return np.zeros((self.num_envs, 1))

    def step(self, action):
        self.t += 1
        dones = self.t >= self.lengths
        infos = [{"length": int(self.t[i])} for i in range(self.num_envs)]
        self.t[dones] = 0
        return np.zeros((self.num_envs, 1)), np.arange(self.num_envs, dtype=float), dones, infos


class _ZeroModel:
    def predict(self, obs, deterministic=True):
        return np.zeros((len(obs), 1)), None


@pytest.mark.parametrize("n_episodes, per_robot", [(3, [1, 1, 1]), (7, [2, 2, 3]), (2, [0, 1, 1])])
def test_training_evaluation_is_not_biased_to_short_episodes(n_episodes, per_robot):
    # robot 0 ends its episodes every 2 steps, robot 2 every 9: the first n_episodes to
    # end would all be robot 0's; SB3's evaluate_policy rule gives (n + i) // 3 per robot
    venv = _EpisodeLengthsVecEnv([2, 5, 9])
    rewards, lengths, steps = train.run_episodes(_ZeroModel(), venv, n_episodes,
                                                 lambda infos: infos[-1]["length"])
    expected_rewards = [float(i * L) for i, L in enumerate([2, 5, 9]) for _ in range(per_robot[i])]
    expected_lengths = [L for i, L in enumerate([2, 5, 9]) for _ in range(per_robot[i])]
    assert rewards == expected_rewards
    assert lengths == expected_lengths and steps == expected_lengths


@pytest.mark.parametrize("task", ["straight", "turn", "waypoint"])
def test_best_model_ordering(task):
    cfg = train.load_config(ROOT / "configs" / f"ppo_{task}.yaml")
    a = Evaluation(40000, 10.0, mean_reward=5.0, metric=0.9, mean_episode_s=20.0)
    b = Evaluation(80000, 20.0, mean_reward=4.0, metric=1.0, mean_episode_s=30.0)  # higher metric
    c = Evaluation(120000, 30.0, mean_reward=4.0, metric=1.0, mean_episode_s=25.0)  # and shorter
    by_reward = best_score("reward", cfg.env.id)
    by_task = best_score("task", cfg.env.id)
    assert max([a, b, c], key=by_reward) is a
    if task == "straight":  # speed alone: b and c tie, the first stays best
        assert by_task(b) == by_task(c) > by_task(a)
    else:  # success first, then the shorter episodes
        assert by_task(c) > by_task(b) > by_task(a)
    with pytest.raises(ValueError, match=r"best_by = 'speed': must be one of \['reward', 'task'\]"):
        best_score("speed", cfg.env.id)


def test_best_so_far_reads_the_log_with_the_configured_ordering(tmp_path):
    cfg = train.load_config(ROOT / "configs" / "ppo_waypoint.yaml")
    path = tmp_path / "evaluations.csv"
    path.write_text("timesteps,wall_s,mean_reward,success_rate,mean_episode_s\n"
                    "40000,10.0,5.2,0.9375,20.00\n"
                    "80000,20.0,5.1,1.0,18.00\n"
                    "120000,30.0,5.0,1.0,16.50\n")
    evaluations = EvaluationLog(path, train.task_metric(cfg)[0]).read()
    assert [e.timesteps for e in evaluations] == [40000, 80000, 120000]
    assert best_so_far(evaluations, best_score("task", cfg.env.id)) == (1.0, -16.5)
    assert best_so_far(evaluations, best_score("reward", cfg.env.id)) == (5.2,)
    assert best_so_far([], best_score("reward", cfg.env.id)) == (-np.inf,)


def test_resume_refuses_a_log_with_other_columns(tmp_path):
    path = write_config(
        tmp_path, env={"num_envs": 4, "max_episode_steps": 20},
        ppo={"n_steps": 32, "batch_size": 64, "n_epochs": 1},
        train={"total_timesteps": 256, "eval_every": 128, "eval_episodes": 4,
               "checkpoint_every": 128, "progress_bar": False},
    )
    cfg = train.load_config(path)
    out = train.train(cfg, tmp_path / "run")
    log = out / "evaluations.csv"
    rows = log.read_text().splitlines()
    log.write_text("\n".join(["timesteps,wall_s,mean_reward,speed_mm_s"] + rows[1:]) + "\n")
    more = train.load_config(path, {"train": {"total_timesteps": 384}})
    with pytest.raises(ValueError, match="evaluations.csv: columns"):
        train.train(more, out, resume=True)


def test_tiny_training_run_writes_everything_and_reloads(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    path = write_tiny_config(tmp_path, max_episode_steps=20, eval_episodes=4)
    cfg = train.load_config(path)
    out = train.train(cfg, tmp_path / "run")
    for name in ("final_model.zip", "final_vecnormalize.pkl", "best_model.zip",
                 "best_vecnormalize.pkl", "config.yaml", "evaluations.csv"):
        assert (out / name).is_file(), name
    assert any((out / "tb").rglob("events.out.tfevents*"))
    assert list((out / "checkpoints").glob("ppo_*_steps.zip"))
    # the copied config is the resolved one and loads back identically
    assert train.load_config(out / "config.yaml") == cfg
    rows = (out / "evaluations.csv").read_text().strip().splitlines()
    assert rows[0] == "timesteps,wall_s,mean_reward,speed_mm_s,mean_episode_s" and len(rows) == 3
    assert all(r.split(",")[-1] == "2.00" for r in rows[1:])  # 20 steps of 0.1 s
    # the saved model and statistics reload and evaluate
    venv = VecNormalize.load(str(out / "final_vecnormalize.pkl"), train.make_vec_env(cfg, 4, seed=1))
    venv.training = False
    venv.norm_reward = False
    model = PPO.load(out / "final_model.zip", device="cpu")
    rewards, speeds, steps = train.run_episodes(model, venv, 4, train.task_metric(cfg)[1])
    assert len(rewards) == 4 and np.all(np.isfinite(rewards)) and np.all(np.isfinite(speeds))
    assert steps == [20] * 4  # Straight never terminates: every episode is truncated
    np.testing.assert_allclose(venv.obs_rms.mean, VecNormalize.load(
        str(out / "final_vecnormalize.pkl"), train.make_vec_env(cfg, 1, 0)).obs_rms.mean)


# ----------------------------------------------------------------------------- fixed evaluation episodes
def _tiny_turn(tmp_path: Path, **sections) -> TrainConfig:
    """Turn-v1 (a random target heading, friction and mass every episode: episodes differ
    with their seeds) on 2 robots, 16-step episodes, rollouts of 64 steps."""
    cfg = yaml.safe_load((ROOT / "configs" / "ppo_turn.yaml").read_text())
    cfg["env"].update(num_envs=2, max_episode_steps=16)
    cfg["ppo"].update(n_steps=32, batch_size=64, n_epochs=1, net_arch=[8, 8])
    cfg["finetune"] = {"total_timesteps": 0}
    cfg["train"].update(eval_episodes=2, checkpoint_every=100_000, progress_bar=False)
    for sec, vals in sections.items():
        cfg[sec].update(vals)
    path = tmp_path / "turn.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return train.load_config(path)


def _rows(run: Path) -> list[list[str]]:
    """evaluations.csv's rows without the header, as cells."""
    return [r.split(",") for r in (run / "evaluations.csv").read_text().split()[1:]]


def test_evaluations_of_an_unchanged_policy_in_a_training_run_are_identical(tmp_path):
    """Four evaluations within the first rollout (every 16 of its 64 steps), when neither
    the weights (updated after the rollout) nor the statistics (no observation
    normalisation) have changed: every evaluation runs the same seeded episodes, so the
    four rows agree in every number but the step count and the wall clock."""
    cfg = _tiny_turn(tmp_path, normalize={"norm_obs": False},
                     train={"total_timesteps": 64, "eval_every": 16})
    rows = _rows(train.train(cfg, tmp_path / "run"))
    assert [r[0] for r in rows] == ["16", "32", "48", "64"]
    numbers = [r[2:] for r in rows]  # mean_reward, success_rate, mean_episode_s
    assert numbers == [numbers[0]] * 4


def _reevaluate(cfg: TrainConfig, model_path: Path, stats_path: Path) -> Evaluation:
    """The model and statistics evaluated as the training evaluates (its environment, its
    seeded episodes, its code path), as the log would write it (wall clock 0)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    venv = train.make_eval_env(cfg)
    venv.obs_rms = VecNormalize.load(str(stats_path), train.make_vec_env(cfg, 1, 0)).obs_rms
    model = PPO.load(model_path, device="cpu")
    rewards, metrics, steps = train.run_episodes(model, venv, cfg.train.eval_episodes,
                                                 train.task_metric(cfg)[1],
                                                 seed=train.evaluation_seed(cfg))
    venv.close()
    return Evaluation(model.num_timesteps, 0.0, float(np.mean(rewards)), float(np.mean(metrics)),
                      float(np.mean(steps)) * cfg.env.control_dt)


def test_saved_models_reproduce_their_evaluation_rows(tmp_path):
    """Every checkpoint (saved at the step of an evaluation, after it: the same weights and
    statistics) evaluated again on the training evaluation's episodes gives its row of
    evaluations.csv, the later ones too (not only the first evaluation's episodes); two
    evaluations of one model give identical numbers."""
    cfg = _tiny_turn(tmp_path, train={"total_timesteps": 128, "eval_every": 64,
                                      "checkpoint_every": 64})
    out = train.train(cfg, tmp_path / "run")
    run = RunFolder(out)
    rows = {int(r[0]): r for r in _rows(out)}
    assert sorted(rows) == [c.steps for c in run.checkpoints()] == [64, 128]
    for c in run.checkpoints():
        again = _reevaluate(cfg, c.model, c.vecnormalize)
        cells = [str(x) for x in again.cells()]
        assert cells[:1] + cells[2:] == rows[c.steps][:1] + rows[c.steps][2:], c.steps
        assert _reevaluate(cfg, c.model, c.vecnormalize) == again


def test_run_episodes_with_a_seed_seeds_the_reset(tmp_path):
    """``seed`` goes to the vec env's ``seed`` before its reset (robot i: seed + i);
    without it the robots' generators go on."""
    calls = []

    class Seeded(_EpisodeLengthsVecEnv):
        def seed(self, seed):
            calls.append(seed)

    venv = Seeded([2, 3])
    train.run_episodes(_ZeroModel(), venv, 2, lambda infos: 0.0, seed=10_007)
    train.run_episodes(_ZeroModel(), venv, 2, lambda infos: 0.0)
    assert calls == [10_007]
    cfg = _tiny_turn(tmp_path, train={"total_timesteps": 64, "seed": 7})
    assert train.evaluation_seed(cfg) == 7 + train.EVAL_SEED_OFFSET


def test_evaluation_environment_normalises_as_the_training_one(tmp_path):
    """The evaluation's VecNormalize is frozen, leaves rewards raw and normalises and
    clips observations as the config's training environment does."""
    for norm_obs, clip in ((True, 5.0), (False, 10.0)):
        cfg = _tiny_turn(tmp_path, normalize={"norm_obs": norm_obs, "clip_obs": clip},
                         train={"total_timesteps": 64, "eval_episodes": 3})
        venv = train.make_eval_env(cfg)
        assert (venv.training, venv.norm_reward, venv.norm_obs, venv.clip_obs) == (
            False, False, norm_obs, clip)
        assert venv.num_envs == 2  # min(num_envs, eval_episodes)
        venv.close()


# ----------------------------------------------------------------------------- resume and the best model
def test_resume_restores_the_best_model_of_the_rows_it_keeps(tmp_path):
    """A training stopped after an evaluation that saved a new best model (at 128) but
    before the checkpoint at that step resumes from the checkpoint at 64 and drops the
    row at 128: best_model.zip is then the best model of the rows kept (the checkpoint's
    copy), not the dropped row's."""
    from stable_baselines3 import PPO

    cfg = _tiny_turn(tmp_path, train={"total_timesteps": 128, "eval_every": 64,
                                      "checkpoint_every": 64})
    out = train.train(cfg, tmp_path / "run")
    run = RunFolder(out)
    at64, at128 = run.checkpoints()
    assert at64.has_best() and at128.has_best()
    # the stop: the evaluation at 128 saved its model as the best; no checkpoint at 128 yet
    shutil.copyfile(at128.model, run.best_model)
    shutil.copyfile(at128.vecnormalize, run.best_vecnormalize)
    for path in (at128.model, at128.vecnormalize, at128.best_model, at128.best_vecnormalize,
                 run.final_model, run.final_vecnormalize):
        path.unlink()
    # the row at 64 ranks first (best_by reward), so the rerun evaluation cannot replace it
    rows = run.evaluations.read_text().splitlines()
    cells = rows[1].split(",")
    cells[2] = "1000000.00000"
    run.evaluations.write_text("\n".join([rows[0], ",".join(cells), *rows[2:]]) + "\n")
    train.train(cfg, out, resume=True)
    assert [r[0] for r in _rows(out)] == ["64", "128"]  # the row at 128 evaluated again
    assert model_steps(run.best_model) == 64
    best = PPO.load(run.best_model, device="cpu").policy.state_dict()
    kept = PPO.load(at64.best_model, device="cpu").policy.state_dict()
    for key in kept:
        np.testing.assert_array_equal(best[key].numpy(), kept[key].numpy(), err_msg=key)
    assert run.best_vecnormalize.read_bytes() == at64.best_vecnormalize.read_bytes()


# ----------------------------------------------------------------------------- init_from
def test_init_from_names_a_missing_model(tmp_path):
    path = write_config(tmp_path, train={"init_from": str(tmp_path / "s{seed}" / "model.zip"),
                                         "seed": 3})
    cfg = train.load_config(path)
    with pytest.raises(ValueError, match=r"train.init_from = .*s3/model.zip.* does not exist"):
        cfg.train.init_model()
    with pytest.raises(ConfigError, match="train.init_from"):
        train.load_config(write_config(tmp_path, train={"init_from": "model.pkl"}))


def test_a_run_from_a_saved_model_starts_from_its_weights_and_statistics(tmp_path):
    """A run initialised from another's final model (a learning rate of 1e-20: the updates
    vanish) counts its steps from 0 and ends with the source's weights; its statistics
    continue the source's."""
    import torch
    from stable_baselines3 import PPO

    tiny = dict(env={"num_envs": 4, "max_episode_steps": 20},
                ppo={"n_steps": 32, "batch_size": 64, "n_epochs": 1, "noise_beta": 0.0},
                train={"total_timesteps": 128, "eval_every": 128, "eval_episodes": 2,
                       "checkpoint_every": 128, "progress_bar": False})
    source = train.train(train.load_config(write_config(tmp_path, **tiny)), tmp_path / "src")
    tiny["ppo"]["learning_rate"] = 1e-20
    tiny["ppo"]["lr_schedule"] = "constant"
    tiny["train"]["init_from"] = str(source / "final_model.zip")
    (tmp_path / "b").mkdir()
    out = train.train(train.load_config(write_config(tmp_path / "b", **tiny)), tmp_path / "run")
    a = PPO.load(source / "final_model.zip", device="cpu").policy.state_dict()
    b = PPO.load(out / "final_model.zip", device="cpu")
    assert b.num_timesteps == 128
    for key, value in a.items():
        assert torch.allclose(value, b.policy.state_dict()[key], rtol=0.0, atol=1e-12), key
    with open(source / "final_vecnormalize.pkl", "rb") as fa, \
            open(out / "final_vecnormalize.pkl", "rb") as fb:
        import pickle

        ca, cb = pickle.load(fa).obs_rms.count, pickle.load(fb).obs_rms.count
    assert cb > ca  # the source's statistics, updated over the new run's steps


# ----------------------------------------------------------------------------- model selection
def test_select_model_with_the_check_keeps_the_best_candidate_that_passes(tmp_path, monkeypatch):
    from agents.evaluate import evaluate_task
    from agents.evaluate.metrics import PHYSICS_DT_TOLERANCE
    from agents.select_model import SELECTED_MODEL, SELECTION_CSV, select_model

    path = write_tiny_config(tmp_path, max_episode_steps=40, eval_episodes=3)
    out = train.train(train.load_config(path), tmp_path / "run")
    result = select_model(out, physics_dt_check=True, log=lambda *a: None)
    chosen = result["chosen"]
    rows = list(csv.DictReader((out / SELECTION_CSV).open()))
    assert [r["candidate"] for r in rows] == ["ppo_128_steps.zip", "ppo_256_steps.zip",
                                              "best_model.zip"]
    # each row is agents.evaluate's quarter-step check of that model on the training
    # evaluation's episodes (reset seeds train.seed + EVAL_SEED_OFFSET .., 40 steps)
    res = evaluate_task("straight", out / "checkpoints" / "ppo_128_steps.zip", episodes=3,
                        seed=train.evaluation_seed(train.load_config(path)), search=False, check_physics_dt=True,
                        plots=False, max_episode_steps=40, log=lambda *a: None)
    chk = next(c for c in res["physics_dt_check"] if c["policy"] == "learned")
    assert float(rows[0]["headline"]) == pytest.approx(chk["factor_1"], rel=1e-5)
    assert float(rows[0]["headline_factor_4"]) == pytest.approx(chk["factor_4"], rel=1e-5)
    assert (rows[0]["ok"] == "True") == bool(chk["ok"])
    alone = evaluate_task("straight", out / "checkpoints" / "ppo_128_steps.zip", episodes=3,
                          seed=train.evaluation_seed(train.load_config(path)), search=False, check_physics_dt=True,
                          plots=False, max_episode_steps=40, baselines=False,
                          log=lambda *a: None)
    assert {r["policy"] for r in alone["rows"]} == {"learned"}  # the baselines not run
    assert alone["physics_dt_check"] == [chk]  # and the learned policy's check unchanged
    passing = [r for r in result["rows"] if r["ok"]]
    assert passing and chosen["headline"] == max(r["headline"] for r in passing)
    source = (out / "checkpoints" / chosen["candidate"] if chosen["candidate"] != "best_model.zip"
              else out / "best_model.zip")
    assert (out / SELECTED_MODEL).read_bytes() == source.read_bytes()
    # the mean rule asks the check of the mean only: the same rows, ok = the mean's verdict
    mean = select_model(out, tmp_path / "mean", physics_dt_check=True, physics_dt_rule="mean",
                        log=lambda *a: None)
    assert mean["rows"][0]["ok"] == bool(chk["ok_mean"])
    for r_mean, r_all in zip(mean["rows"], result["rows"], strict=True):
        assert r_mean.keys() == r_all.keys() and (r_mean["rule"], r_all["rule"]) == \
            ("mean", "episodes")
        for k in r_mean.keys() - {"ok", "rule"}:  # the same evaluation (NaN: no success rate)
            assert r_mean[k] == r_all[k] or (r_mean[k] != r_mean[k] and r_all[k] != r_all[k])
        assert r_mean["ok"] == (r_all["mean_change"] < PHYSICS_DT_TOLERANCE)
        assert r_mean["ok"] or not r_all["ok"]  # every candidate that passes both passes one
    with pytest.raises(ValueError, match=r"physics_dt_rule = 'median': must be one of "
                                         r"\['episodes', 'mean'\]"):
        select_model(out, tmp_path / "x", physics_dt_check=True, physics_dt_rule="median",
                     log=lambda *a: None)
    # a candidate whose mean passes and one of whose episodes does not: the mean rule keeps
    # it, the per-episode rule refuses every candidate, and no mean passing refuses the rule
    import agents.select_model as sm

    real = sm._evaluate

    def verdicts(mean_ok):
        def evaluate(task, model, *args):
            res = real(task, model, *args)
            for c in res.get("physics_dt_check") or []:
                if c["policy"] == "learned":
                    c.update(ok=False, ok_mean=mean_ok(model.name))
            return res
        return evaluate

    monkeypatch.setattr(sm, "_evaluate", verdicts(lambda name: name == "ppo_128_steps.zip"))
    only = select_model(out, tmp_path / "only", physics_dt_check=True, physics_dt_rule="mean",
                        log=lambda *a: None)
    assert only["chosen"]["candidate"] == "ppo_128_steps.zip"
    assert [r["ok"] for r in only["rows"]] == [True, False, False]
    assert {r["rule"] for r in csv.DictReader((tmp_path / "only" / SELECTION_CSV).open())} \
        == {"mean"}
    with pytest.raises(ValueError, match="on every validation episode"):
        select_model(out, tmp_path / "x", physics_dt_check=True, log=lambda *a: None)
    monkeypatch.setattr(sm, "_evaluate", verdicts(lambda name: False))
    with pytest.raises(ValueError, match="in its mean over the validation episodes"):
        select_model(out, tmp_path / "x", physics_dt_check=True, physics_dt_rule="mean",
                     log=lambda *a: None)
    monkeypatch.setattr(sm, "_evaluate", real)
    with pytest.raises(SystemExit):  # the rule alone, without the check, is refused
        sm.main([str(out), "--physics-dt-rule", "mean"])
    # a run none of whose candidates passes is refused, by name, after writing its table
    failing = {**result["rows"][0], "ok": False}
    failing = {k: v for k, v in failing.items() if k not in ("candidate", "steps")}
    monkeypatch.setattr(sm, "_check", lambda *a: dict(failing))
    with pytest.raises(ValueError, match="no candidate keeps its headline within 2 %"):
        select_model(out, out_dir=tmp_path / "none", physics_dt_check=True, log=lambda *a: None)
    assert (tmp_path / "none" / SELECTION_CSV).is_file()
    assert not (tmp_path / "none" / SELECTED_MODEL).exists()


def test_select_model_by_errors_relative_to_the_strongest_baseline(tmp_path):
    """More validation episodes than the training evaluations, and a score summing error
    metrics in units of the strongest baseline's on the same episodes."""
    from agents.evaluate import evaluate_task
    from agents.select_model import SELECTED_MODEL, SELECTION_CSV, select_model

    path = write_tiny_config(tmp_path, max_episode_steps=40, eval_episodes=2)
    out = train.train(train.load_config(path), tmp_path / "run")
    errors = ("lateral_drift_pct", "cost_of_transport")
    result = select_model(out, tmp_path / "sel", episodes=5, by_errors=errors,
                          log=lambda *a: None)
    # the baseline: agents.evaluate's rows on the same 5 episodes, the best mean speed
    res = evaluate_task("straight", out / "best_model.zip", episodes=5,
                        seed=train.evaluation_seed(train.load_config(path)), search=False, plots=False,
                        max_episode_steps=40, log=lambda *a: None)
    base = [r for r in res["rows"] if r["policy"] != "learned" and r["model"] == "dynamic"]
    best = max(base, key=lambda r: r["mean"]["speed_mm_s"])
    assert result["baseline_errors"] == {k: pytest.approx(best["mean"][k], rel=1e-12)
                                         for k in errors}
    learned = next(r for r in res["rows"] if r["policy"] == "learned")["mean"]
    row = next(r for r in result["rows"] if r["candidate"] == "best_model.zip")
    for k in errors:  # each candidate's metrics are agents.evaluate's on those episodes
        assert row[k] == pytest.approx(learned[k], rel=1e-12)
    for r in result["rows"]:
        assert r["score"] == pytest.approx(sum(r[k] / best["mean"][k] for k in errors),
                                           rel=1e-12)
    assert result["chosen"]["score"] == min(r["score"] for r in result["rows"])
    assert "headline_factor_4" not in result["chosen"]  # no quarter-step check asked for
    header = next(csv.reader((tmp_path / "sel" / SELECTION_CSV).open()))
    assert header == ["candidate", "steps", "success_rate", "headline", *errors, "score"]
    assert (tmp_path / "sel" / SELECTED_MODEL).is_file()
    assert not (out / SELECTED_MODEL).exists()  # --out, not the run folder
    # bad input is refused by name
    with pytest.raises(ValueError, match=r"by_errors \['drift'\]: not metrics of task"):
        select_model(out, tmp_path / "x", by_errors=["drift"], log=lambda *a: None)
    with pytest.raises(ValueError, match="episodes = 0: must be an integer >= 1"):
        select_model(out, tmp_path / "x", episodes=0, log=lambda *a: None)


# ----------------------------------------------------------------------------- widened observations
def test_a_policy_widened_to_more_columns_starts_as_its_source(tmp_path):
    """A source trained without the gait clock; the same network on the observation with
    the clock's two columns: the source's weights by column name, zeros on the new
    columns, so the same actions and values whatever the clock reads; the observation
    statistics carried over."""
    import pickle

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.observation_transfer import (
        calibrate_new_columns,
        column_map,
        widen_normalization,
        widen_policy,
    )

    src_dir, dst_dir = tmp_path / "src", tmp_path / "dst"
    src_dir.mkdir(), dst_dir.mkdir()
    source_run = train.train(train.load_config(write_tiny_config(src_dir, 40, 2)),
                             tmp_path / "source")
    cfg = yaml.safe_load((src_dir / "cfg.yaml").read_text())
    cfg["env"]["kwargs"]["gait_clock_period"] = 0.8
    (dst_dir / "cfg.yaml").write_text(yaml.safe_dump(cfg))
    wide_cfg = train.load_config(dst_dir / "cfg.yaml")
    narrow = train.make_vec_env(train.load_config(src_dir / "cfg.yaml"), 1, 0)
    wide = train.make_vec_env(wide_cfg, 2, 0)  # n_steps * 2 robots = the batch size
    old_names = narrow.venv.unwrapped.observation_names
    new_names = wide.venv.unwrapped.observation_names
    columns = column_map(old_names, new_names)
    assert len(new_names) == len(old_names) + 2 and [new_names[c] for c in columns] == list(old_names)
    with pytest.raises(ValueError, match=r"lacks the source's columns \['clock_sin', 'clock_cos'\]"):
        column_map(new_names, old_names)

    source = PPO.load(source_run / "best_model.zip", device="cpu")
    env = VecNormalize(wide, gamma=wide_cfg.ppo.gamma)
    with open(source_run / "best_vecnormalize.pkl", "rb") as fh:
        stats = pickle.load(fh)
    widen_normalization(stats, env, columns)
    target = train.build_ppo(wide_cfg, env, 0, tmp_path / "dst_run")
    widen_policy(source, target, columns)
    x = np.random.default_rng(0).normal(size=(16, len(new_names))).astype(np.float32)
    with torch.no_grad():
        a_new = target.policy.get_distribution(torch.as_tensor(x)).mode().numpy()
        v_new = target.policy.predict_values(torch.as_tensor(x)).numpy()
        a_old = source.policy.get_distribution(torch.as_tensor(x[:, columns])).mode().numpy()
        v_old = source.policy.predict_values(torch.as_tensor(x[:, columns])).numpy()
    np.testing.assert_allclose(a_new, a_old, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(v_new, v_old, rtol=1e-6, atol=1e-7)
    raw = np.random.default_rng(1).normal(size=(4, len(new_names)))
    np.testing.assert_allclose(env.normalize_obs(raw)[:, columns], stats.normalize_obs(raw[:, columns]),
                               rtol=1e-12)
    assert env.obs_rms.count == stats.obs_rms.count and env.ret_rms is stats.ret_rms
    # the new columns' statistics from the policy's own steps: the clock's sine and cosine
    # over five 0.8 s periods (mean 0, variance 1/2); the old columns' left as they were
    calibrate_new_columns(env, target, columns, 40)
    new = [new_names.index("clock_sin"), new_names.index("clock_cos")]
    np.testing.assert_allclose(env.obs_rms.mean[new], 0.0, atol=1e-6)
    np.testing.assert_allclose(env.obs_rms.var[new], 0.5, rtol=1e-6)
    assert np.array_equal(env.obs_rms.mean[columns], stats.obs_rms.mean)
    assert np.array_equal(env.obs_rms.var[columns], stats.obs_rms.var)

    # the same through train.init_from: the run starts from the source's statistics
    cfg["train"]["init_from"] = str(source_run / "best_model.zip")
    (dst_dir / "cfg.yaml").write_text(yaml.safe_dump(cfg))
    run = train.train(train.load_config(dst_dir / "cfg.yaml"), tmp_path / "widened")
    with open(run / "final_vecnormalize.pkl", "rb") as fh:
        after = pickle.load(fh)
    assert after.obs_rms.mean.shape == (len(new_names),)
    assert after.obs_rms.count > stats.obs_rms.count  # continued, not restarted
    assert PPO.load(run / "final_model.zip", device="cpu").observation_space.shape == (len(new_names),)
