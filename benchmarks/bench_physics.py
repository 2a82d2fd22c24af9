"""Cost of the batched physics step: robot-steps per second for B robots in one call.

    python benchmarks/bench_physics.py [--gait rectilinear | random] [--repeats 5]
    python benchmarks/bench_physics.py --terrain patches   # terrain against flat, a ratio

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

``--terrain KIND`` (a generator of :mod:`earthworm_gym.terrain`) times the dynamic model
on the flat floor and with every robot on its own draw of that kind (seeded), kept as the
environments keep it (nodes computed on the fly) and as its explicit grid, one thread,
alternating run by run, and prints the ratios terrain / flat per batch size.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from earthworm_gym import RobotParams, gaits
from earthworm_gym.physics.dynamics import MODELS, make_contact_state, step_batch
from earthworm_gym.physics.terrain import flat_floor
from earthworm_gym.simulate import relaxed_state
from earthworm_gym.terrain import terrain_from_spec

#: the floor layouts of ``--terrain``: each robot's draw as the environments keep it
#: (header and payload, nodes computed on the fly) or the explicit grid of the same draw
LAYOUTS = ("drawn", "grid")


def terrain_floor(kind: str, batch: int, layout: str = "drawn"
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kernels' floor arrays with robot i on draw i of generator ``kind`` (seed 0), in
    ``layout`` (:data:`LAYOUTS`)."""
    generator = terrain_from_spec(kind, "--terrain")
    rng = np.random.default_rng(0)
    draws = [generator.draw(rng) for _ in range(batch)]
    if layout == "grid":
        fields = [d.field() for d in draws]
        return (np.stack([f.grid for f in fields]), np.stack([f.geom for f in fields]),
                np.arange(batch))
    # as RobotBatch keeps them: each payload in grids[i, :, 0], padded
    grids = np.ones((batch, max(d.payload.shape[0] for d in draws), 1))
    for i, d in enumerate(draws):
        grids[i, :d.payload.shape[0], 0] = d.payload
    return grids, np.stack([d.geom for d in draws]), np.arange(batch)


def measure(params: RobotParams, targets: np.ndarray, batch: int, model: str, threads: int,
            repeats: int, floor: tuple[np.ndarray, ...] | None = None) -> float:
    """Best wall time per robot-step (s) over ``repeats`` runs of the whole target table,
    on ``floor`` (the kernels' floor arrays; default flat)."""
    floor = flat_floor(batch) if floor is None else floor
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
            step_batch(phys, body, plan, tg[t], h, n_sub, MODELS[model], diss, bad, contact, *obs,
                       *floor)
        best = min(best, time.perf_counter() - t0)
    return best / (len(tg) * n_sub * batch)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--gait", default="rectilinear", help="a preset name or 'random'")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--periods", type=float, default=1.0)
    ap.add_argument("--terrain", default=None,
                    help="a terrain generator kind (patches, stripes, gradient, gap)")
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
    if args.terrain is not None:
        compare_terrain(params, targets, args.terrain, args.repeats)
        return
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


def compare_terrain(params: RobotParams, targets: np.ndarray, kind: str, repeats: int) -> None:
    """Print flat and terrain costs of the dynamic model (each floor layout), interleaved,
    and their ratios."""
    measure(params, targets[:2], 2, "dynamic", 1, 1)
    for layout in LAYOUTS:
        measure(params, targets[:2], 2, "dynamic", 1, 1, terrain_floor(kind, 2, layout))
    print(f"dynamic model, 1 thread, each robot on its own '{kind}' field (seed 0): drawn "
          "(the environments' layout) and its explicit grid\n")
    print("| robots per call | flat us per robot-step | drawn | grid | ratio drawn / flat "
          "| ratio grid / flat |")
    print("|---|---|---|---|---|---|")
    for batch in (1, 64):
        floors = {layout: terrain_floor(kind, batch, layout) for layout in LAYOUTS}
        flat = np.inf
        best = dict.fromkeys(LAYOUTS, np.inf)
        for _ in range(repeats):  # alternate, so that load changes hit all alike
            flat = min(flat, measure(params, targets, batch, "dynamic", 1, 1))
            for layout, floor in floors.items():
                best[layout] = min(best[layout],
                                   measure(params, targets, batch, "dynamic", 1, 1, floor))
        drawn, grid = best["drawn"], best["grid"]
        print(f"| {batch} | {flat * 1e6:.3f} | {drawn * 1e6:.3f} | {grid * 1e6:.3f} "
              f"| {drawn / flat:.3f} | {grid / flat:.3f} |")


if __name__ == "__main__":
    main()
