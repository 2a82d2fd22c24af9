"""Smoke test of an installed wheel, run outside the checkout by .ci/wheel_test.sh.

Each check prints one line; any failure raises and exits non-zero.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np

import earthworm_gym
from earthworm_gym import RobotParams, gaits, metrics, pretrained, simulate
from earthworm_gym.envs import ENV_IDS

site = Path(earthworm_gym.__file__).resolve().parent
assert "site-packages" in site.parts, site
print(f"earthworm_gym {earthworm_gym.__version__} from {site}")

for env_id in ENV_IDS:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and np.isfinite(reward), env_id
    print(f"gym.make({env_id!r}) steps: reward {reward:.5f}")

params = RobotParams.default()
gait = gaits.preset("rectilinear", params)
traj = simulate(params, gait.targets(params, dt_control=0.1, n_periods=4), 0.1)
speed = metrics.average_velocity(traj, gait.period)
assert 0.03 < speed < 0.05, speed
print(f"simulate(rectilinear): {1e3 * speed:.2f} mm/s")

from stable_baselines3 import PPO  # noqa: E402

for task in pretrained.TASKS:
    model = PPO.load(pretrained.model_path(task), device="cpu")
    obs = np.zeros((1, *model.observation_space.shape), dtype=np.float32)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (1, 12) and np.isfinite(action).all(), task
    print(f"PPO.load({task}) predicts {type(model.policy).__name__}")
assert not any(m == "agents" or m.startswith("agents.") for m in sys.modules)

BIN = Path(sys.executable).parent  # this environment's console scripts, not another's on PATH

with tempfile.TemporaryDirectory() as out:
    # the baselines without the grid search (tests/test_gait_search.py covers it), to keep
    # CI short; the policy, its normalisation and config come from the installed package
    subprocess.run([BIN / "earthworm-evaluate", "--task", "straight", "--episodes", "1",
                    "--model", "dynamic", "--no-search", "--out", out], check=True)
    tables = sorted(p.name for p in Path(out).iterdir())
    result = json.loads((Path(out) / "straight_dynamic.json").read_text())
    policy = result["learned"]["path"] if isinstance(result.get("learned"), dict) else None
    assert policy and str(site) in policy, policy
    # the CMA-ES baseline's gait is agents' package data
    assert "cmaes" in [row["policy"] for row in result["rows"]], result["rows"]
    print(f"earthworm-evaluate --task straight wrote {tables}, policy {policy}")
    subprocess.run([sys.executable, "-m", "earthworm_gym.paper"], check=True, cwd=out)
    figures = sorted(p.name for p in (Path(out) / "paper_figures").iterdir())
    print(f"python -m earthworm_gym.paper wrote {figures}")
    for command in ([BIN / "earthworm-paper", "--help"], [BIN / "earthworm-train", "--help"]):
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    print("earthworm-paper and earthworm-train answer --help")
print("wheel smoke test: all checks passed")
