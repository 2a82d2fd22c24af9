"""Cost of the batched physics step: robot-steps per second for B robots in one call.

    python benchmarks/bench_physics.py [--gait rectilinear | random] [--repeats 5]

Every robot runs the chosen preset gait (a moving robot: the friction solve works), or
with ``--gait random`` a new uniformly random target for every actuator every 0.1 s
(seeded; ``--periods`` is then the duration in seconds); robot i of a batch starts 7 i
control steps into the same table (cyclically), so robots differ. Random targets are
the slow case: the plates keep changing between sticking and sliding, so the friction
active set is repaired more often;
one call of ``step_batch`` advances all B robots by one control interval of 0.1 s
(``physics_dt`` substeps each). Reported: microseconds per robot-step (one physics
step of one robot) and robot-steps per second, single-threaded and on all cores, and
the parallel speed-up as a ratio measured in the same run. Best of ``--repeats``.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from earthworm_gym import RobotParams, gaits
from earthworm_gym.physics.dynamics import MODELS, make_contact_state, step_batch
from earthworm_gym.simulate import relaxed_state


def measure(params: RobotParams, targets: np.ndarray, batch: int, model: str, threads: int,
            repeats: int) -> float:
    """Best wall time per robot-step (s) over ``repeats`` runs of the whole target table."""
    numba.set_num_threads(threads)
    dt = 0.1
    n_sub = params.substeps(dt)
    h = dt / n_sub
    body0, plan0 = relaxed_state(params)
    phys = np.tile(params.to_array(), (batch, 1))
    diss = np.zeros(batch)
    bad = np.zeros(batch, dtype=np.int64)
    n = params.n_segments  # observables, written at the end of every call
    obs = (np.empty((batch, 2 * n)), np.empty((batch, 2 * n)), np.empty((batch, n + 1)),
           np.empty((batch, n + 1, 2)), np.empty((batch, 6)))
    # robot i starts 7 i control steps into the table (cyclically): robots in different
    # phases, as in a vector environment; identical robots would let the branch
    # predictor learn one robot's pattern from the others and flatter the batch figures
    T = len(targets)
    flat = targets.reshape(T, -1)
    tg = np.ascontiguousarray(np.stack([np.roll(flat, -7 * i, axis=0) for i in range(batch)],
                                       axis=1))
    best = np.inf
    for _ in range(repeats):
        body = np.tile(body0, (batch, 1))
        plan = np.tile(plan0, (batch, 1, 1))
        contact = make_contact_state(batch, params.n_segments)
        t0 = time.perf_counter()
        for t in range(len(tg)):
            step_batch(phys, body, plan, tg[t], h, n_sub, MODELS[model], diss, bad, contact, *obs)
        best = min(best, time.perf_counter() - t0)
    return best / (len(tg) * n_sub * batch)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--gait", default="rectilinear", help="a preset name or 'random'")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--periods", type=float, default=1.0)
    args = ap.parse_args()
    params = RobotParams.default()
    if args.gait == "random":
        steps = max(2, round(args.periods / 0.1))
        rng = np.random.default_rng(0)
        targets = rng.uniform(params.length_contracted, params.length_relaxed,
                              (steps, 2 * params.n_segments))
    else:
        targets = gaits.preset(args.gait, params).targets(params, 0.1, args.periods)
    cores = numba.config.NUMBA_NUM_THREADS
    measure(params, targets[:2], 2, "dynamic", 1, 1)  # compile
    measure(params, targets[:2], 2, "kinematic", 1, 1)
    print(f"n_segments = {params.n_segments}, physics_dt = {params.physics_dt * 1e3:g} ms, "
          f"gait = {args.gait}, {cores} core(s)\n")
    print("| model | robots per call | threads | us per robot-step | robot-steps/s | speed-up |")
    print("|---|---|---|---|---|---|")
    for model in ("dynamic", "kinematic"):
        for batch in (1, 64, 1024):
            one = measure(params, targets, batch, model, 1, args.repeats)
            print(f"| {model} | {batch} | 1 | {one * 1e6:.3f} | {1 / one:,.0f} | 1.00 |")
            if cores > 1:
                many = measure(params, targets, batch, model, cores, args.repeats)
                print(f"| {model} | {batch} | {cores} | {many * 1e6:.3f} | {1 / many:,.0f} | "
                      f"{one / many:.2f} |")
    numba.set_num_threads(cores)


if __name__ == "__main__":
    main()
