"""Can a policy learn the feedback the terrain oracle shows exists? The oracle distilled by DAgger.

    python benchmarks/terrain_student.py [--seeds 0-4] [--episodes 24] [--rounds 2]
        [--round-episodes 12] [--no-floor] [--workers 2] [--out DIR]

``benchmarks/terrain_oracle.py`` plays, at every control step, the full-stroke pattern (each
segment contracting or relaxing, left = right) whose simulated future from the true state on
the true floor gets furthest: 1.8 % faster than the 0.8 s square wave on StraightTerrain-v0's
evaluation floors, 4 % on its stripes. It needs the simulator. This script asks whether a
policy that sees only the observation can do what it does, the teacher-student scheme of
legged locomotion (a privileged teacher distilled into a student, Lee et al. 2020; here the
teacher is the planner itself):

- the student is a small network (two tanh layers of 64) from StraightTerrain-v0's
  observation to one logit per segment (contract < 0 < relax), with the floor under each
  plate observed (``observe_floor=True``, a privileged sensor; ``--no-floor``: without it,
  with ``observation_history=4`` instead, what a robot's encoders and IMU give);
- DAgger (Ross et al. 2011): round 0 labels the oracle's own episodes on training floors
  (StraightTerrain-v0 reset seeds 1000 + k, never the evaluation floors 0-19), each later
  round the student's own episodes on new training floors, every visited state labelled
  with the oracle's choice from it (seed k's rounds on floors of its own, after round 0's);
  the student is fitted (binary cross-entropy) to all the labels so far, its network
  initialised from ``--seeds``;
- the students are evaluated on the evaluation floors 0-19 against the square wave (the
  robust open-loop baseline) and the oracle (``terrain_oracle.py``'s numbers).

Costs: the oracle simulates 64 patterns 16 steps ahead for each label, about 12 s per 30 s
episode on one core; ``--workers`` processes label episodes side by side.
"""

from __future__ import annotations

import argparse
import itertools
import json
import multiprocessing as mp
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from terrain_oracle import EPISODE_STEPS, stroke_rule  # benchmarks/, beside this script

import earthworm_gym  # noqa: F401  (registers the ids)

ENV_ID = "earthworm_gym/StraightTerrain-v0"
HORIZON, AVERAGE = 16, 8  # terrain_oracle.py's defaults
TRAIN_FLOOR_BASE = 1000   # training floors: reset seeds 1000 + k; evaluation floors: 0-19


def env_kwargs(floor: bool) -> dict[str, Any]:
    return {"observe_floor": True} if floor else {"observation_history": 4}


class Teacher:
    """The oracle's choice from a robot's state: index of the best of the 2^n patterns."""

    def __init__(self, n: int, kwargs: dict[str, Any]) -> None:
        self.patterns = np.array(list(itertools.product([-1.0, 1.0], repeat=n)))
        k = len(self.patterns)
        self.vec = gym.make_vec(ENV_ID, num_envs=k, vectorization_mode="vector_entry_point",
                                max_episode_steps=10 ** 9, **kwargs).unwrapped
        self.vec.reset(seed=[0] * k)

    def choose(self, real: Any, rule_pattern: np.ndarray | None = None,
               margin: float = 0.0) -> int:
        """The best pattern's index; with ``rule_pattern``, that pattern's index whenever
        its score is within ``margin`` (m, summed over the scoring window) of the best."""
        state = real.get_state()
        for j in range(len(self.patterns)):
            self.vec.set_state(j, state)
        command = self.patterns.copy()
        score = np.zeros(len(command))
        params = real.robots.params
        for j in range(HORIZON):
            if j > 0:
                command = stroke_rule(self.vec.robots.s, command, params)
            *_, info = self.vec.step(np.repeat(command, 2, axis=1).astype(np.float32))
            if j >= HORIZON - AVERAGE:
                score += info["forward_distance"]
        best = int(np.argmax(score))
        if rule_pattern is not None:
            r = int(np.flatnonzero((self.patterns == rule_pattern).all(axis=1))[0])
            if score[r] >= score[best] - margin:
                return r
        return best


class Student(torch.nn.Module):
    def __init__(self, obs_dim: int, n: int, mean: np.ndarray, std: np.ndarray) -> None:
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))
        self.net = torch.nn.Sequential(torch.nn.Linear(obs_dim, 64), torch.nn.Tanh(),
                                       torch.nn.Linear(64, 64), torch.nn.Tanh(),
                                       torch.nn.Linear(64, n))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net((obs - self.mean) / self.std)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Per-segment commands in {-1, +1} (n,) for one observation."""
        with torch.no_grad():
            logits = self(torch.as_tensor(obs[None], dtype=torch.float32))[0].numpy()
        return np.where(logits > 0.0, 1.0, -1.0)


def episode(args: tuple[int, bytes | None, bool, bool, float | None]) -> dict[str, Any]:
    """One episode on floor ``seed``: played by the teacher (no student) or the student,
    every state labelled with the teacher's choice when ``label`` (``margin`` not None: the
    per-segment stroke-complete rule's continuation of the last commands whenever it is
    within ``margin`` of the best). Returns observations, labels (per-segment commands) and
    the speed (mm/s)."""
    seed, student_bytes, floor, label, margin = args
    torch.set_num_threads(1)
    student = None if student_bytes is None else torch.load(_buffer(student_bytes),
                                                            weights_only=False)
    if student is not None and not label:
        return {"obs": np.empty((0,)), "labels": np.empty((0,)), "seed": seed,
                "speed": student_speed(student, seed, floor)}
    real = gym.make(ENV_ID, **env_kwargs(floor)).unwrapped
    obs, _ = real.reset(seed=seed)
    n = real.robots.params.n_segments
    teacher = Teacher(n, env_kwargs(floor))
    observations, labels = [], []
    info: dict[str, Any] = {}
    last = np.ones(n)  # at rest, relaxed: the rule contracts first
    for _ in range(EPISODE_STEPS):
        rule = None if margin is None else stroke_rule(real.robots.s.reshape(1, -1),
                                                      last[None], real.robots.params)[0]
        best = teacher.patterns[teacher.choose(real, rule, margin or 0.0)]
        observations.append(obs.copy())
        labels.append(best)
        command = best if student is None else student.act(obs)
        last = command
        obs, *_, info = real.step(np.repeat(command, 2).astype(np.float32))
    return {"obs": np.array(observations), "labels": np.array(labels), "seed": seed,
            "speed": 1e3 * info["forward_distance"] / (EPISODE_STEPS * real.dt)}


def student_speed(student: Student, seed: int, floor: bool,
                  physics_dt_factor: float = 1.0) -> float:
    """Speed (mm/s) of ``student`` on floor ``seed``, the physics step divided by
    ``physics_dt_factor``."""
    kwargs = env_kwargs(floor)
    if physics_dt_factor != 1.0:
        from earthworm_gym import RobotParams

        params = RobotParams.default()
        kwargs["params"] = params.replace(physics_dt=params.physics_dt / physics_dt_factor)
    env = gym.make(ENV_ID, **kwargs).unwrapped
    obs, _ = env.reset(seed=seed)
    info: dict[str, Any] = {}
    for _ in range(EPISODE_STEPS):
        obs, *_, info = env.step(np.repeat(student.act(obs), 2).astype(np.float32))
    return 1e3 * info["forward_distance"] / (EPISODE_STEPS * env.dt)


def _buffer(data: bytes):  # noqa: ANN202
    import io

    return io.BytesIO(data)


def _bytes(student: Student) -> bytes:
    import io

    buf = io.BytesIO()
    torch.save(student, buf)
    return buf.getvalue()


def fit(obs: np.ndarray, labels: np.ndarray, seed: int, epochs: int = 60) -> Student:
    torch.manual_seed(seed)
    n = labels.shape[1]
    student = Student(obs.shape[1], n, obs.mean(axis=0), obs.std(axis=0) + 1e-6)
    opt = torch.optim.Adam(student.parameters(), lr=1e-3)
    x = torch.as_tensor(obs, dtype=torch.float32)
    y = torch.as_tensor((labels > 0).astype(np.float32))
    rng = np.random.default_rng(seed)
    loss_fn = torch.nn.BCEWithLogitsLoss()
    for _ in range(epochs):
        order = rng.permutation(len(x))
        for s in range(0, len(x), 256):
            idx = torch.as_tensor(order[s:s + 256])
            loss = loss_fn(student(x[idx]), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        agree = float(((student(x) > 0).float() == y).float().mean())
    print(f"  fitted on {len(x)} states: per-segment agreement {agree:.4f}", flush=True)
    return student


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--episodes", type=int, default=24, help="round 0: the teacher's episodes")
    ap.add_argument("--rounds", type=int, default=2, help="DAgger rounds after round 0")
    ap.add_argument("--round-episodes", type=int, default=12, help="student episodes per round")
    ap.add_argument("--no-floor", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--prefer-rule", type=float, default=None, metavar="M",
                    help="label the stroke-complete rule's continuation when within M (m, "
                         "summed over the scoring window) of the best pattern")
    ap.add_argument("--out", type=Path, default=Path("eval_out/terrain_student"))
    ap.add_argument("--quarter-step", action="store_true",
                    help="only re-evaluate the students saved in --out at a quarter of the "
                         "physics step (adds them to its results.json)")
    a = ap.parse_args()
    if a.quarter_step:
        path = a.out / "results.json"
        results = json.loads(path.read_text())
        results["quarter_step"] = {}
        for seed in results["seeds"]:
            student = torch.load(a.out / f"student_s{seed}.pt", weights_only=False)
            speeds = [student_speed(student, f, results["floor_observed"], 4.0)
                      for f in range(20)]
            change = np.abs(np.array(speeds) / np.array(results["seeds"][seed]) - 1.0)
            print(f"seed {seed}: at a quarter physics step {np.mean(speeds):.2f} mm/s, "
                  f"{int((change >= 0.02).sum())} of 20 floors change by 2 % or more",
                  flush=True)
            results["quarter_step"][seed] = speeds
        path.write_text(json.dumps(results, indent=1))
        return
    lo, _, hi = a.seeds.partition("-")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    floor = not a.no_floor
    a.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    pool = mp.get_context("spawn").Pool(a.workers)
    base = pool.map(episode, [(TRAIN_FLOOR_BASE + k, None, floor, True, a.prefer_rule)
                               for k in range(a.episodes)])
    print(f"round 0: {a.episodes} teacher episodes, {np.mean([e['speed'] for e in base]):.2f} "
          f"mm/s, {time.perf_counter() - t0:.0f} s", flush=True)
    results: dict[str, Any] = {"floor_observed": floor, "seeds": {}}
    for seed in seeds:
        # each seed's own training floors, whichever seeds this run covers
        next_floor = TRAIN_FLOOR_BASE + a.episodes + seed * a.rounds * a.round_episodes
        data = list(base)
        student = fit(np.concatenate([e["obs"] for e in data]),
                      np.concatenate([e["labels"] for e in data]), seed)
        for r in range(1, a.rounds + 1):
            floors = range(next_floor, next_floor + a.round_episodes)
            next_floor += a.round_episodes
            new = pool.map(episode, [(f, _bytes(student), floor, True, a.prefer_rule)
                                        for f in floors])
            print(f"seed {seed} round {r}: the student's episodes {np.mean([e['speed'] for e in new]):.2f}"
                  f" mm/s, {time.perf_counter() - t0:.0f} s", flush=True)
            data += new
            student = fit(np.concatenate([e["obs"] for e in data]),
                          np.concatenate([e["labels"] for e in data]), seed)
        evals = pool.map(episode, [(f, _bytes(student), floor, False, None) for f in range(20)])
        speeds = [e["speed"] for e in evals]
        print(f"seed {seed}: evaluation floors 0-19 {np.mean(speeds):.2f} mm/s", flush=True)
        results["seeds"][str(seed)] = speeds
        torch.save(student, a.out / f"student_s{seed}.pt")
        (a.out / "results.json").write_text(json.dumps(results, indent=1))
    pool.close()


if __name__ == "__main__":
    main()
