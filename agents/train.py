"""Train a PPO gait on an earthworm_gym task (stable-baselines3, CPU).

    python -m agents.train configs/ppo_straight.yaml [--total-timesteps N] [--seed S]
                           [--out DIR] [--resume DIR]

The whole pipeline, top to bottom: read and validate the YAML config
(:class:`agents.config.TrainConfig`: unknown keys and bad values fail here, before
anything is built), build the native vector
environment (all robots advance in one Numba call) behind the SB3 adapter, wrap it in
``VecMonitor`` and ``VecNormalize`` (its gamma set to PPO's), and learn with periodic
deterministic evaluation that keeps the best model (``train.eval_episodes`` episodes on
``min(num_envs, eval_episodes)`` robots seeded from ``seed + 10000``, the same number
per robot, so that short episodes are not favoured), checkpoints with their
normalisation statistics, TensorBoard logs and a progress bar. The output folder
receives ``config.yaml`` (the resolved config), ``final_model.zip`` and
``final_vecnormalize.pkl``, ``best_model.zip`` and ``best_vecnormalize.pkl``,
``evaluations.csv`` (timesteps, wall seconds, mean reward, task metric, mean episode
length in s), ``tb/`` and ``checkpoints/``. ``--resume DIR`` continues the run in DIR from its last checkpoint.

A ``finetune`` section with ``total_timesteps > 0`` adds a second stage to the run: from
the first stage's best model and statistics (copied to ``stage1_best_model.zip`` and
``stage1_best_vecnormalize.pkl``; ``stage2_start.json`` records the step of the switch),
with the section's learning rate and exploration-noise colour (``ppo.noise_beta``,
:mod:`earthworm_gym.integrations.colored_noise`). Steps, evaluations and checkpoints run on across the
stages, and ``--resume`` finds the stage from the marker. A resumed run continues
correctly but is not bit-identical to an uninterrupted one: a checkpoint does not keep
the random generators' states.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import shutil
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from agents.config import TrainConfig
from agents.tasks import task_for_env_id
from earthworm_gym import RobotParams
from earthworm_gym.integrations.sb3 import SB3VecEnvAdapter

if TYPE_CHECKING:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecEnv

__all__ = ["STAGE2_MARKER", "as_config", "build_ppo", "load_config", "main", "make_vec_env",
           "robot_params", "run_episodes", "task_metric", "train"]

#: marker file of a run's second stage: {"steps": the step count when it started}
STAGE2_MARKER = "stage2_start.json"
#: what the pipeline takes as a config: a :class:`TrainConfig`, or plain sections as
#: :func:`load_config` returns them (validated into a ``TrainConfig`` first)
ConfigLike = TrainConfig | Mapping[str, Any]
#: a task metric: function of one episode's info dicts, in step order, to a float
Metric = Callable[[Sequence[dict]], float]


def load_config(path: str | Path, overrides: Mapping[str, Mapping[str, Any]] | None = None
                ) -> dict[str, dict[str, Any]]:
    """Read, complete with defaults and validate a training config: plain sections
    (section -> key -> value, every key given), ``TrainConfig.from_yaml(path,
    overrides).to_dict()``.

    Raises ``ValueError`` naming every unknown section or key, every missing required
    key and every bad value (with the allowed range), before anything is built.
    """
    return TrainConfig.from_yaml(path, overrides).to_dict()


def as_config(cfg: ConfigLike) -> TrainConfig:
    """``cfg`` itself if it is a :class:`TrainConfig`, else the validated config of its
    sections (``ValueError`` as :meth:`TrainConfig.from_dict`)."""
    return cfg if isinstance(cfg, TrainConfig) else TrainConfig.from_dict(cfg)


def robot_params(cfg: ConfigLike) -> RobotParams:
    """The config's robot: ``robot.config`` (None: the package defaults) with ``robot.overrides``."""
    return as_config(cfg).robot.params()


def make_vec_env(cfg: ConfigLike, num_envs: int, seed: int) -> SB3VecEnvAdapter:
    """The native vector environment of the config, ``num_envs`` robots, behind the SB3
    adapter; its next reset seeds robot i with ``seed + i``."""
    config = as_config(cfg)
    adapter = SB3VecEnvAdapter(config.env.make_vector_env(num_envs, config.robot.params()))
    adapter.seed(seed)
    return adapter


def task_metric(cfg: ConfigLike) -> tuple[str, Metric]:
    """(name, function of an episode's list of info dicts) of the task's training metric
    (``agents.tasks``: speed in mm/s on Straight, success on Turn and Waypoint)."""
    config = as_config(cfg)
    name, metric = task_for_env_id(config.env.id).training_metric
    dt = config.env.control_dt
    return name, lambda infos: metric(infos, dt)


def build_ppo(cfg: ConfigLike, env: VecEnv, seed: int, out: Path) -> PPO:
    """A new PPO of the ``ppo`` section on ``env``, seeded with ``seed``, logging to ``out/tb``."""
    import torch
    from stable_baselines3 import PPO

    p = as_config(cfg).ppo
    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[p.activation]
    lr0 = p.learning_rate
    # "linear": SB3's progress_remaining runs from 1 to 0 over total_timesteps (rl-zoo's lin_)
    lr = lr0 if p.lr_schedule == "constant" else (lambda remaining: lr0 * remaining)
    policy: Any = "MlpPolicy"
    policy_kwargs = {"net_arch": copy.deepcopy(p.net_arch), "log_std_init": p.log_std_init,
                     "activation_fn": act}
    if p.noise_beta > 0.0:
        from earthworm_gym.integrations.colored_noise import ColoredNoisePolicy

        policy = ColoredNoisePolicy
        policy_kwargs.update(noise_beta=p.noise_beta, noise_steps=p.noise_steps,
                             noise_seed=seed)
    return PPO(
        policy, env, learning_rate=lr, n_steps=p.n_steps,
        batch_size=p.batch_size, n_epochs=p.n_epochs, gamma=p.gamma,
        gae_lambda=p.gae_lambda, clip_range=p.clip_range, ent_coef=p.ent_coef,
        vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm, target_kl=p.target_kl,
        use_sde=p.use_sde, sde_sample_freq=p.sde_sample_freq, policy_kwargs=policy_kwargs,
        tensorboard_log=str(out / "tb"), seed=seed, device="cpu", verbose=0,
    )


def make_callbacks(config: TrainConfig, out: Path, eval_env: VecEnv, start_wall: float,
                   wall_offset: float) -> BaseCallback:
    """Periodic evaluation (keeps the best model + statistics, logs evaluations.csv) and
    checkpoints. ``start_wall``: ``time.perf_counter()`` at the start of this process's
    training; ``wall_offset``: the wall seconds of the run before it (s)."""
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import sync_envs_normalization

    metric_name, metric = task_metric(config)
    t = config.train
    n_envs = config.env.num_envs
    dt = config.env.control_dt
    score = _best_score(config)

    class TaskEval(BaseCallback):
        """Deterministic evaluation on a separate vector env every ``eval_every`` steps."""

        def __init__(self) -> None:
            super().__init__()
            self.best: tuple[float, ...] = (-np.inf,)
            self.csv = out / "evaluations.csv"
            self.next_eval = 0

        def _on_training_start(self) -> None:
            self.next_eval = self.num_timesteps + t.eval_every
            header = ["timesteps", "wall_s", "mean_reward", metric_name, "mean_episode_s"]
            if not self.csv.exists():
                with self.csv.open("w", newline="") as fh:
                    csv.writer(fh).writerow(header)
            self.best = _best_so_far(self.csv, header, score)

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += t.eval_every
                self.evaluate()
            return True

        def evaluate(self) -> None:
            sync_envs_normalization(self.training_env, eval_env)
            rewards, metrics, steps = run_episodes(self.model, eval_env, t.eval_episodes, metric)
            mean_r, mean_m = float(np.mean(rewards)), float(np.mean(metrics))
            mean_s = float(np.mean(steps)) * dt
            wall = wall_offset + time.perf_counter() - start_wall
            with self.csv.open("a", newline="") as fh:
                csv.writer(fh).writerow([self.num_timesteps, f"{wall:.1f}", f"{mean_r:.5f}",
                                         f"{mean_m:.5f}", f"{mean_s:.2f}"])
            self.logger.record("eval/mean_reward", mean_r)
            self.logger.record(f"eval/{metric_name}", mean_m)
            self.logger.record("eval/mean_episode_s", mean_s)
            current = score({"mean_reward": mean_r, metric_name: mean_m, "mean_episode_s": mean_s})
            if current > self.best:
                self.best = current
                self.model.save(out / "best_model.zip")
                self.training_env.save(str(out / "best_vecnormalize.pkl"))

    ckpt = CheckpointCallback(max(t.checkpoint_every // n_envs, 1), str(out / "checkpoints"),
                              name_prefix="ppo", save_vecnormalize=True)
    return CallbackList([TaskEval(), ckpt])


#: an evaluation's rank: function of its means (a mapping with evaluations.csv's column
#: names; numbers or the logged strings) to a tuple, larger is better
Score = Callable[[Mapping[str, Any]], tuple[float, ...]]


def _best_score(cfg: ConfigLike) -> Score:
    """The ordering of ``train.best_by``."""
    config = as_config(cfg)
    if config.train.best_by == "reward":
        return lambda row: (float(row["mean_reward"]),)
    spec = task_for_env_id(config.env.id)
    name = spec.training_metric[0]
    if not spec.rank_by_episode_length:
        return lambda row: (float(row[name]),)
    # success first, then the shorter episodes (a success ends its episode)
    return lambda row: (float(row[name]), -float(row["mean_episode_s"]))


def _best_so_far(path: Path, header: list[str], score: Score) -> tuple[float, ...]:
    """The best ``score`` of the rows logged in ``path``, whose columns must be ``header``."""
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    if reader.fieldnames != header:  # a run begun by an older train.py, or another task's log
        raise ValueError(f"{path}: columns {reader.fieldnames}, expected {header}; resume "
                         "runs with the train.py version that began them")
    return max((score(r) for r in rows), default=(-np.inf,))


def run_episodes(model: Any, venv: Any, n_episodes: int, metric: Metric
                 ) -> tuple[list[float], list[float], list[int]]:
    """Run ``n_episodes`` deterministic episodes on an SB3 vec env of n robots.

    Robot i contributes exactly ``(n_episodes + i) // n`` episodes (SB3's
    ``evaluate_policy`` rule), its first ones after the reset. Taking the first
    ``n_episodes`` episodes to end from any robot instead would favour short episodes:
    on Turn and Waypoint, where success ends an episode early, a robot that succeeds
    quickly would contribute a second success before a failing robot's episode ends.
    Returns (undiscounted original rewards, ``metric`` values, lengths in steps), robot
    by robot. ``model`` has SB3's ``predict``, ``venv`` is an SB3 vec env.
    """
    obs = venv.reset()
    n = venv.num_envs
    targets = np.array([(n_episodes + i) // n for i in range(n)])
    counts = np.zeros(n, dtype=np.int64)
    ep_rew = np.zeros(n)
    ep_infos: list[list[dict]] = [[] for _ in range(n)]
    rewards: list[list[float]] = [[] for _ in range(n)]
    metrics: list[list[float]] = [[] for _ in range(n)]
    lengths: list[list[int]] = [[] for _ in range(n)]
    while (counts < targets).any():
        action, _ = model.predict(obs, deterministic=True)
        obs, rew, dones, infos = venv.step(action)
        ep_rew += venv.get_original_reward() if hasattr(venv, "get_original_reward") else rew
        for i in range(n):
            if counts[i] >= targets[i]:  # this robot's episodes are all recorded
                continue
            ep_infos[i].append(infos[i])
            if dones[i]:
                rewards[i].append(float(ep_rew[i]))
                metrics[i].append(metric(ep_infos[i]))
                lengths[i].append(len(ep_infos[i]))
                counts[i] += 1
                ep_rew[i] = 0.0
                ep_infos[i] = []
    return ([r for row in rewards for r in row], [m for row in metrics for m in row],
            [L for row in lengths for L in row])


def _finetune_model(config: TrainConfig, out: Path, env: VecEnv, seed: int, source: Path) -> PPO:
    """The second stage's PPO: ``source`` (the first stage's best model, or a checkpoint
    of the second stage) with the ``finetune`` section's learning rate and noise.

    Everything else -- weights, learned log-std, optimiser state, the other PPO
    hyperparameters -- carries over; the random generators are re-seeded from ``seed``.
    """
    from stable_baselines3 import PPO

    f = config.finetune
    lr0 = f.learning_rate
    # SB3's progress_remaining runs over the whole run (both stages): "linear" decays from
    # lr0 at the start of this stage to 0 at its end
    share = (config.train.total_timesteps + f.total_timesteps) / max(f.total_timesteps, 1)
    lr = lr0 if f.lr_schedule == "constant" else (
        lambda remaining: lr0 * min(1.0, remaining * share))
    model = PPO.load(source, env=env, device="cpu",
                     custom_objects={"learning_rate": lr}, tensorboard_log=str(out / "tb"))
    if hasattr(model.policy, "set_noise_beta"):  # a coloured-noise policy: its new colour
        model.policy.set_noise_beta(f.noise_beta)
        model.policy_kwargs["noise_beta"] = f.noise_beta  # what a saved model rebuilds
    # (finetune.noise_beta > 0 with a white first stage is refused by TrainConfig)
    model.set_random_seed(seed)
    return model


def train(cfg: ConfigLike, out: Path, resume: bool = False) -> Path:
    """Train as configured, writing everything to ``out``; returns ``out``.

    With ``finetune.total_timesteps > 0`` a second stage follows the first in the same
    folder: it starts from the first stage's ``best_model.zip`` and
    ``best_vecnormalize.pkl`` and trains ``finetune.total_timesteps`` more steps with
    the ``finetune`` learning rate and noise; step counts, evaluations, checkpoints and
    the best model continue across the stages. ``resume``: continue the run in ``out``
    from its last checkpoint.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    config = as_config(cfg)
    t = config.train
    torch.set_num_threads(t.torch_threads)
    if t.physics_threads is not None:
        import numba

        numba.set_num_threads(min(t.physics_threads, numba.config.NUMBA_NUM_THREADS))
    out.mkdir(parents=True, exist_ok=True)
    seed = t.seed
    env = VecMonitor(make_vec_env(config, config.env.num_envs, seed))
    # one episode per evaluation robot up to num_envs robots (batched), more per robot beyond
    n_eval = min(config.env.num_envs, t.eval_episodes)
    eval_env = VecNormalize(VecMonitor(make_vec_env(config, n_eval, seed + 10_000)),
                            training=False, norm_reward=False, gamma=config.ppo.gamma)
    wall_offset = 0.0
    last = None  # the checkpoint resumed from
    if resume:
        ckpts = sorted((out / "checkpoints").glob("ppo_*_steps.zip"),
                       key=lambda p: int(p.stem.split("_")[1]))
        if not ckpts:
            raise ValueError(f"--resume {str(out)!r}: no checkpoint in {str(out / 'checkpoints')!r}")
        last = ckpts[-1]
        steps = last.stem.split("_")[1]
        env = VecNormalize.load(str(out / "checkpoints" / f"ppo_vecnormalize_{steps}_steps.pkl"), env)
        model = PPO.load(last, env=env, device="cpu",
                         tensorboard_log=str(out / "tb"))
        wall_offset = _last_wall(out / "evaluations.csv")
        print(f"resuming from {last} ({steps} steps)")
    else:
        n = config.normalize
        env = VecNormalize(env, norm_obs=n.norm_obs, norm_reward=n.norm_reward,
                           clip_obs=n.clip_obs, gamma=config.ppo.gamma)
        model = build_ppo(config, env, seed, out)
        with (out / "config.yaml").open("w") as fh:
            yaml.safe_dump(config.to_dict(), fh, sort_keys=False)
        (out / "evaluations.csv").unlink(missing_ok=True)
    start = time.perf_counter()
    stage1 = t.total_timesteps
    total = stage1 + config.finetune.total_timesteps
    # The switch to the second stage writes STAGE2_MARKER (its first step) beside copies
    # of the first stage's best model and statistics, so that a resume knows the stage
    # whatever the step count (a stage-1 rollout can end past stage1) and restarts the
    # second stage from the same model even if its evaluations replaced best_model.zip.
    marker = out / STAGE2_MARKER
    stage2_start = json.loads(marker.read_text())["steps"] if resume and marker.is_file() else None
    if resume:
        _trim_evaluations(out / "evaluations.csv", model.num_timesteps)
        if hasattr(model.policy, "reseed_noise"):  # do not replay the run's first noise
            model.policy.reseed_noise(model.num_timesteps)
    if stage2_start is None and model.num_timesteps < stage1:
        callbacks = make_callbacks(config, out, eval_env, start, wall_offset)
        model.learn(total_timesteps=stage1 - (model.num_timesteps if resume else 0),
                    callback=callbacks, progress_bar=t.progress_bar,
                    reset_num_timesteps=not resume, tb_log_name="ppo")
    if model.num_timesteps < total:
        if stage2_start is not None and model.num_timesteps > stage2_start:
            model = _finetune_model(config, out, env, seed + 1, source=last)  # a stage-2 checkpoint
            if hasattr(model.policy, "reseed_noise"):
                model.policy.reseed_noise(model.num_timesteps)
        else:  # switch: from the first stage's best model and statistics
            if stage2_start is None:
                if not (out / "best_model.zip").exists():
                    model.save(out / "best_model.zip")
                    env.save(str(out / "best_vecnormalize.pkl"))
                shutil.copyfile(out / "best_model.zip", out / "stage1_best_model.zip")
                shutil.copyfile(out / "best_vecnormalize.pkl", out / "stage1_best_vecnormalize.pkl")
                stage2_start = model.num_timesteps
                marker.write_text(json.dumps({"steps": stage2_start}))
            else:  # resumed before the second stage's first checkpoint: start it again
                _trim_evaluations(out / "evaluations.csv", stage2_start)
                shutil.copyfile(out / "stage1_best_model.zip", out / "best_model.zip")
                shutil.copyfile(out / "stage1_best_vecnormalize.pkl", out / "best_vecnormalize.pkl")
            env = VecNormalize.load(str(out / "stage1_best_vecnormalize.pkl"), env.venv)
            model = _finetune_model(config, out, env, seed + 1, source=out / "stage1_best_model.zip")
            model.num_timesteps = stage2_start  # the step count runs on across the stages
        print(f"fine-tuning from {model.num_timesteps} steps: learning rate "
              f"{config.finetune.learning_rate:g} ({config.finetune.lr_schedule}), "
              f"noise beta {config.finetune.noise_beta:g}")
        callbacks = make_callbacks(config, out, eval_env, start, wall_offset)
        model.learn(total_timesteps=total - model.num_timesteps, callback=callbacks,
                    progress_bar=t.progress_bar, reset_num_timesteps=False,
                    tb_log_name="ppo")
    model.save(out / "final_model.zip")
    env.save(str(out / "final_vecnormalize.pkl"))
    if not (out / "best_model.zip").exists():
        model.save(out / "best_model.zip")
        env.save(str(out / "best_vecnormalize.pkl"))
    print(f"trained {model.num_timesteps} steps in {time.perf_counter() - start:.0f} s -> {out}")
    env.close()
    eval_env.close()
    return out


def _trim_evaluations(path: Path, steps: int) -> None:
    """Drop the evaluation rows logged after ``steps`` (a resume re-runs those steps)."""
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    kept = lines[:1] + [ln for ln in lines[1:] if int(ln.split(",", 1)[0]) <= steps]
    path.write_text("".join(kept))


def _last_wall(path: Path) -> float:
    """The wall seconds of the last evaluation logged in ``path`` (0 without one)."""
    if not path.exists():
        return 0.0
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    return float(rows[-1]["wall_s"]) if rows else 0.0


def main(argv: list[str] | None = None) -> None:
    """The command line: ``python -m agents.train CONFIG [options]`` (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("config", nargs="?", type=Path, help="YAML config (configs/ppo_*.yaml)")
    ap.add_argument("--total-timesteps", type=int)
    ap.add_argument("--seed", type=int)
    ap.add_argument("--out", type=Path, help="output folder (default runs/<config name>_s<seed>)")
    ap.add_argument("--resume", type=Path, help="continue the run in this folder")
    args = ap.parse_args(argv)
    overrides: dict[str, dict[str, Any]] = {"train": {}}  # the options given
    if args.total_timesteps is not None:
        overrides["train"]["total_timesteps"] = args.total_timesteps
    if args.seed is not None:
        overrides["train"]["seed"] = args.seed
    try:
        if args.resume is not None:
            config = TrainConfig.from_yaml(args.resume / "config.yaml", overrides)
            out = args.resume
        else:
            if args.config is None:
                ap.error("a config file (or --resume DIR) is required")
            config = TrainConfig.from_yaml(args.config, overrides)
            out = args.out or Path("runs") / f"{args.config.stem}_s{config.train.seed}"
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    train(config, out, resume=args.resume is not None)


if __name__ == "__main__":
    main()
