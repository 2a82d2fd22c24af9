"""Fixtures shared by the test modules."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml


@pytest.fixture(scope="session")
def tiny_straight_config(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny ``agents.train`` config of Straight with a gait clock (2 envs, 16-step
    episodes, 256 training steps, an 8-8 network), written to a YAML file: its path."""
    cfg = {
        "env": {"id": "earthworm_gym/Straight-v0", "num_envs": 2, "max_episode_steps": 16,
                "kwargs": {"dt": 0.1, "gait_clock_period": 3.0}},
        "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1, "net_arch": [8, 8]},
        "train": {"total_timesteps": 256, "eval_every": 128, "eval_episodes": 2,
                  "checkpoint_every": 100_000, "progress_bar": False},
    }
    path = tmp_path_factory.mktemp("tiny_config") / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path
