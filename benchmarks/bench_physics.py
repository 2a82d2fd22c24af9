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

``--actions KIND [KIND ...]`` (``benchmarks/action_kinds.py``: uniform, gaussian, pink,
held, policy) instead times action series: every robot its own series of ``--periods``
seconds (default 20 s, 200 control steps) in action units, drawn before timing and
mapped to target lengths by the environments' own mapping
(:func:`earthworm_gym.physics.actuator.command_targets`: -1 fully contracted, +1
relaxed), every robot from rest; ``--threads`` threads (default 1), ``--batches`` robots
per call (default 1 and 64), the kinds alternating within each of ``--repeats`` rounds.
Printed per kind: microseconds per robot physics step and the ratio to ``uniform`` in
the same run, and (dynamic model) how the friction solve ended, counted on
:data:`ENDINGS_ROBOTS` robots' series through :func:`earthworm_gym.simulate` (untimed).
Uniform actions give targets of ``--gait random``'s distribution.

    python benchmarks/bench_physics.py --actions uniform gaussian pink held policy
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np
from action_kinds import (
    MIN_STEPS,
    REFERENCE_KIND,
    action_series,
    add_actions_argument,
    record_policy_actions,
    resolve_kinds,
)

from earthworm_gym import RobotParams, gaits, simulate
from earthworm_gym.physics.actuator import command_targets
from earthworm_gym.physics.dynamics import (
    MODELS,
    STEP_KERNELS,
    finish_deferred,
    make_contact_state,
)
from earthworm_gym.physics.friction import STATUS_NAMES
from earthworm_gym.simulate import relaxed_state
from earthworm_gym.terrain import terrain_from_spec

#: Control interval of the benchmarks' tables, s (the environments' default ``dt``).
DT_CONTROL = 0.1

#: Robot i of a batch starts ROBOT_PHASE_STEP * i control steps into a shared target
#: table (cyclically): robots in different phases, as in a vector environment.
ROBOT_PHASE_STEP = 7

#: Default duration of an ``--actions`` series, s: 200 control steps, the shipped Straight
#: policy's training episode.
ACTIONS_SECONDS = 20.0

#: Robots per call of the default table, and of the ratios of --actions and --terrain.
TABLE_BATCHES = [1, 64, 1024]
RATIO_BATCHES = [1, 64]

#: Robots whose series (of each kind) are run through ``simulate`` to count the friction
#: solve's endings (untimed; a statistic of the kind, not of the batch).
ENDINGS_ROBOTS = 8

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


def robot_tables(targets: np.ndarray, batch: int) -> np.ndarray:
    """``(T, batch, 2n)`` per-robot targets from one shared table ``(T, n, 2)`` or
    ``(T, 2n)``: robot i starts :data:`ROBOT_PHASE_STEP` i control steps into it
    (cyclically)."""
    T = len(targets)
    flat = targets.reshape(T, -1)
    return np.ascontiguousarray(np.stack(
        [np.roll(flat, -ROBOT_PHASE_STEP * i, axis=0) for i in range(batch)], axis=1))


def action_targets(params: RobotParams, actions: np.ndarray) -> np.ndarray:
    """Target lengths (m) of actions ``(T, B, 2n)`` in [-1, 1], mapped as the environments
    map them (:func:`earthworm_gym.physics.actuator.command_targets`)."""
    flat = np.ascontiguousarray(actions.reshape(-1, actions.shape[-1]), dtype=np.float64)
    targets, clipped = np.empty_like(flat), np.empty_like(flat)
    change_sq = np.empty(len(flat))
    if not command_targets(flat, np.ones_like(flat), clipped, targets, change_sq,
                           params.length_contracted, params.length_relaxed):
        raise ValueError("action series with NaN or infinite entries")
    return targets.reshape(actions.shape)


def measure(params: RobotParams, targets: np.ndarray, batch: int, model: str, threads: int,
            repeats: int, floor: tuple[np.ndarray, ...] | None = None) -> float:
    """Best wall time per robot-step (s) over ``repeats`` runs of the whole target table,
    on ``floor`` (the kernels' floor arrays; default flat); the robots in different phases
    of the table (:func:`robot_tables`)."""
    # robots in different phases, as in a vector environment; identical robots would let
    # the branch predictor learn one robot's pattern from the others and flatter the
    # batch figures
    return measure_tables(params, robot_tables(targets, batch), model, threads, repeats, floor)


def measure_tables(params: RobotParams, tg: np.ndarray, model: str, threads: int,
                   repeats: int, floor: tuple[np.ndarray, ...] | None = None) -> float:
    """Best wall time per robot-step (s) over ``repeats`` runs of per-robot targets
    ``tg`` ``(T, B, 2n)``, every robot from rest, on ``floor`` (default: the flat floor as
    the environments pass it, ``grids = geoms = None``)."""
    batch = tg.shape[1]
    floor = (None, None, np.zeros(batch, dtype=np.int64)) if floor is None else floor
    numba.set_num_threads(threads)
    kernel = STEP_KERNELS[model][0]  # the model's step_batch
    n_sub = params.substeps(DT_CONTROL)
    h = DT_CONTROL / n_sub
    hs, n_subs = np.full(batch, h), np.full(batch, n_sub, dtype=np.int64)  # one step for all
    body0, plan0 = relaxed_state(params)
    phys = np.tile(params.to_array(), (batch, 1))
    diss = np.zeros(batch)
    bad = np.zeros(batch, dtype=np.int64)
    deferred = np.zeros(batch, dtype=np.int64)
    n = params.n_segments  # observables, written at the end of every call
    obs = (np.empty((batch, 2 * n)), np.empty((batch, 2 * n)), np.empty((batch, n + 1)),
           np.empty((batch, n + 1, 2)), np.empty((batch, 6)))
    speed = np.ones((batch, 2 * n))  # sound actuators
    best = np.inf
    for _ in range(repeats):
        body = np.tile(body0, (batch, 1))
        plan = np.tile(plan0, (batch, 1, 1))
        contact = make_contact_state(batch, params.n_segments)
        t0 = time.perf_counter()
        for t in range(len(tg)):
            args = (phys, body, plan, tg[t], speed, hs, n_subs, diss, bad, contact, *obs,
                    *floor, deferred)
            if kernel(*args):  # a rare friction case: as the environments finish it
                finish_deferred(*args)
        best = min(best, time.perf_counter() - t0)
    return best / (len(tg) * n_sub * batch)


def friction_endings(params: RobotParams, tg: np.ndarray) -> dict[str, float]:
    """Share of physics steps per friction-solve ending (``STATUS_NAMES``) of the dynamic
    model over every robot of ``tg`` ``(T, B, 2n)`` (each from rest, through
    :func:`earthworm_gym.simulate`)."""
    counts = dict.fromkeys(STATUS_NAMES, 0)
    n = params.n_segments
    for i in range(tg.shape[1]):
        traj = simulate(params, tg[:, i].reshape(len(tg), n, 2), DT_CONTROL, model="dynamic",
                        record_every=params.substeps(DT_CONTROL))
        for name, c in traj.friction_endings.items():
            counts[name] += c
    total = sum(counts.values())
    return {name: c / total for name, c in counts.items()}


def compare_actions(params: RobotParams, kinds: list[str], seconds: float, batches: list[int],
                    model: str, threads: int, repeats: int, seed: int) -> None:
    """Print, per batch size and action kind, the best time per robot-step (the kinds
    alternating within each round), its ratio to uniform, and the friction endings."""
    steps = round(seconds / DT_CONTROL)
    dim = 2 * params.n_segments
    recorded = record_policy_actions(seed) if "policy" in kinds else None
    tables = {(b, k): action_targets(params, action_series(k, steps, b, dim, seed, recorded))
              for b in batches for k in kinds}  # drawn before any timing
    measure_tables(params, tables[batches[0], kinds[0]][:2, :1], model, threads, 1)  # compile
    print(f"{model} model, {threads} thread(s), {steps} control steps of {DT_CONTROL:g} s "
          f"({params.substeps(DT_CONTROL)} physics steps of {params.physics_dt * 1e3:g} ms "
          f"each), every robot its own series from rest (seed {seed}); best of {repeats} "
          f"rounds, the kinds alternating\n")
    print(f"| robots per call | actions | us per robot-step | robot-steps/s | / {REFERENCE_KIND} |")
    print("|---|---|---|---|---|")
    for batch in batches:
        best = dict.fromkeys(kinds, np.inf)
        for _ in range(repeats):  # alternate, so that load changes hit every kind alike
            for kind in kinds:
                best[kind] = min(best[kind], measure_tables(params, tables[batch, kind], model,
                                                            threads, 1))
        for kind in kinds:
            print(f"| {batch} | {kind} | {best[kind] * 1e6:.3f} | {1 / best[kind]:,.0f} | "
                  f"{best[kind] / best[REFERENCE_KIND]:.2f} |", flush=True)
    if model != "dynamic":
        return
    print(f"\nfriction-solve endings (share of physics steps), {ENDINGS_ROBOTS} robots' "
          f"series of each kind, dynamic model\n")
    print("| actions | " + " | ".join(STATUS_NAMES) + " |")
    print("|---|" + "---|" * len(STATUS_NAMES))
    for kind in kinds:
        tg = action_targets(params, action_series(kind, steps, ENDINGS_ROBOTS, dim, seed,
                                                  recorded))
        shares = friction_endings(params, tg)
        print(f"| {kind} | " + " | ".join(f"{100 * shares[s]:.2f} %" for s in STATUS_NAMES)
              + " |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--gait", default=None,
                    help="a preset name or 'random' (default: rectilinear; not with --actions)")
    ap.add_argument("--repeats", type=int, default=5, help="runs (rounds) per setting; best kept")
    ap.add_argument("--periods", type=float, default=None,
                    help="gait periods, or seconds for --gait random (default 1) and "
                         f"--actions (default {ACTIONS_SECONDS:g})")
    ap.add_argument("--terrain", default=None,
                    help="a terrain generator kind (patches, stripes, gradient, gap)")
    add_actions_argument(ap, "; not with --gait or --terrain")
    ap.add_argument("--batches", type=int, nargs="+", default=None, metavar="B",
                    help="robots per call (default: 1 64 1024; with --actions or --terrain 1 64)")
    ap.add_argument("--model", choices=tuple(MODELS), default=None,
                    help="with --actions: the model (default dynamic)")
    ap.add_argument("--threads", type=int, default=None,
                    help="with --actions: numba threads (default 1)")
    ap.add_argument("--seed", type=int, default=None,
                    help="with --actions: seed of the series (default 0)")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error(f"--repeats: must be >= 1, got {args.repeats}")
    if args.batches is not None and any(b < 1 for b in args.batches):
        ap.error(f"--batches: every size must be >= 1, got {args.batches}")
    if args.periods is not None and not args.periods > 0:
        ap.error(f"--periods: must be > 0, got {args.periods}")
    params = RobotParams.default()
    cores = numba.config.NUMBA_NUM_THREADS
    if args.actions is None:
        for name in ("model", "threads", "seed"):
            if getattr(args, name) is not None:
                ap.error(f"--{name}: only with --actions")
    else:
        if args.gait is not None or args.terrain is not None:
            ap.error("--actions: not with --gait or --terrain")
        threads = 1 if args.threads is None else args.threads
        if not 1 <= threads <= cores:
            ap.error(f"--threads: must be in [1, {cores}], got {threads}")
        seconds = ACTIONS_SECONDS if args.periods is None else args.periods
        if round(seconds / DT_CONTROL) < MIN_STEPS:
            ap.error(f"--periods: --actions needs at least {MIN_STEPS * DT_CONTROL:g} s "
                     f"({MIN_STEPS} control steps), got {seconds:g}")
        compare_actions(params, resolve_kinds(args.actions), seconds, args.batches or RATIO_BATCHES,
                        args.model or "dynamic", threads, args.repeats, args.seed or 0)
        numba.set_num_threads(cores)
        return
    gait = "rectilinear" if args.gait is None else args.gait
    periods = 1.0 if args.periods is None else args.periods
    if gait == "random":
        steps = max(2, round(periods / DT_CONTROL))
        rng = np.random.default_rng(0)
        targets = rng.uniform(params.length_contracted, params.length_relaxed,
                              (steps, 2 * params.n_segments))
    else:
        try:
            targets = gaits.preset(gait, params).targets(params, DT_CONTROL, periods)
        except ValueError as err:
            ap.error(f"--gait: {err}")
    if args.terrain is not None:
        compare_terrain(params, targets, args.terrain, args.repeats, args.batches or RATIO_BATCHES)
        return
    measure(params, targets[:2], 2, "dynamic", 1, 1)  # compile
    measure(params, targets[:2], 2, "kinematic", 1, 1)
    print(f"n_segments = {params.n_segments}, physics_dt = {params.physics_dt * 1e3:g} ms, "
          f"gait = {gait}, {cores} core(s)\n")
    print("| model | robots per call | threads | us per robot-step | robot-steps/s | speed-up |")
    print("|---|---|---|---|---|---|")
    for model in ("dynamic", "kinematic"):
        for batch in args.batches or TABLE_BATCHES:
            one = measure(params, targets, batch, model, 1, args.repeats)
            print(f"| {model} | {batch} | 1 | {one * 1e6:.3f} | {1 / one:,.0f} | 1.00 |")
            if cores > 1:
                many = measure(params, targets, batch, model, cores, args.repeats)
                print(f"| {model} | {batch} | {cores} | {many * 1e6:.3f} | {1 / many:,.0f} | "
                      f"{one / many:.2f} |")
    numba.set_num_threads(cores)


def compare_terrain(params: RobotParams, targets: np.ndarray, kind: str, repeats: int,
                    batches: list[int]) -> None:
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
    for batch in batches:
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
