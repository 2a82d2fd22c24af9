"""Is a policy's sensitivity to the physics step the integrator's or the closed loop's?

    python benchmarks/open_loop_replay.py --task waypoint [--policy PATH] [--seed 3] [--steps 150]

``agents.evaluate --check-physics-dt`` re-runs a policy, closed loop, at a quarter of the
physics step. A large change there has two possible causes: the physics is not converged
for the motions the policy uses, or the policy turns rounding-level differences into
different paths. This script separates them: it records the policy's actions for one
episode at the default step, then replays those actions open loop at h, h/2, h/4 and h/8
and prints the head pose after 5, 10 and 15 s. Converged open-loop poses mean the step is
fine and the closed loop is what amplifies.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import earthworm_gym  # noqa: F401  (registers the environments)
from agents.evaluate import Policy, default_policy_path, load_learned_policy
from agents.tasks import TASKS, task_spec


def run(task: str, env_kwargs: dict[str, Any], seed: int, steps: int, policy: Policy | None = None,
        actions: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One episode of at most ``steps`` control steps, closed loop (``policy``) or replaying
    ``actions`` (steps, 2n): (actions taken (T, 2n), head poses x m, y m, heading rad (T, 3))."""
    env = gym.make_vec(task_spec(task).env_id, num_envs=1, vectorization_mode="vector_entry_point",
                       max_episode_steps=steps + 1, **env_kwargs)
    obs, _ = env.reset(seed=seed)
    taken, poses = [], []
    for t in range(steps):
        if actions is None:
            a, _ = policy.predict(obs, None, np.array([t == 0]), deterministic=True)
        else:
            a = actions[t:t + 1]
        taken.append(np.asarray(a[0], dtype=np.float64))
        obs, _, terminated, truncated, info = env.step(a)
        poses.append((info["head_x"][0], info["head_y"][0], info["head_heading"][0]))
        if terminated[0] or truncated[0]:
            break
    env.close()
    return np.array(taken), np.array(poses)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", choices=tuple(TASKS), required=True)
    ap.add_argument("--policy", type=Path, default=None, help="default: the pretrained one")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--steps", type=int, default=150)
    args = ap.parse_args()
    path = args.policy or default_policy_path(args.task)
    policy, kwargs, _ = load_learned_policy(args.task, path, log=lambda *a: None)
    params = kwargs["params"]
    actions, closed = run(args.task, kwargs, args.seed, args.steps, policy=policy)
    marks = [k for k in (49, 99, 149) if k < len(actions)]
    print(f"{path}, seed {args.seed}, {len(actions)} steps recorded closed loop at "
          f"physics_dt = {params.physics_dt * 1e3:g} ms\n")
    print("| physics_dt | " + " | ".join(f"head x, y (m), heading (rad) at {(k + 1) / 10:g} s"
                                         for k in marks) + " |")
    print("|---|" + "---|" * len(marks))
    for factor in (1, 2, 4, 8):
        kw = dict(kwargs, params=params.replace(physics_dt=params.physics_dt / factor))
        _, poses = run(args.task, kw, args.seed, len(actions), actions=actions)
        cells = " | ".join(f"{poses[k, 0]:.4f}, {poses[k, 1]:.4f}, {poses[k, 2]:.4f}" for k in marks)
        print(f"| h/{factor} | {cells} |")


if __name__ == "__main__":
    main()
