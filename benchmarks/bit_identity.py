"""Comparison tables for refactors: every output a refactor must keep bit for bit.

``python benchmarks/bit_identity.py --write before.npz`` on the old code, then
``python benchmarks/bit_identity.py --compare before.npz`` on the new code prints one line
per table and exits 1 if any differs. The tables:

* physics: ``simulate`` of every preset gait on the dynamic and the kinematic model, and of
  random actuator targets (every ``Trajectory`` array);
* environments: each registered id under three option sets (defaults; domain randomisation,
  gait clock and pose; the kinematic model), 60 steps of random actions (out-of-range
  included) with a reset every 25 steps: observations, rewards, terminations, infos;
* vector environments: each id, 4 robots autoresetting in the same step (episodes that
  terminate and truncate), 45 steps: the same plus the final observations and infos;
* hand-designed controllers: the Turn and Waypoint controllers' episodes (rewards, ends).

``--train`` adds a short PPO run of the committed Straight config (two PPO updates, one
evaluation): the saved weights, optimiser state, normalisation statistics and the
evaluation log.
"""

from __future__ import annotations

import argparse
import hashlib
import inspect
import io
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np

import earthworm_gym
from earthworm_gym import RobotParams, gaits, simulate
from earthworm_gym.policies import TurnController, WaypointController

IDS = ("earthworm_gym/Straight-v0", "earthworm_gym/Turn-v0", "earthworm_gym/Turn-v1",
       "earthworm_gym/Waypoint-v0", "earthworm_gym/StraightTerrain-v0",
       "earthworm_gym/StraightFault-v0", "earthworm_gym/Command-v0")
OPTION_SETS = {
    "default": {},
    "randomised": dict(randomize_friction=(0.8, 1.2), randomize_mass=(0.9, 1.1),
                       randomize_actuator_speed=(0.7, 1.2), gait_clock_period=3.0,
                       include_pose=True),
    "kinematic": dict(model="kinematic"),
}
QUICK_END = {
    "earthworm_gym/Straight-v0": {},
    "earthworm_gym/Turn-v0": dict(turn_range_deg=(0.5, 1.0), success_hold_time=0.2),
    "earthworm_gym/Turn-v1": dict(turn_range_deg=(0.5, 1.0), success_hold_time=0.2),
    "earthworm_gym/StraightTerrain-v0": {},
    "earthworm_gym/Waypoint-v0": dict(waypoint_distance_range=(0.005, 0.02), reach_radius=0.05),
    "earthworm_gym/StraightFault-v0": {},
    "earthworm_gym/Command-v0": dict(mean_command_interval=0.5),  # commands change often
}


def _flat_info(prefix: str, info: dict, out: dict) -> None:
    for key, value in info.items():
        if isinstance(value, dict):
            _flat_info(f"{prefix}{key}/", value, out)
        elif isinstance(value, np.ndarray) and value.dtype == object:
            rows = [np.full(1, np.nan) if v is None else np.asarray(v, dtype=np.float64)
                    for v in value]
            out[f"{prefix}{key}"] = np.concatenate([r.ravel() for r in rows])
        else:
            out[f"{prefix}{key}"] = np.asarray(value)


def physics_tables() -> dict[str, np.ndarray]:
    params = RobotParams.default()
    out: dict[str, np.ndarray] = {}
    for name in sorted(gaits.PRESETS):
        gait = gaits.preset(name, params)
        targets = gait.targets(params, dt_control=0.1, n_periods=3)
        for model in ("dynamic", "kinematic"):
            traj = simulate(params, targets, 0.1, model=model)
            for field, value in vars(traj).items():
                if isinstance(value, np.ndarray):
                    out[f"physics/{name}/{model}/{field}"] = value
    rng = np.random.default_rng(7)
    lo, hi = params.length_contracted, params.length_relaxed
    targets = rng.uniform(lo, hi, (80, params.n_segments, 2))
    for model in ("dynamic", "kinematic"):
        traj = simulate(params, targets, 0.1, model=model)
        for field, value in vars(traj).items():
            if isinstance(value, np.ndarray):
                out[f"physics/random/{model}/{field}"] = value
    return out


def env_tables() -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for env_id in IDS:
        for set_name, kwargs in OPTION_SETS.items():
            if "Terrain" in env_id and kwargs.get("model") == "kinematic":
                continue  # terrain is a friction field: the dynamic model only
            env = gym.make(env_id, **kwargs)
            rng = np.random.default_rng(3)
            rows: dict[str, list] = {}
            obs, info = env.reset(seed=11)
            rows.setdefault("obs", []).append(obs)
            for t in range(60):
                if t and t % 25 == 0:
                    obs, info = env.reset()
                    rows["obs"].append(obs)
                    continue
                action = rng.uniform(-1.2, 1.2, env.action_space.shape).astype(np.float32)
                obs, reward, terminated, truncated, info = env.step(action)
                rows["obs"].append(obs)
                rows.setdefault("reward", []).append(reward)
                rows.setdefault("ends", []).append((terminated, truncated))
                for key, value in info.items():
                    rows.setdefault(f"info/{key}", []).append(value)
                if terminated or truncated:
                    obs, info = env.reset()
            for key, value in rows.items():
                out[f"env/{env_id}/{set_name}/{key}"] = np.asarray(value)
    return out


def vector_tables() -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for env_id in IDS:
        kwargs = dict(QUICK_END[env_id], randomize_friction=(0.8, 1.2),
                      randomize_mass=(0.9, 1.1), randomize_actuator_speed=(0.7, 1.2))
        cls = gym.spec(env_id).vector_entry_point
        if "autoreset_mode" in _vector_parameters(env_id):
            kwargs["autoreset_mode"] = gym.vector.AutoresetMode.SAME_STEP
        vec = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point",
                           max_episode_steps=20, **kwargs)
        assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP, cls
        obs, infos = vec.reset(seed=100)
        table: dict[str, np.ndarray] = {"reset/obs": obs}
        _flat_info("reset/info/", infos, table)
        rng = np.random.default_rng(0)
        for t in range(45):
            actions = rng.uniform(-1.1, 1.1, (4, 12))
            obs, rewards, terminated, truncated, infos = vec.step(actions)
            table[f"{t}/obs"] = obs
            table[f"{t}/reward"] = rewards
            table[f"{t}/ends"] = np.stack([terminated, truncated])
            _flat_info(f"{t}/info/", infos, table)
        for key, value in table.items():
            out[f"vector/{env_id}/{key}"] = value
    return out


def _vector_parameters(env_id: str) -> set[str]:
    from gymnasium.envs.registration import load_env_creator

    cls = load_env_creator(gym.spec(env_id).vector_entry_point)
    names = set(inspect.signature(cls).parameters)
    options = getattr(cls, "options_class", None)
    if options is not None:
        names |= {f.name for f in __import__("dataclasses").fields(options)}
    return names


def controller_tables() -> dict[str, np.ndarray]:
    params = RobotParams.default()
    out: dict[str, np.ndarray] = {}
    left = gaits.preset("circular_left", params)
    straight = gaits.preset("rectilinear", params)
    cases = {
        "earthworm_gym/Turn-v0": lambda names: TurnController(left, params, 0.1,
                                                              observation_names=names),
        "earthworm_gym/Waypoint-v0": lambda names: WaypointController(
            straight, left, params, 0.1, observation_names=names),
    }
    for env_id, make in cases.items():
        env = gym.make(env_id, max_episode_steps=400)
        policy = make(env.unwrapped.observation_names)
        for seed in (0, 1):
            obs, _ = env.reset(seed=seed)
            state, start, rewards = None, np.ones(1, dtype=bool), []
            while True:
                action, state = policy.predict(obs[None], state, start, deterministic=True)
                start = np.zeros(1, dtype=bool)
                obs, reward, terminated, truncated, info = env.step(action[0])
                rewards.append(reward)
                if terminated or truncated:
                    break
            out[f"controller/{env_id}/{seed}/rewards"] = np.asarray(rewards)
            out[f"controller/{env_id}/{seed}/end"] = np.asarray([terminated, truncated])
    return out


def train_tables() -> dict[str, np.ndarray]:
    """configs/ppo_straight.yaml for two PPO updates (64 robots x 128 steps each) and one of fine-tuning."""
    out: dict[str, np.ndarray] = {}
    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "cfg.yaml"
        text = (root / "configs" / "ppo_straight.yaml").read_text()
        text = text.replace("total_timesteps: 6000000", "total_timesteps: 8192")
        text = text.replace("eval_every: 20000", "eval_every: 8192")
        text = text.replace("progress_bar: true", "progress_bar: false")
        text = text.replace("config: configs/robot.yaml", f"config: {root / 'configs' / 'robot.yaml'}")
        cfg.write_text(text)
        run = Path(tmp) / "run"
        subprocess.run([sys.executable, "-m", "agents.train", str(cfg), "--total-timesteps",
                        "16384", "--out", str(run)], check=True, cwd=root,
                       stdout=subprocess.DEVNULL)
        for name in ("best_model.zip", "final_model.zip"):
            with zipfile.ZipFile(run / name) as zf:
                for member in ("policy.pth", "policy.optimizer.pth"):
                    import torch

                    state = torch.load(io.BytesIO(zf.read(member)), map_location="cpu")
                    _tensors(f"train/{name}/{member}", state, out)
        import pickle

        pkls = {p.name: p for p in run.glob("*vecnormalize*.pkl")}
        first = run / "stage1" / "best_vecnormalize.pkl"  # a fine-tuned run's first stage
        if first.is_file():  # (its table keeps the name of the copy the run kept before)
            pkls["stage1_best_vecnormalize.pkl"] = first
        for name, pkl in sorted(pkls.items()):
            with pkl.open("rb") as fh:
                vn = pickle.load(fh)
            out[f"train/{name}/obs_mean"] = vn.obs_rms.mean
            out[f"train/{name}/obs_var"] = vn.obs_rms.var
            out[f"train/{name}/ret_var"] = np.asarray(vn.ret_rms.var)
        lines = (run / "evaluations.csv").read_text().splitlines()
        header = lines[0].split(",")
        keep = [j for j, h in enumerate(header) if h not in ("wall_s",)]
        values = [[row.split(",")[j] for j in keep] for row in lines[1:]]
        out["train/evaluations"] = np.frombuffer(
            hashlib.sha256(repr((header, values)).encode()).digest(), dtype=np.uint8)
    return out


def _tensors(prefix: str, state, out: dict) -> None:
    if hasattr(state, "numpy"):
        out[prefix] = state.detach().numpy().copy()
    elif isinstance(state, dict):
        for key, value in state.items():
            _tensors(f"{prefix}/{key}", value, out)
    elif isinstance(state, (list, tuple)):
        for j, value in enumerate(state):
            _tensors(f"{prefix}/{j}", value, out)
    elif isinstance(state, (int, float, bool)):
        out[prefix] = np.asarray(state)


def all_tables(train: bool) -> dict[str, np.ndarray]:
    tables: dict[str, np.ndarray] = {}
    for make in (physics_tables, env_tables, vector_tables, controller_tables):
        tables.update(make())
    if train:
        tables.update(train_tables())
    return tables


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", type=Path, help="write the tables to this .npz")
    group.add_argument("--compare", type=Path, help="compare with the tables of this .npz")
    ap.add_argument("--train", action="store_true", help="add the short PPO run")
    args = ap.parse_args()
    tables = all_tables(args.train)
    if args.write:
        np.savez(args.write, **{k.replace("/", "|"): v for k, v in tables.items()})
        print(f"{len(tables)} arrays written to {args.write} (earthworm_gym {earthworm_gym.__version__})")
        return
    with np.load(args.compare, allow_pickle=False) as ref:
        before = {k.replace("|", "/"): ref[k] for k in ref.files}
    if not args.train:  # the reference may hold the training tables: not compared then
        before = {k: v for k, v in before.items() if not k.startswith("train/")}
    groups: dict[str, list[str]] = {}
    for key in sorted(set(before) | set(tables)):
        group_name = "/".join(key.split("/")[:3]) if key.startswith(("env/", "vector/")) \
            else "/".join(key.split("/")[:2])
        a, b = before.get(key), tables.get(key)
        same = a is not None and b is not None and a.dtype == b.dtype and a.shape == b.shape \
            and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
        groups.setdefault(group_name, [])
        if not same:
            groups[group_name].append(key)
    bad = 0
    for name, diffs in groups.items():
        print(f"{'identical' if not diffs else 'DIFFERS  '}  {name}"
              + (f"  ({len(diffs)} arrays, e.g. {diffs[0]})" if diffs else ""))
        bad += bool(diffs)
    print(f"{len(groups) - bad} of {len(groups)} tables bit-identical ({len(before)} arrays)")
    raise SystemExit(1 if bad else 0)


if __name__ == "__main__":
    main()
