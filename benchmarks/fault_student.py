"""Can a policy learn the fault oracle's feedback? The oracle distilled by DAgger, faults unseen.

    python benchmarks/fault_student.py [--seeds 0-4] [--episodes 48] [--rounds 2]
        [--round-episodes 24] [--workers 2] [--out DIR]

``benchmarks/fault_oracle.py`` plays, at every control step, the candidate command (the
per-actuator stroke-complete rule's next one, it with one or two actuators reversed, or a
left = right per-segment pattern) whose simulated future from the true state holds the goal
line best; on the 36 held-out faults of ``agents.evaluate.faults`` it is 1.112 times the
open-loop square wave and 1.041 times the heading-feedback baseline, 27-40 mm/s faster than
the square wave on the one-sided stuck faults. It needs the simulator and knows the fault.
This script distils it into a policy that sees only what a robot could measure, as
``terrain_student.py`` does for the terrain oracle:

- the student is a small network (two tanh layers of 64, ``terrain_student.Student``) from
  StraightFault-v0's observation with ``observation_history=4`` (the last four frames of
  actuator lengths and rates, bends, the head's velocity and yaw rate, the heading error and
  offset from the goal line: encoders and an IMU; the fault is not observed, only its
  effect) to one logit per actuator (contract < 0 < relax). The oracle's candidates are
  relative to the last command it played, which the student does not observe (the
  actuators' rates show it, but for a stuck one);
- DAgger (Ross et al. 2011): round 0 labels the oracle's own episodes on StraightFault-v0's
  own fault distribution (reset seeds 1000 + k: 4 in 5 with a fault drawn from continuous
  ranges, never the held-out faults' exact values), each later round the student's own
  episodes on new seeds, every visited state labelled with the oracle's choice from it
  (seed k's rounds on reset seeds of its own, after round 0's); the student is fitted
  (binary cross-entropy) to all the labels so far, its network initialised from ``--seeds``;
- the students are evaluated as ``agents.evaluate.faults`` evaluates the learned policies:
  the 36 held-out faults and the sound robot, 2 episodes each (seeds 0 and 1), 30 s, speed
  along the line and lateral drift, beside the square wave and the heading feedback on the
  same episodes; and at a quarter of the physics step.

Costs: labelling one 30 s episode takes about 15 s on one core (143 candidates simulated 16
steps ahead per label); ``--workers`` processes label episodes side by side.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from fault_oracle import ENV_ID, FaultTeacher  # benchmarks/, beside this script
from terrain_student import Student, _buffer, _bytes, fit

import earthworm_gym  # noqa: F401  (registers the ids)
from agents.evaluate.aggregate import aggregate
from agents.evaluate.faults import EPISODE_STEPS, _policies, per_fault_metrics, policy_summary
from earthworm_gym import RobotParams

TRAIN_SEED_BASE = 1000  # training episodes: StraightFault-v0 reset seeds 1000 + k
OBSERVATION = {"observation_history": 4}


class StudentPolicy:
    """A student as a policy for ``agents.evaluate``'s rollouts: ``predict`` on a batch of
    observations (N, D) gives full-stroke commands (N, 2n)."""

    def __init__(self, student: Student) -> None:
        self.student = student

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.atleast_2d(observation)
        with torch.no_grad():
            logits = self.student(torch.as_tensor(obs, dtype=torch.float32)).numpy()
        act = np.where(logits > 0.0, 1.0, -1.0).astype(np.float32)
        return (act[0] if np.ndim(observation) == 1 else act), state


def episode(args: tuple[int, bytes | None]) -> dict[str, Any]:
    """One StraightFault-v0 episode (reset seed ``seed``), played by the teacher (no
    student) or the student, every state labelled with the teacher's choice. Returns
    observations, labels (per-actuator commands) and the speed along the line (mm/s)."""
    seed, student_bytes = args
    torch.set_num_threads(1)
    student = None if student_bytes is None else torch.load(_buffer(student_bytes),
                                                            weights_only=False)
    real = gym.make(ENV_ID, **OBSERVATION).unwrapped
    obs, _ = real.reset(seed=seed)
    teacher = FaultTeacher(OBSERVATION, real.robots.params.n_segments)
    observations, labels = [], []
    info: dict[str, Any] = {}
    command = None
    for _ in range(EPISODE_STEPS):
        first_actions, best, _ = teacher.choose(real, command)
        observations.append(obs.copy())
        labels.append(first_actions[best])
        command = first_actions[best] if student is None else student.act(obs)
        obs, *_, info = real.step(command.astype(np.float32))
    teacher.close()
    return {"obs": np.array(observations), "labels": np.array(labels), "seed": seed,
            "speed": 1e3 * info["forward_distance"] / (EPISODE_STEPS * real.dt)}


def evaluate(policy: Any, physics_dt_factor: float = 1.0, episodes: int = 2,
             observation: dict[str, Any] = OBSERVATION) -> dict[str, dict[str, list[float]]]:
    """``fault_metrics`` of ``policy`` on the sound robot and every held-out fault, the
    physics step times ``physics_dt_factor``, the environment's observation ``observation``
    (a baseline reads the default one)."""
    params = RobotParams.default()
    params = params.replace(physics_dt=params.physics_dt * physics_dt_factor)
    return per_fault_metrics(policy, observation, params, episodes, 0)


def _evaluate_job(args: tuple[str, bytes | None, float]) -> tuple[tuple[str, float], dict]:
    name, student_bytes, factor = args
    torch.set_num_threads(1)
    if student_bytes is None:  # a baseline, on the observation it was written for
        return (name, factor), evaluate(_policies({}, RobotParams.default())[name][0], factor,
                                        observation={})
    policy = StudentPolicy(torch.load(_buffer(student_bytes), weights_only=False))
    return (name, factor), evaluate(policy, factor)


def summary(metrics: dict[str, dict[str, list[float]]]) -> dict[str, float | int]:
    """:func:`agents.evaluate.faults.policy_summary` over the held-out faults, as the
    fault evaluation summarises the learned policies."""
    return policy_summary(metrics, [k for k in metrics if k != "sound"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--episodes", type=int, default=48, help="round 0: the teacher's episodes")
    ap.add_argument("--rounds", type=int, default=2, help="DAgger rounds after round 0")
    ap.add_argument("--round-episodes", type=int, default=24, help="student episodes per round")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("eval_out/fault_student"))
    a = ap.parse_args()
    for name in ("episodes", "round_episodes", "workers"):
        if getattr(a, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')} must be >= 1, got {getattr(a, name)}")
    if a.rounds < 0:
        raise SystemExit(f"--rounds must be >= 0, got {a.rounds}")
    lo, _, hi = a.seeds.partition("-")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    a.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    pool = mp.get_context("spawn").Pool(a.workers)
    results: dict[str, Any] = {"args": {k: str(v) for k, v in vars(a).items()}, "seeds": {}}
    path = a.out / "results.json"
    if path.exists():  # resume: the saved round 0 and seeds must be of the same protocol
        results = json.loads(path.read_text())
        same = ("episodes", "rounds", "round_episodes")
        saved = {k: results["args"].get(k) for k in same}
        if saved != {k: str(getattr(a, k)) for k in same}:
            raise SystemExit(f"--out {a.out} holds a run with {saved}: give the same "
                             "arguments to resume it, or another --out")
    if "baselines" not in results:
        results["baselines"] = {key[0]: m for key, m in pool.map(
            _evaluate_job, [(n, None, 1.0) for n in ("cmaes", "heading_feedback")])}
        path.write_text(json.dumps(results))
    base_path = a.out / "round0.npz"
    if base_path.exists():
        z = np.load(base_path)
        base_obs, base_labels = z["obs"], z["labels"]
    else:
        base = pool.map(episode, [(TRAIN_SEED_BASE + k, None) for k in range(a.episodes)])
        base_obs = np.concatenate([e["obs"] for e in base])
        base_labels = np.concatenate([e["labels"] for e in base])
        np.savez(base_path, obs=base_obs, labels=base_labels)
        print(f"round 0: {a.episodes} teacher episodes, {np.mean([e['speed'] for e in base]):.2f} "
              f"mm/s, {time.perf_counter() - t0:.0f} s", flush=True)
    for seed in seeds:
        if str(seed) in results["seeds"]:
            continue  # done in an earlier run: --out resumes
        next_seed = TRAIN_SEED_BASE + a.episodes + seed * a.rounds * a.round_episodes
        obs, labels = [base_obs], [base_labels]
        student = fit(base_obs, base_labels, seed)
        for r in range(1, a.rounds + 1):
            new = pool.map(episode, [(s, _bytes(student)) for s in
                                     range(next_seed, next_seed + a.round_episodes)])
            next_seed += a.round_episodes
            print(f"seed {seed} round {r}: the student's episodes "
                  f"{np.mean([e['speed'] for e in new]):.2f} mm/s, {time.perf_counter() - t0:.0f} s",
                  flush=True)
            obs += [e["obs"] for e in new]
            labels += [e["labels"] for e in new]
            student = fit(np.concatenate(obs), np.concatenate(labels), seed)
        torch.save(student, a.out / f"student_s{seed}.pt")
        evals = {key[1]: m for key, m in pool.map(
            _evaluate_job, [(f"student_s{seed}", _bytes(student), f) for f in (1.0, 0.25)])}
        results["seeds"][str(seed)] = {"metrics": evals[1.0], "quarter_step": evals[0.25]}
        print(f"seed {seed}: {summary(evals[1.0])}, "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
        path.write_text(json.dumps(results))
    pool.close()
    report(results)


def report(results: dict[str, Any]) -> None:
    """Print the per-seed table, the IQM over seeds and the baselines."""
    print("\n| policy | sound (mm/s) | over the 36 faults (mm/s) | worst fault (mm/s) | "
          "worst drift (%) | faults drifting >= 5 % |")
    print("|---|---|---|---|---|---|")
    def row(s: dict[str, Any]) -> str:
        return (f"{s['sound_speed_mm_s']:.2f} | {s['mean_speed_mm_s']:.2f} | "
                f"{s['worst_speed_mm_s']:.2f} | {s['worst_drift_pct']:.2f} | "
                f"{s['faults_over_5pct']} |")

    for name, m in results["baselines"].items():
        print(f"| {name} | {row(summary(m))}")
    for seed, r in results["seeds"].items():
        s, q = summary(r["metrics"]), summary(r["quarter_step"])
        change = 100 * (q["mean_speed_mm_s"] / s["mean_speed_mm_s"] - 1)
        print(f"| student s{seed} | {row(s)}  at a quarter step: {q['mean_speed_mm_s']:.2f} "
              f"({change:+.2f} %)")
    if len(results["seeds"]) >= 2:
        agg = aggregate([summary(r["metrics"])["mean_speed_mm_s"]
                         for r in results["seeds"].values()], rng=np.random.default_rng(0))
        low, high = agg["iqm_ci"]
        print(f"\nstudents over the faults: IQM {agg['iqm']:.2f} [{low:.2f}, {high:.2f}]")


if __name__ == "__main__":
    main()
