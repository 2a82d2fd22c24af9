"""How much faster than the best hand-designed straight gait can any periodic gait go?

    python benchmarks/straight_ceiling.py [--cycles 6 7 8 9] [--iterations 3000] [--seed 1]
    python benchmarks/straight_ceiling.py --feedback

The straight task's bar is "the learned gait is at least as fast as the best grid-searched
hand-designed gait". This script bounds what any open-loop periodic gait on the 0.1 s
control grid can reach near that gait, on the dynamic model: for each cycle length L
(control steps), a (1+1) evolution strategy over the (L, n) table of per-segment targets
(left = right, so the gait goes straight) starts from the square wave (L/2 steps
contracted, the rest relaxed) and keeps every improvement. It also reports the best
*uniform* waveform (every segment the same target sequence, L free values).

Speed: centre-of-mass displacement over 5 cycles after 2 settling cycles, divided by the
time (the convention of ``agents.gait_search``, so the numbers are comparable with its
table). A local search gives a lower bound on the ceiling, not the ceiling itself.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from agents.tasks import task_spec
from earthworm_gym import RobotParams, simulate

DT = 0.1  # s, the registered environments' control period
SETTLE, MEASURE = 2, 5  # cycles


def speed_mm_s(params: RobotParams, table: np.ndarray) -> float:
    """Speed (mm/s) of the periodic gait ``table`` (L, n) of actions in [-1, 1] (left = right)."""
    lmax, lmin = params.length_relaxed, params.length_contracted
    targets = lmax - (1.0 - np.clip(table, -1.0, 1.0)) * (lmax - lmin) / 2.0
    seq = np.tile(targets, (SETTLE + MEASURE, 1))
    tr = simulate(params, np.repeat(seq[:, :, None], 2, axis=2), DT,
                  record_every=params.substeps(DT))
    d = tr.com_xy[-1] - tr.com_xy[SETTLE * len(table)]
    return 1e3 * float(np.linalg.norm(d)) / (MEASURE * len(table) * DT)


def local_search(params: RobotParams, start: np.ndarray, iterations: int,
                 rng: np.random.Generator, uniform: bool) -> tuple[float, np.ndarray]:
    """(1+1)-ES from ``start`` (L, n): mutate 15 % of the entries (or, ``uniform``, whole
    rows), keep improvements; the step size shrinks by 0.7 every 500 iterations."""
    best_u = start.copy()
    best = speed_mm_s(params, best_u)
    sigma = 0.3
    for it in range(iterations):
        if uniform:
            step = np.repeat(rng.standard_normal((len(start), 1)), start.shape[1], axis=1)
            mask = rng.random((len(start), 1)) < 0.3
        else:
            step = rng.standard_normal(start.shape)
            mask = rng.random(start.shape) < 0.15
        cand = np.clip(best_u + mask * sigma * step, -1.0, 1.0)
        s = speed_mm_s(params, cand)
        if s > best:
            best, best_u = s, cand
        if it % 500 == 499:
            sigma *= 0.7
    return best, best_u


def feedback_speed_mm_s(params: RobotParams, lo: float, hi: float, seconds: float = 30.0) -> float:
    """Speed (mm/s) over one episode of the stroke-complete rule with thresholds ``lo``,
    ``hi`` (fractions of the stroke), centre of mass along the goal / episode time."""
    import gymnasium as gym

    import earthworm_gym  # noqa: F401  (registers the ids)

    steps = int(round(seconds / DT))
    env = gym.make(task_spec("straight").env_id, params=params, dt=DT,
                   max_episode_steps=steps).unwrapped
    env.reset(seed=0)
    lmin, stroke = params.length_contracted, params.stroke
    info = {}
    for _ in range(steps):
        # a function of the observation alone (lengths, and the direction of travel that
        # the observed rates give): no memory
        s, rate = env.robots.s[0], env.robots.sdot[0].mean()
        if rate < 0.0:  # contracting: relax once every actuator is within lo of l_min
            command = 1.0 if s.max() <= lmin + lo * stroke else -1.0
        elif rate > 0.0:  # relaxing: contract once every actuator is within hi of l_max
            command = -1.0 if s.min() >= lmin + (1.0 - hi) * stroke else 1.0
        else:  # at rest: go the other way
            command = -1.0 if s.mean() > lmin + 0.5 * stroke else 1.0
        *_, info = env.step(np.full(env.action_space.shape, command, dtype=np.float32))
    return 1e3 * info["forward_distance"] / (steps * DT)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, nargs="+", default=[6, 7, 8, 9])
    ap.add_argument("--iterations", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--feedback", action="store_true",
                    help="the closed-loop stroke-complete rule instead of the search")
    args = ap.parse_args()
    p = RobotParams.default()
    if args.feedback:
        fractions = (0.0, 0.05, 0.1, 0.2, 0.3)
        print(f"dynamic model, dt = {DT} s, one 30 s episode; rows lo, columns hi "
              "(fractions of the stroke)\n")
        print("| lo \\ hi | " + " | ".join(f"{h:g}" for h in fractions) + " |")
        print("|---|" + "---|" * len(fractions))
        for lo in fractions:
            row = [f"{feedback_speed_mm_s(p, lo, hi):.2f}" for hi in fractions]
            print(f"| {lo:g} | " + " | ".join(row) + " |", flush=True)
        return
    rng = np.random.default_rng(args.seed)
    print(f"dynamic model, dt = {DT} s, {args.iterations} iterations per search, seed {args.seed}\n")
    print("| cycle (s) | square wave (mm/s) | best uniform waveform | best per-segment table | wall s |")
    print("|---|---|---|---|---|")
    for L in args.cycles:
        t0 = time.perf_counter()
        square = np.repeat(np.array([-1.0] * (L // 2) + [1.0] * (L - L // 2))[:, None],
                           p.n_segments, axis=1)
        sq = speed_mm_s(p, square)
        uni, _ = local_search(p, square, args.iterations // 2, rng, uniform=True)
        seg, _ = local_search(p, square, args.iterations, rng, uniform=False)
        print(f"| {L * DT:.1f} | {sq:.2f} | {uni:.2f} | {seg:.2f} | {time.perf_counter() - t0:.0f} |",
              flush=True)


if __name__ == "__main__":
    main()
