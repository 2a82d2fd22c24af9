"""How often does the exact friction solve fall back to its smoothed solution, and at what cost?

    python benchmarks/friction_fallbacks.py [--robots 8] [--steps 200]

``earthworm_gym.physics.friction.solve_friction`` is exact when one of its candidate active
sets passes the KKT check: the previous step's set, repaired one violation at a time; a
polish of the semismooth-Newton solution (smoothing speed ``friction_smoothing``); the
same with a finer smoothing (``FINE_SMOOTHING`` times it); projected Gauss-Seidel on the
dual. When none passes it returns the last Gauss-Seidel
iterate, and the robot batch counts the step in ``smoothed_steps``. Such a step costs the
whole chain, Gauss-Seidel's 3000 sweeps above all.

This script drives the Straight-v0 vector environment (``--robots`` robots, ``--steps``
control steps, one Numba thread) with the paper's presets, random actions, and *held
postures*: random constant actions plus Gaussian command noise of a given amplitude (in
action units), what a deterministic policy that has learned to stand does. It prints the
share of physics steps that fell back and the time per robot-step relative to the
rectilinear preset in the same run (the machine may be shared: the ratio, not the time,
is the figure).

Held postures are the hard case: tiny target changes, each re-planned, give shape rates
below the smoothing speed, where the first polish misreads the active set; the finer
smoothing resolves them. The first evaluations of a PPO run on Straight (a deterministic
policy that has not learned to crawl yet) are such postures.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numba
import numpy as np

import earthworm_gym  # noqa: F401  (registers the environments)
from earthworm_gym.policies import preset_policy


def run(env, actions_fn, steps: int) -> tuple[float, float]:
    """(share of physics steps that fell back, seconds per robot-step) over ``steps`` steps."""
    robots = env.unwrapped.robots
    obs, _ = env.reset(seed=0)
    state = None
    start = np.ones(env.num_envs, dtype=bool)
    fallbacks = 0
    t0 = time.perf_counter()
    for k in range(steps):
        action, state = actions_fn(obs, state, start, k)
        obs, *_ = env.step(action)
        start = np.zeros(env.num_envs, dtype=bool)
        fallbacks += int(robots.smoothed_steps.sum())
    seconds = (time.perf_counter() - t0) / (steps * env.num_envs)
    return fallbacks / (steps * env.num_envs * robots.n_sub), seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=8)
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args()
    if args.robots < 1 or args.steps < 1:
        ap.error("--robots and --steps must be >= 1")
    numba.set_num_threads(1)
    n = args.robots
    env = gym.make_vec("earthworm_gym/Straight-v0", num_envs=n,
                       vectorization_mode="vector_entry_point")
    params, dt = env.unwrapped.params, env.unwrapped.dt
    dim = env.single_action_space.shape[0]
    rng = np.random.default_rng(0)
    cases = {}
    for name in ("rectilinear", "sidewinding", "circular_left"):
        policy = preset_policy(name, params, dt)
        cases[f"preset {name}"] = (
            lambda obs, state, start, k, p=policy: p.predict(obs, state, start, True))
    cases["random actions"] = lambda obs, state, start, k: (
        rng.uniform(-1, 1, (n, dim)).astype(np.float32), None)
    posture = rng.uniform(-1, 1, (n, dim))
    for amp in (0.0, 1e-7, 1e-5, 1e-3):
        cases[f"held posture, noise {amp:g}"] = (
            lambda obs, state, start, k, a=amp: (
                (posture + a * rng.standard_normal((n, dim))).astype(np.float32), None))
    run(env, cases["preset rectilinear"], 5)  # compile / load the kernels
    results = {name: run(env, fn, args.steps) for name, fn in cases.items()}
    ref = results["preset rectilinear"][1]
    print(f"{n} robots x {args.steps} control steps of {dt:g} s, "
          f"{env.unwrapped.robots.n_sub} physics steps each, one Numba thread\n")
    print("| drive | physics steps that fell back | time per robot-step / rectilinear |")
    print("|---|---|---|")
    for name, (share, seconds) in results.items():
        print(f"| {name} | {100 * share:.2f} % | {seconds / ref:.2f} |")
    env.close()


if __name__ == "__main__":
    main()
