"""The package as a user outside the repository meets it: package data, pretrained policies
that load with stable-baselines3 alone, process-based vectorisation after the parallel
kernels ran, and a repository that refers to nothing outside itself.

The wheel itself is built, installed into a fresh virtual environment and exercised from
another directory by ``.ci/wheel_test.sh`` (run by ``.ci/run``).
"""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

import earthworm_gym
from earthworm_gym import RobotParams, pretrained
from earthworm_gym.params import DEFAULT_ROBOT_YAML

ROOT = Path(__file__).resolve().parents[1]
IDS = {"straight": "Straight-v0", "straight_fault": "StraightFault-v0",
       "straight_terrain": "StraightTerrain-v0", "turn": "Turn-v1", "turn_v0": "Turn-v0",
       "waypoint": "Waypoint-v0", "command": "Command-v0"}
#: environment arguments a shipped policy's observation needs (its config's)
OBS_KWARGS = {"straight_fault": {"gait_clock_period": 0.8}, "command": {"gait_clock_period": 0.8}}


def run_python(code: str, cwd: Path, timeout: float = 600) -> str:
    """Run ``code`` in a fresh interpreter in ``cwd``; its stdout (fails on a non-zero exit)."""
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def test_default_robot_is_package_data_equal_to_the_documented_copy():
    package_dir = Path(earthworm_gym.__file__).resolve().parent
    assert DEFAULT_ROBOT_YAML.resolve().is_relative_to(package_dir)
    assert DEFAULT_ROBOT_YAML.read_bytes() == (ROOT / "configs" / "robot.yaml").read_bytes()
    fields = yaml.safe_load(DEFAULT_ROBOT_YAML.read_text())
    assert RobotParams.default() == RobotParams.from_dict(fields)


@pytest.mark.parametrize("task", pretrained.TASKS)
def test_pretrained_files_are_package_data(task):
    folder = pretrained.policy_dir(task)
    assert folder.resolve().is_relative_to(Path(earthworm_gym.__file__).resolve().parent)
    for name in ("model.zip", "vecnormalize.pkl", "config.yaml", "evaluations.csv",
                 "TRAINING.md"):
        assert (folder / name).is_file(), name
    assert pretrained.model_path(task) == folder / "model.zip"
    with pytest.raises(ValueError, match="task = 'crawl'"):
        pretrained.policy_dir("crawl")


def test_pretrained_policies_load_with_plain_ppo_load(tmp_path):
    """In a fresh process, outside the repository, having imported only earthworm_gym (and
    SB3): PPO.load finds the policy class, and the policy's action on the first
    observation of a seeded episode equals the one this process computes."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from earthworm_gym.integrations.sb3 import make_sb3_vec_env

    code = """
        import sys
        import numpy as np
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import VecNormalize
        import earthworm_gym
        from earthworm_gym import pretrained
        from earthworm_gym.integrations.sb3 import make_sb3_vec_env
        ids = IDS_HERE
        OBS_KWARGS = OBS_KWARGS_HERE
        for task, env_id in ids.items():
            model = PPO.load(pretrained.model_path(task), device="cpu")
            venv = VecNormalize.load(str(pretrained.vecnormalize_path(task)),
                                     make_sb3_vec_env("earthworm_gym/" + env_id, 1, seed=3,
                                                      **OBS_KWARGS.get(task, {})))
            venv.training = False
            obs = venv.reset()
            if obs.shape[1] == model.observation_space.shape[0]:
                action, _ = model.predict(obs, deterministic=True)
                print(task, type(model.policy).__module__, repr(action.tolist()))
            else:
                print(task, type(model.policy).__module__, "clock")
        print("agents imported:", any(m == "agents" or m.startswith("agents.") for m in sys.modules))
    """
    code = code.replace("IDS_HERE", repr(IDS)).replace("OBS_KWARGS_HERE", repr(OBS_KWARGS))
    out = run_python(code, tmp_path).splitlines()
    assert out[-1] == "agents imported: False"
    lines = {line.split()[0]: line for line in out[:-1]}
    assert set(lines) == set(pretrained.TASKS)
    for task, env_id in IDS.items():
        # coloured-noise runs save the package's policy class (mirror-symmetric: Command's),
        # white-noise runs SB3's
        if task == "command":
            assert lines[task].split()[1] == "earthworm_gym.integrations.mirror"
        assert lines[task].split()[1] in ("earthworm_gym.integrations.colored_noise",
                                          "earthworm_gym.integrations.mirror",
                                          "stable_baselines3.common.policies")
        model = PPO.load(pretrained.model_path(task), device="cpu")
        venv = VecNormalize.load(str(pretrained.vecnormalize_path(task)),
                                 make_sb3_vec_env("earthworm_gym/" + env_id, 1, seed=3,
                                                  **OBS_KWARGS.get(task, {})))
        venv.training = False
        obs = venv.reset()
        if obs.shape[1] != model.observation_space.shape[0]:
            assert lines[task].endswith("clock")
            continue
        action, _ = model.predict(obs, deterministic=True)
        assert lines[task].split(maxsplit=2)[2] == repr(action.tolist())


FORK_CODE = """
    import numpy as np
    import gymnasium as gym
    import numba
    import earthworm_gym
    from earthworm_gym.integrations.sb3 import make_sb3_vec_env

    # the parallel kernels run first (4 robots: a parallel launch)
    native = gym.make_vec("earthworm_gym/Straight-v0", 4, vectorization_mode="vector_entry_point")
    native.reset(seed=0)
    native.step(np.zeros((4, 12)))
    print("layer", numba.threading_layer())
    actions = np.random.default_rng(0).uniform(-1, 1, (5, 2, 12))
    sync = gym.make_vec("earthworm_gym/Straight-v0", 2, vectorization_mode="sync")
    forked = gym.make_vec("earthworm_gym/Straight-v0", 2, vectorization_mode="async")
    a, b = sync.reset(seed=7)[0], forked.reset(seed=7)[0]
    same = np.array_equal(a, b)
    for act in actions:
        x, y = sync.step(act), forked.step(act)
        same = same and all(np.array_equal(u, v) for u, v in zip(x[:4], y[:4]))
    forked.close()
    print("async", same)
    MODE
"""

SUBPROC_CODE = """
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv
    sub = make_vec_env("earthworm_gym/Turn-v0", 2, seed=3, vec_env_cls=SubprocVecEnv,
                       vec_env_kwargs={"start_method": "fork"})
    dummy = make_vec_env("earthworm_gym/Turn-v0", 2, seed=3, vec_env_cls=DummyVecEnv)
    same = np.array_equal(sub.reset(), dummy.reset())
    for act in actions:
        x, y = sub.step(act), dummy.step(act)  # SB3 keeps rewards float64 / float32 here
        same = same and all(np.array_equal(np.asarray(u, v.dtype), v)
                            for u, v in zip(x[:3], y[:3]))
    sub.close()
    print("subproc", same)
"""


def test_process_vectorisation_after_the_parallel_kernels(tmp_path):
    """Forked workers (Gymnasium's async vector env, SB3's SubprocVecEnv with fork) work in
    a process that already ran the parallel kernels, and equal their serial twins."""
    code = textwrap.dedent(FORK_CODE)
    if _has("stable_baselines3"):
        code = code.replace("MODE", textwrap.dedent(SUBPROC_CODE))
    else:  # pragma: no cover - the dev install has SB3
        code = code.replace("MODE", "")
    out = run_python(code, tmp_path)
    assert "layer workqueue" in out or "layer tbb" in out, out
    assert "async True" in out, out
    if _has("stable_baselines3"):
        assert "subproc True" in out, out


def _has(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:  # pragma: no cover
        return False
    return True


def test_threading_layer_respects_the_users_choice(tmp_path):
    out = run_python("""
        import numba
        numba.config.THREADING_LAYER = "omp"
        import earthworm_gym
        print(numba.config.THREADING_LAYER)
    """, tmp_path, timeout=120)
    assert out.strip() == "omp"


def test_repository_refers_to_nothing_outside_it():
    """No file cites the reference folder beside the checkout, and no code edits sys.path."""
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.split()
    texts = [p for p in tracked if p.endswith((".py", ".md", ".yaml", ".toml", ".sh", ".txt"))
             or p.startswith(".ci/")]
    assert texts
    outside = re.compile(r"(?<![\w/])shared/\w")
    syspath = re.compile(r"sys\.path\.(insert|append)|sys\.path\s*=")
    for path in texts:
        text = (ROOT / path).read_text(errors="replace")
        assert not outside.search(text), path
        if path.endswith(".py") and path != "tests/test_packaging.py":
            assert not syspath.search(text), path


def test_console_scripts_are_declared():
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["scripts"] == {
        "earthworm-train": "agents.train:main",
        "earthworm-evaluate": "agents.evaluate:main",
        "earthworm-paper": "earthworm_gym.paper:main",
        "earthworm-sweep": "agents.sweep:main",
        "earthworm-optimize-gait": "agents.optimize_gait:main",
    }
    for target in project["scripts"].values():
        module, func = target.split(":")
        assert callable(getattr(__import__(module, fromlist=[func]), func))
