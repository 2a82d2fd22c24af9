"""How often does the exact friction solve fall back to its smoothed solution, and at what cost?

    python benchmarks/friction_fallbacks.py [--robots 8] [--steps 200]
    python benchmarks/friction_fallbacks.py --endings [--robots 200] [--steps 200]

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

``--endings`` counts how every physics step's friction solve ended (its stages,
``earthworm_gym.physics.friction.STATUS_NAMES``) through ``simulate()``
(``Trajectory.friction_endings``): ``--robots`` robots (seed = robot index) for
``--steps`` control steps of 0.1 s, in held postures (a random constant target per
actuator plus Gaussian command noise of 1e-10 to 1e-3 m every control step, clipped to the
actuator range) and with uniformly random targets (docs/model.md, "Solving it").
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
    return fallbacks / (steps * int(robots.n_sub.sum())), seconds


#: command noise of the held postures of ``--endings`` (m)
ENDING_NOISE = (1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3)


def count_endings(params, target_tables) -> dict[str, int]:
    """Physics steps per friction-solve ending (``STATUS_NAMES``) of ``simulate()`` on the
    dynamic model over every ``(T, n, 2)`` target table (m, one per 0.1 s) in
    ``target_tables``."""
    from earthworm_gym import simulate
    from earthworm_gym.physics.friction import STATUS_NAMES

    counts = dict.fromkeys(STATUS_NAMES, 0)
    for targets in target_tables:
        traj = simulate(params, targets, 0.1, model="dynamic",
                        record_every=params.substeps(0.1))
        for name, c in traj.friction_endings.items():
            counts[name] += c
    return counts


def endings(robots: int, steps: int) -> None:
    """Print the friction-solve endings per drive (see the module docstring)."""
    from earthworm_gym import RobotParams
    from earthworm_gym.physics.friction import STATUS_NAMES

    p = RobotParams.default()
    n, lo, hi = p.n_segments, p.length_contracted, p.length_relaxed
    print(f"{robots} robots x {steps} control steps of 0.1 s, {p.substeps(0.1)} physics steps "
          "each: share of physics steps per friction-solve ending\n")
    print("| drive | steps | " + " | ".join(STATUS_NAMES) + " |")
    print("|---|---|" + "---|" * len(STATUS_NAMES))
    for noise in (*ENDING_NOISE, None):
        def tables(noise=noise):
            for robot in range(robots):
                rng = np.random.default_rng(robot)
                if noise is None:
                    yield rng.uniform(lo, hi, (steps, n, 2))
                else:
                    posture = rng.uniform(lo, hi, (1, n, 2))
                    yield np.clip(posture + noise * rng.standard_normal((steps, n, 2)), lo, hi)
        counts = count_endings(p, tables())
        total = sum(counts.values())
        drive = "random targets" if noise is None else f"held posture, noise {noise:g} m"
        print(f"| {drive} | {total:,} | "
              + " | ".join(f"{100 * c / total:.3f} % ({c:,})" if c else "0"
                           for c in counts.values()) + " |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=None,
                    help="robots (default 8; 200 with --endings)")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--endings", action="store_true",
                    help="count the solver's endings in held postures via simulate()")
    args = ap.parse_args()
    if args.robots is None:
        args.robots = 200 if args.endings else 8
    if args.robots < 1 or args.steps < 1:
        ap.error("--robots and --steps must be >= 1")
    if args.endings:
        endings(args.robots, args.steps)
        return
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
          f"{env.unwrapped.robots.n_sub_nominal} physics steps each, one Numba thread\n")
    print("| drive | physics steps that fell back | time per robot-step / rectilinear |")
    print("|---|---|---|")
    for name, (share, seconds) in results.items():
        print(f"| {name} | {100 * share:.2f} % | {seconds / ref:.2f} |")
    env.close()


if __name__ == "__main__":
    main()
