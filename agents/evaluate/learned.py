"""Loading a learned policy: the SB3 PPO zip, its ``VecNormalize`` statistics and the
environment arguments of its training config."""

from __future__ import annotations

import pickle
import re
import warnings
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from agents.tasks import task_spec
from earthworm_gym import checks, pretrained

__all__ = ["DROPPED_ENV_KWARGS", "OBSERVATION_KWARGS", "LearnedPolicy", "default_policy_path",
           "load_learned_policy", "policy_config_path", "vecnormalize_path"]

#: Environment arguments not carried over from a training config (evaluation is nominal).
DROPPED_ENV_KWARGS = ("randomize_friction", "randomize_mass", "randomize_actuator_speed",
                      "randomize_physics_dt", "render_mode", "model")


#: The environment arguments a learned policy brings from its training config that only add
#: observation columns: an evaluation that runs its own episodes (physics, floors, faults)
#: passes these to each policy's environment, and nothing else of the config.
OBSERVATION_KWARGS = ("gait_clock_period", "include_pose", "observation_history", "observe_floor")


class LearnedPolicy:
    """An SB3 model behind frozen ``VecNormalize`` observation statistics.

    ``normalizer``: an unpickled ``VecNormalize`` (``None``: observations as they are);
    its ``normalize_obs`` is applied to the (N, D) float32 observations before
    ``model.predict``. Actions are (N, 2n) float32.
    """

    def __init__(self, model: Any, normalizer: Any | None) -> None:
        self.model = model
        self.normalizer = normalizer

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]:
        """Actions (N, 2n) and the recurrent state for observations (N, D)."""
        obs = np.asarray(observation, dtype=np.float32)
        if self.normalizer is not None:
            obs = self.normalizer.normalize_obs(obs)
        return self.model.predict(obs, state=state, episode_start=episode_start,
                                  deterministic=deterministic)


def default_policy_path(task: str) -> Path:
    """The shipped pretrained policy of ``task``: ``earthworm_gym.pretrained.model_path``.

    For a task without a shipped policy (not in ``earthworm_gym.pretrained.TASKS``), the
    path it would be shipped at, which does not exist: the evaluation then runs the
    hand-designed baselines only, and says so.
    """
    name = task_spec(task).name
    if name in pretrained.TASKS:
        return pretrained.model_path(name)
    return Path(str(resources.files(pretrained) / name / "model.zip"))


def vecnormalize_path(policy_path: str | Path) -> Path:
    """The ``VecNormalize`` file paired with a policy zip, in the same folder:
    ``best_model.zip`` <-> ``best_vecnormalize.pkl`` (any ``<x>_model.zip``),
    ``model.zip`` <-> ``vecnormalize.pkl``, ``ppo_N_steps.zip`` <->
    ``ppo_vecnormalize_N_steps.pkl``, else ``<stem>_vecnormalize.pkl``."""
    p = Path(policy_path)
    stem = p.stem
    m = re.fullmatch(r"(.+)_(\d+)_steps", stem)
    if stem == "model":
        name = "vecnormalize.pkl"
    elif stem.endswith("_model"):
        name = stem[: -len("model")] + "vecnormalize.pkl"
    elif m:
        name = f"{m.group(1)}_vecnormalize_{m.group(2)}_steps.pkl"
    else:
        name = f"{stem}_vecnormalize.pkl"
    return p.with_name(name)


def policy_config_path(policy_path: Path) -> Path | None:
    """The ``config.yaml`` beside the policy, above its ``checkpoints/`` folder, or above
    its ``seeds/<run>/`` folder (a shipped seed, :func:`earthworm_gym.pretrained.seed_paths`)."""
    folder = policy_path.parent
    if (folder / "config.yaml").is_file():
        return folder / "config.yaml"
    if folder.name == "checkpoints":
        above = folder.parent
    elif folder.parent.name == "seeds":
        above = folder.parent.parent
    else:
        return None
    return above / "config.yaml" if (above / "config.yaml").is_file() else None


def load_learned_policy(task: str, policy_path: str | Path,
                        log: Callable[[str], Any] = print
                        ) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """Load a PPO zip, its ``VecNormalize`` statistics and its training config.

    Returns
    -------
    (policy, env_kwargs, info)
        ``env_kwargs``: environment arguments from the ``config.yaml`` beside the policy
        (with ``params`` the :class:`~earthworm_gym.params.RobotParams`, without
        :data:`DROPPED_ENV_KWARGS`; ``{}`` without a config); ``info``: ``path``,
        ``vecnormalize`` (path or None), ``config`` (path or None), ``trained_model``,
        ``dropped_env_kwargs``, ``max_episode_steps`` of the training config, ``residual``
        (the config's ``env.residual``: the policy is then a
        :class:`earthworm_gym.wrappers.ResidualPolicy`, the controller added back).

    Raises ``ValueError`` if the zip is missing or the config is for another task.
    """
    from stable_baselines3 import PPO

    env_id = task_spec(task).env_id
    path = checks.existing_file("policy", policy_path)
    info: dict[str, Any] = {"path": str(path), "vecnormalize": None, "config": None,
                            "trained_model": None, "dropped_env_kwargs": {},
                            "max_episode_steps": None}
    env_kwargs: dict[str, Any] = {}
    cfg_path = policy_config_path(path)
    if cfg_path is not None:
        from agents.config import TrainConfig

        cfg = TrainConfig.from_yaml(cfg_path)
        if cfg.env.id != env_id:
            raise ValueError(f"policy config {str(cfg_path)!r} is for {cfg.env.id!r}, "
                             f"not {env_id!r} (task {task!r})")
        env_kwargs = dict(cfg.env.kwargs)
        info["trained_model"] = env_kwargs.get("model", "dynamic")
        info["dropped_env_kwargs"] = {k: env_kwargs.pop(k) for k in DROPPED_ENV_KWARGS
                                      if k in env_kwargs}
        env_kwargs["params"] = cfg.robot.params()
        info["config"] = str(cfg_path)
        info["max_episode_steps"] = cfg.env.max_episode_steps
    else:
        log(f"note: no config.yaml beside {path}: default environment arguments")
    normalizer = None
    vn_path = vecnormalize_path(path)
    if vn_path.is_file():
        with vn_path.open("rb") as fh:
            normalizer = pickle.load(fh)
        normalizer.training = False
        normalizer.norm_reward = False
        info["vecnormalize"] = str(vn_path)
    else:
        warnings.warn(f"no VecNormalize statistics {str(vn_path)!r} beside the policy: "
                      "observations are NOT normalised", stacklevel=2)
    model = PPO.load(path, device="cpu")
    policy: Any = LearnedPolicy(model, normalizer)
    residual = cfg.env.residual if cfg_path is not None else None
    info["residual"] = residual
    if residual is not None:  # a correction on a controller: add the controller back
        from agents.evaluate.rollouts import observation_names
        from agents.residual import residual_controller
        from earthworm_gym.wrappers import ResidualPolicy

        controller = residual_controller(residual, env_kwargs["params"], cfg.env.control_dt,
                                         observation_names(task, env_kwargs))
        policy = ResidualPolicy(policy, controller, residual["scale"])
    return policy, env_kwargs, info
