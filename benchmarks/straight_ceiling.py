"""How much faster than the best hand-designed straight gait can any periodic gait go?

    python benchmarks/straight_ceiling.py [--cycles 6 7 8 9] [--iterations 3000] [--seed 1]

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, nargs="+", default=[6, 7, 8, 9])
    ap.add_argument("--iterations", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    p = RobotParams.default()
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
