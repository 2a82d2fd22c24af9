"""How much faster than the best hand-designed straight gait can any periodic gait go?

    python benchmarks/straight_ceiling.py [--cycles 6 7 8 9] [--iterations 3000] [--seed 1]
    python benchmarks/straight_ceiling.py --feedback
    python benchmarks/straight_ceiling.py --actuators [--cycles 8]
    python benchmarks/straight_ceiling.py --terrain-floors 8 [--max-order 1]

The straight task's bar is "the learned gait is at least as fast as the best grid-searched
hand-designed gait". This script bounds what any open-loop periodic gait on the 0.1 s
control grid can reach near that gait, on the dynamic model: for each cycle length L
(control steps), a (1+1) evolution strategy over the (L, n) table of per-segment targets
(left = right, so the gait goes straight) starts from the square wave (L/2 steps
contracted, the rest relaxed) and keeps every improvement. It also reports the best
*uniform* waveform (every segment the same target sequence, L free values).

``--actuators`` searches the gaits the search above leaves out, those whose left and right
actuators differ: full-stroke tables (L, 2n) of -1 (contract) and +1 (relax), by steepest
ascent from the square wave over single entries reversed (all 2n L neighbours at once, as
one vector environment), then over pairs, until neither improves. Its speed is the task's
metric (Straight-v0, one 30 s episode from rest, the centre of mass along the goal line /
30 s), and the best table is replayed at a quarter of the physics step.
``--terrain-floors N`` runs it on the mean over N of StraightTerrain-v0's training floors,
from the square wave and from the flat-floor table, and scores the results on the
evaluation floors.

Speed: centre-of-mass displacement over 5 cycles after 2 settling cycles, divided by the
time (the convention of ``agents.gait_search``, so the numbers are comparable with its
table). A local search gives a lower bound on the ceiling, not the ceiling itself.
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path

import numpy as np

from agents.tasks import task_spec
from earthworm_gym import RobotParams, simulate
from earthworm_gym.gaits import TableGait

DT = 0.1  # s, the registered environments' control period
SETTLE, MEASURE = 2, 5  # cycles


def square_wave(cycle: int, columns: int) -> np.ndarray:
    """The square wave as a table (cycle, columns) of actions: the first half of the cycle
    contracted (-1), the rest relaxed (+1), every column alike."""
    wave = np.array([-1.0] * (cycle // 2) + [1.0] * (cycle - cycle // 2))
    return np.repeat(wave[:, None], columns, axis=1)


def print_table(table: np.ndarray) -> None:
    """A full-stroke table, one row per control step (- contract, + relax)."""
    for row in table:
        print("   ", " ".join("+" if v > 0 else "-" for v in row))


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


def episode_speeds(params: RobotParams, tables: np.ndarray, seconds: float = 30.0,
                   floors: list[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Speed along the goal line (mm/s) and lateral drift (%, offset / distance at the end,
    left > 0) of each periodic table (K, L, 2n) of actions, played open loop for one Straight-v0
    episode of ``seconds`` from rest (reset seed 0), the K robots as one vector environment;
    with ``floors``, the means over those StraightTerrain-v0 episodes (reset seeds)."""
    import gymnasium as gym

    import earthworm_gym  # noqa: F401  (registers the ids)

    steps = int(round(seconds / DT))
    seeds = [0] if floors is None else list(floors)
    env_id = task_spec("straight" if floors is None else "straight_terrain").env_id
    batch = np.repeat(tables, len(seeds), axis=0)  # robot j: table j // F on floor j % F
    vec = gym.make_vec(env_id, num_envs=len(batch), vectorization_mode="vector_entry_point",
                       params=params, dt=DT, max_episode_steps=steps)
    vec.reset(seed=seeds * len(tables))
    info: dict = {}
    for k in range(steps):
        *_, info = vec.step(batch[:, k % tables.shape[1]].astype(np.float32))
    vec.close()
    distance = info["forward_distance"]
    speed = 1e3 * distance / (steps * DT)
    drift = 100.0 * info["lateral_offset"] / distance  # signed, left > 0
    return (speed.reshape(len(tables), -1).mean(axis=1),
            drift.reshape(len(tables), -1).mean(axis=1))


def binary_ascent(params: RobotParams, start: np.ndarray, log=print,  # noqa: ANN001
                  left_equals_right: bool = False, counter: list[int] | None = None,
                  floors: list[int] | None = None, max_order: int = 2
                  ) -> tuple[float, np.ndarray]:
    """Steepest ascent over full-stroke tables from ``start`` ((L, 2n), or (L, n) per segment
    with ``left_equals_right``): each sweep evaluates every table with one entry reversed
    (then, once none improves, every pair, up to ``max_order`` entries) and moves to the
    fastest if it beats the current one; with ``floors``, by the mean over those
    StraightTerrain-v0 floors. Returns the speed (mm/s) and the (L, 2n) table; ``counter[0]`` counts the tables
    simulated."""
    def speeds(tables: np.ndarray) -> np.ndarray:
        if counter is not None:
            counter[0] += len(tables)
        return episode_speeds(params, np.repeat(tables, 2, axis=2) if left_equals_right
                              else tables, floors=floors)[0]

    best_t = start.copy()
    best = float(speeds(best_t[None])[0])
    size = best_t.size
    order = 1
    while order <= max_order:
        flips = list(itertools.combinations(range(size), order))
        found = []
        for s in range(0, len(flips), 192):
            batch = np.repeat(best_t.reshape(1, -1), len(flips[s:s + 192]), axis=0)
            for row, f in enumerate(flips[s:s + 192]):
                batch[row, list(f)] *= -1.0
            found.append(speeds(batch.reshape(-1, *start.shape)))
        found = np.concatenate(found)
        k = int(np.argmax(found))
        if found[k] > best:
            best_t = best_t.reshape(-1).copy()
            best_t[list(flips[k])] *= -1.0
            best_t = best_t.reshape(start.shape)
            best = float(found[k])
            log(f"  {order} reversed: {best:.3f} mm/s")
            order = 1
        else:
            order += 1
    return best, (np.repeat(best_t, 2, axis=1) if left_equals_right else best_t)


def _actuator_search(p: RobotParams, cycles: list[int], left_equals_right: bool,
                     save: Path | None) -> None:
    print(f"dynamic model, dt = {DT} s; full-stroke tables, "
          f"{'left = right' if left_equals_right else 'left and right free'}; one 30 s "
          "Straight-v0 episode\n")
    found: list[dict] = []
    for L in cycles:
        t0 = time.perf_counter()
        square = square_wave(L, 2 * p.n_segments)
        sq = float(episode_speeds(p, square[None])[0][0])
        evaluations = [0]
        best, table = binary_ascent(p, square[:, ::2] if left_equals_right else square,
                                    left_equals_right=left_equals_right, counter=evaluations)
        _, drift = episode_speeds(p, table[None])
        quarter = p.replace(physics_dt=p.physics_dt / 4)
        q_sq = float(episode_speeds(quarter, square[None])[0][0])
        q_best = float(episode_speeds(quarter, table[None])[0][0])
        print(f"cycle {L * DT:.1f} s: square wave {sq:.2f} mm/s, best table {best:.2f} mm/s "
              f"({best / sq:.4f}; drift {abs(drift[0]):.3f} %); at a quarter physics step "
              f"{q_sq:.2f} and {q_best:.2f} ({q_best / q_sq:.4f}); {time.perf_counter() - t0:.0f} s")
        print("  the table, one row per control step, actuators a1 b1 .. a6 b6 (- contract, + relax):")
        print_table(table)
        found.append({"period": L * DT, "speed_mm_s": best, "lateral_drift": float(drift[0]) / 100,
                      "evaluations": evaluations[0], "table": table,
                      "square_wave_mm_s": sq})
    if save is not None:
        _save(save, max(found, key=lambda f: f["speed_mm_s"]), left_equals_right)


def _terrain_search(p: RobotParams, n_floors: int, max_order: int) -> None:
    """The table search on StraightTerrain-v0's floors: the mean speed over the first
    ``n_floors`` training floors of the robust CMA-ES result (reset seeds 1000 ..), from the
    square wave and from the committed flat-floor table; each result then on the evaluation
    floors 0-19, which no search saw."""
    from agents import optimize_gait

    seeds = optimize_gait.load_result("straight_terrain")["floor_seeds"]
    if n_floors > len(seeds):
        raise SystemExit(f"--terrain-floors must be at most {len(seeds)} (the robust result's "
                         f"training floors), got {n_floors}")
    train = seeds[:n_floors]
    flat = np.array(optimize_gait.load_result("straight_table")["best"]["gait_object"].contraction)
    square = square_wave(8, 2 * p.n_segments)
    evaluation = list(range(20))
    print(f"full-stroke tables, 0.8 s, left and right free; mean over StraightTerrain-v0 "
          f"floors {train[0]}-{train[-1]}; up to {max_order} entries reversed\n")
    for name, start in (("square wave", square), ("flat-floor table", 1.0 - 2.0 * flat)):
        t0 = time.perf_counter()
        s0 = float(episode_speeds(p, start[None], floors=train)[0][0])
        best, table = binary_ascent(p, start, floors=train, max_order=max_order)
        ev = episode_speeds(p, np.stack([square, start, table]), floors=evaluation)[0]
        print(f"from the {name}: training floors {s0:.2f} -> {best:.2f} mm/s; evaluation floors "
              f"0-19: square wave {ev[0]:.2f}, start {ev[1]:.2f}, found {ev[2]:.2f} mm/s "
              f"({ev[2] / ev[0]:.4f} of the square wave); {time.perf_counter() - t0:.0f} s")
        print_table(table)


def _save(path: Path, best: dict, left_equals_right: bool) -> None:
    """Write ``best`` as ``agents.optimize_gait.load_result`` reads a result (task
    ``straight``, the gait a :class:`TableGait`), so that the evaluation can use it as a
    baseline."""
    import json

    from agents.gait_search import gait_to_dict

    gait = TableGait(best["period"], tuple(map(tuple, ((1.0 - best["table"]) / 2.0).tolist())))
    entry = {"period": best["period"], "speed_mm_s": best["speed_mm_s"],
             "lateral_drift": best["lateral_drift"], "gait": gait_to_dict(gait)}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({
        "task": "straight", "model": "dynamic", "dt": DT, "seed": None,  # deterministic
        "method": "steepest ascent over full-stroke tables"
                  + (" (left = right)" if left_equals_right else ""),
        "evaluations": best["evaluations"], "episode_s": 30.0,
        "fitness": "episode speed along the goal line, mm/s (Straight-v0, reset seed 0)",
        "start": {"period": best["period"], "speed_mm_s": best["square_wave_mm_s"],
                  "gait": "the square wave"},
        "best": entry}, indent=1) + "\n")
    print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, nargs="+", default=[6, 7, 8, 9])
    ap.add_argument("--iterations", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--feedback", action="store_true",
                    help="the closed-loop stroke-complete rule instead of the search")
    ap.add_argument("--actuators", action="store_true",
                    help="full-stroke tables with left and right free, by steepest ascent")
    ap.add_argument("--left-equals-right", action="store_true",
                    help="with --actuators: per-segment tables (left = right), the control")
    ap.add_argument("--terrain-floors", type=int, default=0, metavar="N",
                    help="the table search by the mean over N StraightTerrain-v0 training floors")
    ap.add_argument("--max-order", type=int, default=2, choices=(1, 2),
                    help="with --terrain-floors: reverse up to this many entries at once")
    ap.add_argument("--save", type=Path, default=None, metavar="JSON",
                    help="with --actuators: write the fastest table found, as a result "
                         "agents.optimize_gait.load_result reads (agents/data/optimized_gaits/"
                         "straight_table.json is the committed one)")
    args = ap.parse_args()
    if args.terrain_floors < 0:
        ap.error(f"--terrain-floors must be >= 0, got {args.terrain_floors}")
    if not args.actuators and (args.save or args.left_equals_right):
        ap.error("--save and --left-equals-right need --actuators")
    if args.terrain_floors and args.actuators:
        ap.error("--terrain-floors and --actuators are different searches: give one")
    if any(L < 2 for L in args.cycles):
        ap.error(f"--cycles must be >= 2 control steps, got {args.cycles}")
    p = RobotParams.default()
    if args.terrain_floors:
        _terrain_search(p, args.terrain_floors, args.max_order)
        return
    if args.actuators:
        _actuator_search(p, args.cycles, args.left_equals_right, args.save)
        return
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
        square = square_wave(L, p.n_segments)
        sq = speed_mm_s(p, square)
        uni, _ = local_search(p, square, args.iterations // 2, rng, uniform=True)
        seg, _ = local_search(p, square, args.iterations, rng, uniform=False)
        print(f"| {L * DT:.1f} | {sq:.2f} | {uni:.2f} | {seg:.2f} | {time.perf_counter() - t0:.0f} |",
              flush=True)


if __name__ == "__main__":
    main()
