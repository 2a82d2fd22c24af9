"""Train a PPO gait on an earthworm_gym task (stable-baselines3, CPU).

    python -m agents.train configs/ppo_straight.yaml [--total-timesteps N] [--seed S]
                           [--out DIR] [--resume DIR]

The pipeline: read and validate the YAML config (:func:`load_config`, a
:class:`agents.config.TrainConfig`: unknown keys and bad values fail here, before anything
is built), build the native vector environment (all robots advance in one Numba call)
behind the SB3 adapter, wrap it in ``VecMonitor`` and ``VecNormalize`` (its gamma set to
PPO's), and learn with periodic deterministic evaluation that keeps the best model,
checkpoints with their normalisation statistics, TensorBoard logs and a progress bar.
The output folder is a run folder (:mod:`agents.run_folder`: ``config.yaml``,
``evaluations.csv``, ``best_model.zip`` and ``best_vecnormalize.pkl``, ``final_model.zip``
and ``final_vecnormalize.pkl``, ``checkpoints/``, ``tb/``). ``--resume DIR`` continues the
run in DIR from its last checkpoint.

Evaluation. Every ``train.eval_every`` steps the policy runs ``train.eval_episodes``
deterministic episodes on ``min(num_envs, eval_episodes)`` robots of a separate vector
environment (the training one's arguments), the same number per robot, so that short
episodes are not favoured (:func:`run_episodes`). Every evaluation runs the SAME episodes:
its reset is seeded with :func:`evaluation_seed` (``train.seed + 10000``), robot i
starting its first episode with seed ``S + i``, as ``agents.evaluate`` seeds its episodes
``S .. S + K - 1`` (one reset of the vector environment seeded S); a robot's further
episodes follow from its generator. Two evaluations of the same policy therefore give the
same numbers, and the best model is the best policy, not the one that met the easiest
episodes. The observations are normalised with the training environment's statistics at
that moment, frozen (``training=False``; rewards unnormalised), as SB3's ``EvalCallback``
does. A checkpoint keeps a copy of the best model at its step, which a resume restores with
the evaluation rows up to that step (:meth:`agents.run_folder.RunFolder.restore_best`).

A ``finetune`` section with ``total_timesteps > 0`` makes the training two runs
(:func:`stages`): the first stage, an ordinary run in ``DIR/stage1/``, then the run in
``DIR`` initialised from the first stage's best model and statistics, with the section's
learning rate and exploration-noise colour (``ppo.noise_beta``,
:mod:`earthworm_gym.integrations.colored_noise`); its step count and evaluation log
continue the first stage's, so that ``DIR/evaluations.csv`` covers the whole training and
``DIR/best_model.zip`` is the best of both; both stages are evaluated on the same
episodes. Each run resumes as a single run does. A resumed run continues correctly but is
not bit-identical to an uninterrupted one: a checkpoint does not keep the random
generators' states.

Exploration noise across restarts. A run that starts at step N > 0 (a resume from a
checkpoint at N, or the fine-tuning run after a first stage that ended at N) does not
restart its exploration noise: coloured noise (``ppo.noise_beta > 0``) continues the
training's stream keyed by the step count, its generator seeded ``(train.seed, N)``
(:meth:`~earthworm_gym.integrations.colored_noise.ColoredNoisePolicy.reseed_noise`; the
first stage starts from ``train.seed``), so the fine-tuning run's first noise is not a
replay of the first stage's; SB3's white noise (torch's generator) is seeded with the
run's seed (``train.seed + 1`` for the fine-tuning run).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from agents.config import TrainConfig, TrainLoopConfig
from agents.run_folder import Evaluation, RunFolder, best_score, best_so_far, model_steps
from agents.tasks import task_for_env_id
from earthworm_gym.integrations.sb3 import SB3VecEnvAdapter
from earthworm_gym.yaml_files import dump_yaml

if TYPE_CHECKING:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecEnv

__all__ = ["EVAL_SEED_OFFSET", "Stage", "build_ppo", "evaluation_seed", "load_config", "main",
           "make_callbacks", "make_eval_env", "make_vec_env", "run_episodes", "stages",
           "task_metric", "train"]

#: a task metric: function of one episode's info dicts, in step order, to a float
Metric = Callable[[Sequence[dict]], float]

#: the training evaluation's reset seed is ``train.seed + EVAL_SEED_OFFSET``
#: (:func:`evaluation_seed`): its robots' seeds ``train.seed + EVAL_SEED_OFFSET + i`` are
#: not the training robots' (``train.seed + i``, i < ``num_envs`` <= EVAL_SEED_OFFSET) nor,
#: for ``train.seed`` >= 0, ``agents.evaluate``'s default episodes' (``0 .. K - 1``,
#: K <= EVAL_SEED_OFFSET)
EVAL_SEED_OFFSET = 10_000


def load_config(path: str | Path, overrides: Mapping[str, Mapping[str, Any]] | None = None
                ) -> TrainConfig:
    """Read, complete with defaults and validate a training config (``overrides``: section
    -> key -> value replacing keys of the file), nothing built.

    Raises ``ValueError`` naming every unknown section or key, every missing required
    key and every bad value (with the allowed range).
    """
    return TrainConfig.from_yaml(path, overrides)


def make_vec_env(config: TrainConfig, num_envs: int, seed: int) -> SB3VecEnvAdapter:
    """The native vector environment of the config, ``num_envs`` robots, behind the SB3
    adapter; its next reset seeds robot i with ``seed + i``."""
    adapter = SB3VecEnvAdapter(config.env.make_vector_env(num_envs, config.robot.params()))
    adapter.seed(seed)
    return adapter


def evaluation_seed(config: TrainConfig) -> int:
    """The reset seed S of every training evaluation of ``config``: ``train.seed +``
    :data:`EVAL_SEED_OFFSET`. Robot i of the evaluation environment starts its first
    episode with seed ``S + i`` (the environments' and SB3's rule for one seed, by which
    ``agents.evaluate`` seeds its episodes ``S .. S + K - 1``). The same for both stages of
    a fine-tuned training, so that its evaluation log compares like with like."""
    return config.train.seed + EVAL_SEED_OFFSET


def make_eval_env(config: TrainConfig) -> VecEnv:
    """The training evaluation's vector environment: ``min(num_envs, eval_episodes)``
    robots of the config's environment (one episode per robot up to ``num_envs`` robots,
    batched; more per robot beyond), in ``VecMonitor`` and a frozen ``VecNormalize``
    (``training=False``, rewards unnormalised; observations normalised and clipped as the
    training environment's, ``normalize.norm_obs`` and ``normalize.clip_obs``) whose
    statistics each evaluation takes from the training environment."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    n = config.normalize
    n_eval = min(config.env.num_envs, config.train.eval_episodes)
    return VecNormalize(VecMonitor(make_vec_env(config, n_eval, evaluation_seed(config))),
                        training=False, norm_obs=n.norm_obs, norm_reward=False,
                        clip_obs=n.clip_obs, gamma=config.ppo.gamma)


def task_metric(config: TrainConfig) -> tuple[str, Metric]:
    """(name, function of an episode's list of info dicts) of the task's training metric
    (``agents.tasks``: speed in mm/s on Straight, success on Turn and Waypoint)."""
    name, metric = task_for_env_id(config.env.id).training_metric
    dt = config.env.control_dt
    return name, lambda infos: metric(infos, dt)


def build_ppo(config: TrainConfig, env: VecEnv, seed: int, out: Path) -> PPO:
    """A new PPO of the ``ppo`` section on ``env``, seeded with ``seed``, logging to ``out/tb``."""
    import torch
    from stable_baselines3 import PPO

    p = config.ppo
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
    if p.mirror_symmetric:  # (TrainConfig: with coloured noise)
        from earthworm_gym.integrations.mirror import MirrorSymmetricPolicy

        robots = _robots(env)
        _check_mirror_symmetric_episodes(config, robots)
        obs_perm, obs_sign = robots.observation_mirror()
        policy = MirrorSymmetricPolicy
        policy_kwargs.update(obs_mirror_perm=obs_perm.tolist(), obs_mirror_sign=obs_sign.tolist(),
                             action_mirror_perm=robots.action_mirror().tolist())
    return PPO(
        policy, env, learning_rate=lr, n_steps=p.n_steps,
        batch_size=p.batch_size, n_epochs=p.n_epochs, gamma=p.gamma,
        gae_lambda=p.gae_lambda, clip_range=p.clip_range, ent_coef=p.ent_coef,
        vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm, target_kl=p.target_kl,
        use_sde=p.use_sde, sde_sample_freq=p.sde_sample_freq, policy_kwargs=policy_kwargs,
        tensorboard_log=str(out / "tb"), seed=seed, device="cpu", verbose=0,
    )


def make_callbacks(config: TrainConfig, run: RunFolder, eval_env: VecEnv, start_wall: float,
                   wall_offset: float) -> BaseCallback:
    """Periodic evaluation on ``eval_env`` (:func:`make_eval_env`; logs ``run``'s
    evaluations.csv, keeps its best model and statistics) and checkpoints, each with a copy
    of the best model so far (:meth:`~agents.run_folder.RunFolder.keep_best`).
    ``start_wall``: ``time.perf_counter()`` at the start of this process's training;
    ``wall_offset``: the wall seconds of the run before it (s).

    Every evaluation resets ``eval_env`` with :func:`evaluation_seed`, so that it runs the
    same episodes; the evaluation callback is the first of the returned ``CallbackList``
    (an evaluation and a checkpoint at the same step: the checkpoint's best copy includes
    the evaluation)."""
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import sync_envs_normalization

    metric_name, metric = task_metric(config)
    t = config.train
    dt = config.env.control_dt
    score = best_score(t.best_by, config.env.id)
    log = run.log(metric_name)
    seed = evaluation_seed(config)

    class TaskEval(BaseCallback):
        """Deterministic evaluation on a separate vector env every ``eval_every`` steps,
        on the same seeded episodes every time."""

        def __init__(self) -> None:
            super().__init__()
            self.best: tuple[float, ...] = (-np.inf,)
            self.next_eval = 0

        def _on_training_start(self) -> None:
            self.next_eval = self.num_timesteps + t.eval_every
            log.start()
            # the logged rows' best, whose model best_model.zip is (a resume restores it);
            # without a best model the next evaluation saves one
            self.best = best_so_far(log.read(), score) if run.best_model.is_file() else (-np.inf,)

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += t.eval_every
                self.evaluate()
            return True

        def evaluate(self) -> None:
            """Evaluate the current policy with the training environment's current
            statistics on the fixed episodes; log the row; save a new best model."""
            sync_envs_normalization(self.training_env, eval_env)
            rewards, metrics, steps = run_episodes(self.model, eval_env, t.eval_episodes, metric,
                                                   seed=seed)
            e = Evaluation(self.num_timesteps, wall_offset + time.perf_counter() - start_wall,
                           float(np.mean(rewards)), float(np.mean(metrics)),
                           float(np.mean(steps)) * dt)
            log.append(e)
            self.logger.record("eval/mean_reward", e.mean_reward)
            self.logger.record(f"eval/{metric_name}", e.metric)
            self.logger.record("eval/mean_episode_s", e.mean_episode_s)
            current = score(e)  # the unrounded means (the log's rows are rounded)
            if current > self.best:
                self.best = current
                run.save(self.model, self.training_env, best=True)

    class Checkpoints(CheckpointCallback):
        """SB3's checkpoints (``ppo_<N>_steps.zip``, ``ppo_vecnormalize_<N>_steps.pkl``),
        each with a copy of the best model so far (``run.checkpoint(N)``)."""

        def _on_step(self) -> bool:
            saving = self.n_calls % self.save_freq == 0
            result = super()._on_step()
            if saving:
                run.keep_best(self.num_timesteps)
            return result

    ckpt = Checkpoints(max(t.checkpoint_every // config.env.num_envs, 1),
                       str(run.checkpoint_dir), name_prefix="ppo", save_vecnormalize=True)
    return CallbackList([TaskEval(), ckpt])


def run_episodes(model: Any, venv: Any, n_episodes: int, metric: Metric,
                 seed: int | None = None) -> tuple[list[float], list[float], list[int]]:
    """Run ``n_episodes`` deterministic episodes on an SB3 vec env of n robots.

    ``seed``: the reset's seed (robot i's first episode seeded ``seed + i``, SB3's
    ``VecEnv.seed``), so that every call runs the same episodes; None: the robots'
    generators go on from where they are (new episodes every call).

    Robot i contributes exactly ``(n_episodes + i) // n`` episodes (SB3's
    ``evaluate_policy`` rule), its first ones after the reset. Taking the first
    ``n_episodes`` episodes to end from any robot instead would favour short episodes:
    on Turn and Waypoint, where success ends an episode early, a robot that succeeds
    quickly would contribute a second success before a failing robot's episode ends.
    Returns (undiscounted original rewards, ``metric`` values, lengths in steps), robot
    by robot. ``model`` has SB3's ``predict``, ``venv`` is an SB3 vec env.
    """
    if seed is not None:
        venv.seed(seed)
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


# ----------------------------------------------------------------------------- runs
@dataclasses.dataclass(frozen=True)
class Stage:
    """One run of a training.

    Attributes
    ----------
    run : its folder. config : its config (saved as its ``config.yaml``).
    end : the step count it trains to (counted from the start of the training).
    steps : its own share of ``end`` (the steps its learning-rate schedule spans).
    seed : the seed of its PPO's generators (a coloured-noise policy keeps the first
        stage's noise seed, its generator keyed to the step count a later run starts at:
        the module docstring).
    learning_rate, lr_schedule, noise_beta : its PPO's (``ppo`` or ``finetune`` section).
    init_from : the finished run whose best model and statistics it starts from, whose
        step count and evaluation log it continues (None: a new PPO at step 0).
    """

    run: RunFolder
    config: TrainConfig
    end: int
    steps: int
    seed: int
    learning_rate: float
    lr_schedule: str
    noise_beta: float
    init_from: RunFolder | None = None

    def schedule(self) -> float | Callable[[float], float]:
        """The learning rate as SB3 takes it: a constant, or of ``progress_remaining``
        (1 -> 0 over the whole training), falling linearly from ``learning_rate`` at the
        start of this run's ``steps`` to 0 at ``end``."""
        lr0 = self.learning_rate
        if self.lr_schedule == "constant":
            return lr0
        share = self.end / max(self.steps, 1)
        return lambda remaining: lr0 * min(1.0, remaining * share)


def stages(config: TrainConfig, out: Path) -> list[Stage]:
    """The runs a training of ``config`` in ``out`` makes, in order: one run in ``out``;
    with a ``finetune`` stage, the first stage in ``out/stage1`` (the config without it),
    then the run in ``out`` initialised from it (seed ``train.seed + 1``)."""
    t, p, f = config.train, config.ppo, config.finetune
    run = RunFolder(Path(out))
    if f.total_timesteps == 0:
        return [Stage(run, config, t.total_timesteps, t.total_timesteps, t.seed,
                      p.learning_rate, p.lr_schedule, p.noise_beta)]
    first = dataclasses.replace(config, finetune=dataclasses.replace(f, total_timesteps=0))
    return [Stage(run.first_stage, first, t.total_timesteps, t.total_timesteps, t.seed,
                  p.learning_rate, p.lr_schedule, p.noise_beta),
            Stage(run, config, t.total_timesteps + f.total_timesteps, f.total_timesteps,
                  t.seed + 1, f.learning_rate, f.lr_schedule, f.noise_beta, run.first_stage)]


def _load_ppo(stage: Stage, source: Path, env: VecEnv) -> PPO:
    """``stage``'s PPO from the zip ``source`` (a checkpoint, or the best model of the run
    it starts from) on ``env``: the stage's learning rate and noise colour, its generators
    seeded from its seed; weights, learned log-std, optimiser state and the other
    hyperparameters as saved."""
    from stable_baselines3 import PPO

    model = PPO.load(source, env=env, device="cpu",
                     custom_objects={"learning_rate": stage.schedule()},
                     tensorboard_log=str(stage.run.tensorboard))
    if hasattr(model.policy, "set_noise_beta"):  # a coloured-noise policy: the stage's colour
        model.policy.set_noise_beta(stage.noise_beta)
        model.policy_kwargs["noise_beta"] = stage.noise_beta  # what a saved model rebuilds
    # (finetune.noise_beta > 0 with a white first stage is refused by TrainConfig)
    from earthworm_gym.integrations.mirror import MirrorSymmetricPolicy

    symmetric = isinstance(model.policy, MirrorSymmetricPolicy)
    if symmetric != stage.config.ppo.mirror_symmetric:
        raise ValueError(f"{str(source)!r}: a {'' if symmetric else 'non-'}mirror-symmetric "
                         f"policy, but the config has ppo.mirror_symmetric = "
                         f"{str(stage.config.ppo.mirror_symmetric).lower()}")
    if symmetric:
        _check_mirror_matches(model, env, source)
    model.set_random_seed(stage.seed)
    return model


def _new_normalization(config: TrainConfig, train_env: VecEnv) -> VecEnv:
    """Fresh ``VecNormalize`` statistics over ``train_env``, as the ``normalize`` section says
    (with ``ppo.mirror_symmetric``, observation statistics kept symmetric under the mirror)."""
    from stable_baselines3.common.vec_env import VecNormalize

    n = config.normalize
    env = VecNormalize(train_env, norm_obs=n.norm_obs, norm_reward=n.norm_reward,
                       clip_obs=n.clip_obs, gamma=config.ppo.gamma)
    if config.ppo.mirror_symmetric and n.norm_obs:
        from earthworm_gym.integrations.mirror import MirroredRunningMeanStd

        env.obs_rms = MirroredRunningMeanStd(*_robots(train_env).observation_mirror(),
                                             shape=env.observation_space.shape)
    return env


def _check_mirror_symmetric_episodes(config: TrainConfig, robots: Any) -> None:
    """``ValueError`` unless the mirror image of an episode is as likely as the episode
    (``ppo.mirror_symmetric``'s premise): no terrain or actuator faults (not checked to be
    drawn symmetrically), no residual controller (not checked to be symmetric), and an
    observed pose only with a start heading drawn uniformly."""
    problems = [what for what, present in (
        ("a terrain (env.id or env.kwargs.terrain)", robots.terrain is not None),
        ("actuator faults (env.id or env.kwargs.actuator_faults)", robots.faults is not None),
        ("env.residual", config.env.residual is not None),
        ("env.kwargs.include_pose with a fixed start_heading",
         robots.include_pose and robots.start_heading is not None)) if present]
    if problems:
        raise ValueError(f"ppo.mirror_symmetric = true with {', '.join(problems)}: the mirrored "
                         "episodes are not known to be as likely as the episodes")


def _check_mirror_matches(model: PPO, env: VecEnv, source: Path) -> None:
    """``ValueError`` unless a saved symmetric policy's mirror is ``env``'s."""
    kwargs, robots = model.policy_kwargs, _robots(env)
    perm, sign = robots.observation_mirror()
    if (list(kwargs["obs_mirror_perm"]) != perm.tolist()
            or list(kwargs["obs_mirror_sign"]) != sign.tolist()
            or list(kwargs["action_mirror_perm"]) != robots.action_mirror().tolist()):
        raise ValueError(f"{str(source)!r}: its observation mirror is not the environment's "
                         "(another column layout)")


def _robots(env: VecEnv) -> Any:
    """The native vector environment's ``RobotBatch`` under ``env``'s wrappers."""
    inner: Any = env
    while not hasattr(inner, "robots"):  # SB3's wrappers keep .venv, Gymnasium's .env
        inner = getattr(inner, "venv", None) or getattr(inner, "env", None)
        if inner is None:
            raise ValueError(f"{env!r}: no earthworm_gym vector environment inside")
    return inner.robots


def _widened_columns(config: TrainConfig, source: Path, train_env: VecEnv
                     ) -> np.ndarray | None:
    """None when the model ``source`` reads ``train_env``'s observation as it is; else the
    index of each of its observation columns in the new observation (matched by name, from
    the config beside ``source``: :func:`agents.observation_transfer.column_map`)."""
    from stable_baselines3.common.save_util import load_from_zip_file

    from .evaluate.learned import policy_config_path
    from .observation_transfer import column_map

    data, _, _ = load_from_zip_file(source, device="cpu", load_data=True)
    old_shape = tuple(data["observation_space"].shape)
    if old_shape == tuple(train_env.observation_space.shape):
        return None
    if config.ppo.mirror_symmetric or "obs_mirror_perm" in data.get("policy_kwargs", {}):
        raise ValueError(f"train.init_from: {str(source)!r} observes {old_shape}, the new "
                         f"environment {train_env.observation_space.shape}: widening is not "
                         "supported for a mirror-symmetric policy")
    cfg_path = policy_config_path(source)
    if cfg_path is None:
        raise ValueError(f"train.init_from: {str(source)!r} observes {old_shape}, the new "
                         f"environment {train_env.observation_space.shape}, and no config.yaml "
                         "beside it names its columns")
    source_cfg = TrainConfig.from_yaml(cfg_path)
    return column_map(observation_names(source_cfg), observation_names(config))


def observation_names(config: TrainConfig) -> tuple[str, ...]:
    """The observation's column names of ``config``'s environment (``observation_names``)."""
    env = config.env.make_vector_env(1, config.robot.params())
    try:
        return tuple(env.unwrapped.observation_names)
    finally:
        env.close()


def _widened_start(stage: Stage, source: Path, train_env: VecEnv, columns: np.ndarray
                   ) -> tuple[VecEnv, PPO]:
    """A new PPO of ``stage`` on ``train_env`` that starts as the model ``source`` (fewer
    observation columns: ``columns``, their places in the new observation), with its
    statistics widened, those of the new columns measured on ``max(n_steps,
    max_episode_steps)`` of its own steps (:mod:`agents.observation_transfer`); a fresh
    optimiser."""
    import pickle

    from stable_baselines3 import PPO

    from .evaluate.learned import vecnormalize_path
    from .observation_transfer import calibrate_new_columns, widen_normalization, widen_policy

    config = stage.config
    env = _new_normalization(config, train_env)
    with open(vecnormalize_path(source), "rb") as fh:
        widen_normalization(pickle.load(fh), env, columns)
    model = build_ppo(config, env, stage.seed, stage.run.path)
    old = PPO.load(source, device="cpu")
    widen_policy(old, model, columns)
    # one episode's worth of the source policy's steps (at least one rollout)
    steps = max(config.ppo.n_steps, config.env.max_episode_steps or 0)
    calibrate_new_columns(env, model, columns, steps)
    print(f"widened {source}'s observation from {len(columns)} to "
          f"{train_env.observation_space.shape[0]} columns (the new ones with zero weights)")
    return env, model


def _continue_noise(model: PPO) -> None:
    """Key a coloured-noise policy's generator to the step count ``model`` starts at (a
    run resumed or initialised from another at ``model.num_timesteps``), so that it does
    not replay the noise its run, or the run it continues, began with; SB3's white noise
    is left to the seed :func:`_load_ppo` set."""
    if hasattr(model.policy, "reseed_noise"):
        model.policy.reseed_noise(model.num_timesteps)


def write_config(config: TrainConfig, path: Path) -> None:
    """``config`` as the YAML file ``path`` (a run folder's ``config.yaml``)."""
    with Path(path).open("w") as fh:
        dump_yaml(config.to_dict(), fh)


def _write_config(stage: Stage) -> None:
    write_config(stage.config, stage.run.config)


def set_threads(t: TrainLoopConfig) -> None:
    """torch's threads ``train.torch_threads``, Numba's ``train.physics_threads`` (None:
    Numba's default)."""
    import torch

    torch.set_num_threads(t.torch_threads)
    if t.physics_threads is not None:
        import numba

        numba.set_num_threads(min(t.physics_threads, numba.config.NUMBA_NUM_THREADS))


def _run_stage(stage: Stage, train_env: VecEnv, eval_env: VecEnv, resume: bool) -> None:
    """Train ``stage`` on the robots of ``train_env`` (a ``VecMonitor``), evaluating on
    ``eval_env``: from its last checkpoint (``resume``; a finished run is left as it is, a
    run initialised from another without a checkpoint starts again), from the run it is
    initialised from, or new."""
    from stable_baselines3.common.vec_env import VecNormalize

    run, config = stage.run, stage.config
    trained = run.final_steps()
    if resume and trained is not None and trained >= stage.end:
        print(f"{run.path}: trained to {trained} steps already")
        return
    checkpoint = run.last_checkpoint() if resume else None
    if resume and checkpoint is None and stage.init_from is None:
        raise ValueError(f"--resume {str(run.path)!r}: no checkpoint in {str(run.checkpoint_dir)!r}")
    run.path.mkdir(parents=True, exist_ok=True)
    log = run.log(task_metric(config)[0])
    if checkpoint is not None:  # the run's own resume
        env = VecNormalize.load(str(checkpoint.vecnormalize), train_env)
        model = _load_ppo(stage, checkpoint.model, env)
        log.keep_until(model.num_timesteps)
        run.restore_best(checkpoint)  # the best model of the rows kept
        print(f"resuming from {checkpoint.model} ({checkpoint.steps} steps)")
    elif stage.init_from is not None:  # from the other run's best model, at its step count
        source = stage.init_from
        run.start_from(source)
        _write_config(stage)
        env = VecNormalize.load(str(source.best_vecnormalize), train_env)
        model = _load_ppo(stage, source.best_model, env)
        steps = model_steps(source.final_model)
        if steps is None:
            raise ValueError(f"{str(source.final_model)!r}: not a finished run to start from")
        model.num_timesteps = steps
        print(f"fine-tuning from {source.best_model} at {steps} steps: learning rate "
              f"{stage.learning_rate:g} ({stage.lr_schedule}), noise beta {stage.noise_beta:g}")
    elif config.train.init_model() is not None:  # a new run from a saved model
        source = config.train.init_model()
        from .evaluate.learned import vecnormalize_path

        columns = _widened_columns(config, source, train_env)
        if columns is None:
            env = VecNormalize.load(str(vecnormalize_path(source)), train_env)
            env.training = True
            env.norm_reward = config.normalize.norm_reward
            model = _load_ppo(stage, source, env)
        else:  # the new observation has more columns: the source's network, widened
            env, model = _widened_start(stage, source, train_env, columns)
        model.num_timesteps = 0
        _write_config(stage)
        for stale in (run.evaluations, run.best_model, run.best_vecnormalize):
            stale.unlink(missing_ok=True)
        print(f"starting from {source}: learning rate {stage.learning_rate:g} "
              f"({stage.lr_schedule}), noise beta {stage.noise_beta:g}")
    else:
        env = _new_normalization(config, train_env)
        model = build_ppo(config, env, stage.seed, run.path)
        _write_config(stage)
        for stale in (run.evaluations, run.best_model, run.best_vecnormalize):  # an earlier attempt's
            stale.unlink(missing_ok=True)
    new = checkpoint is None and stage.init_from is None
    if not new:
        _continue_noise(model)
    start = time.perf_counter()
    callbacks = make_callbacks(config, run, eval_env, start, log.last_wall())
    model.learn(total_timesteps=stage.end - (0 if new else model.num_timesteps),
                callback=callbacks, progress_bar=config.train.progress_bar,
                reset_num_timesteps=new, tb_log_name="ppo")
    run.save(model, env, best=False)
    if not run.best_model.exists():  # no evaluation: the final model is the best known
        run.save(model, env, best=True)
    print(f"trained {model.num_timesteps} steps in {time.perf_counter() - start:.0f} s -> {run.path}")


def train(config: TrainConfig, out: Path, resume: bool = False) -> Path:
    """Train as configured, writing the run folder ``out`` (:mod:`agents.run_folder`);
    returns ``out``.

    The runs of :func:`stages` in turn, on one training and one evaluation environment;
    ``config.yaml`` in ``out`` is ``config``. ``resume``: continue from the last checkpoint
    (each run resumes as a single run does; finished runs are kept).
    """
    from stable_baselines3.common.vec_env import VecMonitor

    t = config.train
    set_threads(t)
    out = Path(out)
    if resume and not RunFolder(out).resumable():
        raise ValueError(f"--resume {str(out)!r}: no checkpoint in {str(out / 'checkpoints')!r}")
    if not resume:
        config.train.init_model()  # a missing start model, before anything is written
    out.mkdir(parents=True, exist_ok=True)
    plan = stages(config, out)
    if len(plan) > 1:  # the whole config, for --resume while the first stage runs
        _write_config(plan[-1])
    train_env = VecMonitor(make_vec_env(config, config.env.num_envs, t.seed))
    eval_env = make_eval_env(config)
    try:
        for stage in plan:
            _run_stage(stage, train_env, eval_env, resume)
    finally:
        train_env.close()
        eval_env.close()
    return out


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
            config = load_config(args.resume / "config.yaml", overrides)
            out = args.resume
        else:
            if args.config is None:
                ap.error("a config file (or --resume DIR) is required")
            config = load_config(args.config, overrides)
            out = args.out or Path("runs") / f"{args.config.stem}_s{config.train.seed}"
            config.train.init_model()  # a missing start model: a message, not a traceback
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    train(config, out, resume=args.resume is not None)


if __name__ == "__main__":
    main()
