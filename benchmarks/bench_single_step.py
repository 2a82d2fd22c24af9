"""Where the single environment's step time goes: physics kernel against the Python side.

    python benchmarks/bench_single_step.py [--steps 20000] [--rounds 3] [--seed 0]

One ``gym.make("earthworm_gym/Straight-v0")`` episode stream with a new uniform random
action every step (the slow case for the friction solver, as in ``bench_env.py``),
then, replaying the same targets from the same start, the physics call alone: one
``step_serial`` per control step with B = 1 on this thread, exactly what ``env.step``
calls. The difference is the Python side (the action's shape check, the three other
Numba calls of a step: action-to-target, the task's step kernel and ``kernels.assemble``
for observation, reward and info row; the info dict of Python scalars, the ``gym.make``
wrappers). Swimmer-v5 (``gym.make``, random actions) is timed in the
same rounds when MuJoCo is installed. Rounds alternate the three measurements; the best
round of each is printed (the machine may be shared). Nothing is asserted.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import earthworm_gym  # noqa: F401  (registers the ids)
from earthworm_gym.physics.dynamics import finish_deferred, step_serial


def env_step_us(actions: np.ndarray, seed: int) -> tuple[float, np.ndarray]:
    """Mean us per ``env.step`` over ``actions``; also the targets (T, 2n) it commanded."""
    env = gym.make("earthworm_gym/Straight-v0", max_episode_steps=len(actions) + 1)
    env.reset(seed=seed)
    robots = env.unwrapped._robots
    targets = np.empty((len(actions), robots.n_actuators))
    t0 = time.perf_counter()
    for t in range(len(actions)):
        env.step(actions[t])
    elapsed = time.perf_counter() - t0
    # the targets again, outside the timed loop: same episode, same actions
    env.reset(seed=seed)
    for t in range(len(actions)):
        env.step(actions[t])
        targets[t] = robots.targets[0]
    env.close()
    return 1e6 * elapsed / len(actions), targets


def kernel_us(targets: np.ndarray, seed: int) -> float:
    """Mean us per ``step_serial`` call (B = 1, this thread) replaying ``targets``."""
    env = gym.make("earthworm_gym/Straight-v0").unwrapped
    env.reset(seed=seed)
    args = env._robots.kernel_args()
    before, after = args[:3], args[4:]  # around the targets (argument 3), replayed here
    tg = np.ascontiguousarray(targets.reshape(len(targets), 1, -1))
    t0 = time.perf_counter()
    for t in range(len(tg)):
        if step_serial(*before, tg[t], *after):  # a rare friction case: finished as env.step does
            finish_deferred(*before, tg[t], *after)
    return 1e6 * (time.perf_counter() - t0) / len(tg)


def swimmer_us(steps: int, seed: int) -> float | None:
    try:
        env = gym.make("Swimmer-v5")
    except Exception:  # noqa: BLE001  (no mujoco: skip)
        return None
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    acts = rng.uniform(-1, 1, (steps,) + env.action_space.shape).astype(np.float32)
    t0 = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    elapsed = time.perf_counter() - t0
    env.close()
    return 1e6 * elapsed / steps


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.steps < 10 or args.rounds < 1:
        ap.error("--steps must be >= 10 and --rounds >= 1")
    rng = np.random.default_rng(args.seed)
    actions = rng.uniform(-1, 1, (args.steps, 12)).astype(np.float32)
    env_step_us(actions[:200], args.seed)  # compile / warm up
    best_env = best_kernel = best_swim = np.inf
    for _ in range(args.rounds):
        us, targets = env_step_us(actions, args.seed)
        best_env = min(best_env, us)
        best_kernel = min(best_kernel, kernel_us(targets, args.seed))
        sw = swimmer_us(args.steps, args.seed)
        if sw is not None:
            best_swim = min(best_swim, sw)
    print(f"Straight-v0 env.step (gym.make, random actions): {best_env:.1f} us")
    print(f"  physics call step_serial (B = 1):             {best_kernel:.1f} us")
    print(f"  Python side (the difference):                  {best_env - best_kernel:.1f} us")
    if np.isfinite(best_swim):
        print(f"Swimmer-v5 env.step (gym.make, random actions):  {best_swim:.1f} us")
        print(f"ratio Swimmer / ours (> 1: ours faster):         {best_swim / best_env:.2f}")


if __name__ == "__main__":
    main()
