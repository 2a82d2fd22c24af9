"""The pretrained PPO policies, shipped as package data.

One folder per task with a shipped policy (:data:`TASKS`: ``straight``, ``straight_fault``
(StraightFault-v0), ``straight_terrain`` (StraightTerrain-v0), ``turn`` (Turn-v1),
``turn_v0``, ``waypoint``, ``command`` (Command-v0);
the names of ``agents.tasks``) holding what ``agents.train`` writes for a run:
``model.zip`` (stable-baselines3 PPO), ``vecnormalize.pkl`` (the observation normalisation
statistics the policy was trained with), ``config.yaml`` (the training config),
``evaluations.csv`` (its learning curve) and ``TRAINING.md`` (how it was trained and how
it scores). The models load with plain ``stable_baselines3.PPO.load``::

    from stable_baselines3 import PPO
    from earthworm_gym import pretrained

    model = PPO.load(pretrained.model_path("straight"))

A policy sees observations normalised with its saved statistics:
``VecNormalize.load(pretrained.vecnormalize_path("straight"), venv)`` around an SB3 vector
environment of the task (``earthworm_gym.integrations.sb3.make_sb3_vec_env``), with
``training = False`` and ``norm_reward = False`` for evaluation; ``agents.evaluate`` does
this.

A task trained over several seeds also ships every seed's best model and statistics in
``<task>/seeds/<run>/`` (:func:`seed_paths`); its default policy is the seed with the
median headline metric, not the best (``TRAINING.md`` gives the per-seed table).

``straight_fault`` is a residual policy: its model is a correction of the heading-feedback
baseline's actions (its ``config.yaml``'s ``env.residual``), which ``agents.evaluate`` adds
back (``earthworm_gym.wrappers.ResidualPolicy``); a plain ``PPO.load`` gives the correction.

``straight/from_demonstration/`` and ``straight/from_table/`` hold two more Straight-v0
recipes, each laid out as a task's folder (its own ``config.yaml``, ``TRAINING.md``, default
and ``seeds/``): PPO started by behaviour cloning from the stroke-complete rule, which plays
the square wave (``configs/ppo_straight_demo.yaml``), or from the straight table made a rule
of the observation (``configs/ppo_straight_table_demo.yaml``); ``agents.evaluate --runs``
takes either folder. The default Straight policy stays the one trained from a random
network.

``turn`` was trained on ``earthworm_gym/Turn-v1`` (the body's heading scored; the median of
five seeds), ``turn_v0`` on ``earthworm_gym/Turn-v0`` (the head plate's heading scored).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .. import checks

__all__ = ["TASKS", "model_path", "policy_dir", "seed_paths", "vecnormalize_path"]

#: Tasks with a shipped policy (``agents.tasks`` names).
TASKS = ("straight", "straight_fault", "straight_terrain", "turn", "turn_v0", "waypoint",
         "command")


def policy_dir(task: str) -> Path:
    """The folder of ``task``'s shipped policy (``ValueError`` for a task without one)."""
    checks.one_of("task", task, TASKS)  # the tasks with a shipped policy
    return Path(str(resources.files(__name__) / task))


def model_path(task: str) -> Path:
    """``task``'s ``model.zip``."""
    return policy_dir(task) / "model.zip"


def vecnormalize_path(task: str) -> Path:
    """``task``'s ``vecnormalize.pkl``."""
    return policy_dir(task) / "vecnormalize.pkl"


def seed_paths(task: str) -> dict[str, tuple[Path, Path]]:
    """Every shipped seed of ``task``: run name (``s0``, ...) -> (``model.zip``,
    ``vecnormalize.pkl``), sorted by name; empty when only the default policy is shipped."""
    root = policy_dir(task) / "seeds"
    if not root.is_dir():
        return {}
    return {d.name: (d / "model.zip", d / "vecnormalize.pkl")
            for d in sorted(root.iterdir()) if (d / "model.zip").is_file()}
