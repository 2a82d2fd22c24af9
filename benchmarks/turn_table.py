"""A faster turning gait? A search over tables of contractions, from the CMA-ES turning gait.

    python benchmarks/turn_table.py [--levels 5] [--save agents/data/optimized_gaits/turn_table.json]
    python benchmarks/turn_table.py --tune-controller

The turning baselines (``cmaes_turn``, ``agents.optimize_gait --task turn``) drive the
``TurnController`` and ``WaypointController`` with the fastest left turn CMA-ES finds in
the ``SegmentGait`` family: 20.26 deg/s of head heading (0.4 s period), a family whose
segments switch their two actuators at the same instants. ``benchmarks/straight_ceiling.py
--actuators`` found that timing them apart makes a faster straight gait; this script asks
the same of turning. It tabulates the CMA-ES gait on the 0.1 s control grid (a
:class:`earthworm_gym.gaits.TableGait` of 4 rows, which the controllers play exactly as the
original: the same actions at every control step) and runs a steepest ascent over the table:
each sweep evaluates every table with one entry set to another of ``--levels`` contraction
levels (0 .. 1, evenly spaced) and moves to the fastest, until none is faster. The measure
is CMA-ES's own, ``agents.gait_search.evaluate_gait``: the head's heading rate over 6
periods after one settling period, dynamic model, to the left (deg/s). The fastest table is
also measured at a quarter of the physics step.

``--tune-controller`` grids the ``TurnController``'s tolerance and hysteresis
(``tolerance_deg``, ``resume_deg``) on the committed table, on Turn-v1 episodes seeded
1000-1039 (the evaluation uses 0-19): the success rate and the mean episode time (s) of each
setting; the registry's ``table_turn`` baseline takes the fastest setting that succeeds on
every episode, the smallest tolerance and resume among ties.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from agents import gait_search as gs
from agents import optimize_gait
from agents.evaluate.rollouts import observation_names, run_episodes
from earthworm_gym import RobotParams
from earthworm_gym.gaits import TableGait
from earthworm_gym.policies import TurnController

DT = 0.1  # s, the registered environments' control period
PERIODS, SETTLE = 6, 1  # as the committed CMA-ES turn result measures


def heading_rate(params: RobotParams, gait: TableGait) -> float:
    """Head heading rate (deg/s, left > 0) of ``gait``, as CMA-ES's turn fitness measures it."""
    return gs.evaluate_gait(params, gait, "dynamic", PERIODS, SETTLE, DT)["heading_rate_deg_s"]


def as_table(c: np.ndarray, period: float) -> TableGait:
    return TableGait(period, tuple(map(tuple, c.tolist())))


def ascent(params: RobotParams, start: np.ndarray, period: float, levels: np.ndarray,
           log=print) -> tuple[float, np.ndarray, int]:  # noqa: ANN001
    """Steepest ascent from the contraction table ``start`` (L, 2n): returns the best rate
    (deg/s), its table and the number of tables evaluated."""
    best_c = start.copy()
    best = heading_rate(params, as_table(best_c, period))
    evaluations = 1
    while True:
        candidates = []
        for i in range(best_c.size):
            for v in levels:
                if abs(best_c.flat[i] - v) > 1e-12:
                    c = best_c.copy()
                    c.flat[i] = v
                    candidates.append(c)
        rates = [heading_rate(params, as_table(c, period)) for c in candidates]
        evaluations += len(candidates)
        k = int(np.argmax(rates))
        if rates[k] <= best:
            return best, best_c, evaluations
        best, best_c = rates[k], candidates[k]
        log(f"  {best:.3f} deg/s")


TUNE_SEEDS = range(1000, 1040)
TUNE_GRID = {"tolerance_deg": (2.0, 2.5, 3.0, 3.5, 4.0), "resume_deg": (3.0, 4.0, 5.0, 6.0, 8.0)}


def tune_controller(params: RobotParams, log=print) -> list[tuple[float, float, float, float]]:  # noqa: ANN001
    """``(tolerance, resume, success rate, mean episode time s)`` of every setting of
    :data:`TUNE_GRID` with ``resume >= tolerance``, the TurnController on the committed
    turning table, Turn-v1 episodes :data:`TUNE_SEEDS` (600 steps at most)."""
    gait = optimize_gait.load_result("turn_table")["best"]["gait_object"]
    names = observation_names("turn", {})
    rows = []
    for tol in TUNE_GRID["tolerance_deg"]:
        for res in (r for r in TUNE_GRID["resume_deg"] if r >= tol):
            policy = TurnController(gait, params, DT, names, tolerance_deg=tol, resume_deg=res)
            ro = run_episodes(policy, "turn", {}, len(TUNE_SEEDS), TUNE_SEEDS[0], 600)
            rows.append((tol, res, float(np.mean(ro.last("is_success") > 0.5)),
                         float(np.mean(ro.steps * ro.dt))))
            log(f"tolerance {tol:g} deg, resume {res:g} deg: success {rows[-1][2]:.3f}, "
                f"mean episode {rows[-1][3]:.2f} s")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--levels", type=int, default=5,
                    help="contraction levels an entry may take, evenly spaced in [0, 1] (>= 2)")
    ap.add_argument("--save", type=Path, default=None, metavar="JSON",
                    help="write the fastest table as a result agents.optimize_gait.load_result "
                         "reads (agents/data/optimized_gaits/turn_table.json is the committed one)")
    ap.add_argument("--tune-controller", action="store_true",
                    help="grid the TurnController's tolerance and hysteresis on the committed table")
    args = ap.parse_args()
    if args.levels < 2:
        ap.error(f"--levels must be >= 2, got {args.levels}")
    p = RobotParams.default()
    if args.tune_controller:
        rows = tune_controller(p)
        ok = [r for r in rows if r[2] == 1.0]
        if ok:
            best = min(ok, key=lambda r: (round(r[3], 9), r[0], r[1]))
            print(f"fastest setting that succeeds on every episode: tolerance {best[0]:g} deg, "
                  f"resume {best[1]:g} deg ({best[3]:.2f} s)")
        return
    result = optimize_gait.load_result("turn")
    cmaes = result["best"]["gait_object"]
    period = cmaes.period_for(p)
    rows = round(period / DT)
    if abs(rows * DT - period) > 1e-9:
        raise SystemExit(f"the CMA-ES turn gait's period {period} s is not on the {DT} s grid")
    start = np.clip((p.length_relaxed - cmaes.targets(p, DT, 1.0)) / p.stroke, 0.0, 1.0)
    start = start.reshape(rows, -1)
    t0 = time.perf_counter()
    base = heading_rate(p, cmaes)
    tabulated = heading_rate(p, as_table(start, period))
    print(f"CMA-ES turn gait {base:.3f} deg/s; as a {rows}-row table {tabulated:.3f} deg/s")
    best, table, evaluations = ascent(p, start, period, np.linspace(0.0, 1.0, args.levels))
    quarter = p.replace(physics_dt=p.physics_dt / 4)
    q_base, q_best = heading_rate(quarter, cmaes), heading_rate(quarter, as_table(table, period))
    print(f"best table {best:.3f} deg/s ({best / base:.4f} of CMA-ES's), {evaluations} tables, "
          f"{time.perf_counter() - t0:.0f} s; at a quarter physics step {q_base:.3f} and "
          f"{q_best:.3f} deg/s")
    print("  contractions, one row per control step, actuators a1 b1 .. a6 b6:")
    for row in table:
        print("   ", " ".join(f"{v:.2f}" for v in row))
    if args.save is not None:
        gait = as_table(table, period)
        summary = gs.evaluate_gait(p, gait, "dynamic", PERIODS, SETTLE, DT)
        args.save.parent.mkdir(parents=True, exist_ok=True)
        args.save.write_text(json.dumps({
            "task": "turn", "model": "dynamic", "dt": DT, "seed": None,  # deterministic
            "method": "steepest ascent over tables",
            "evaluations": evaluations, "periods": PERIODS, "settle_periods": SETTLE,
            "levels": args.levels,
            "fitness": "heading rate of the head, deg/s, to the left (agents.gait_search)",
            "start": {"period": period, "heading_rate_deg_s": base, "gait": "the CMA-ES turn gait"},
            "best": {"period": period, "heading_rate_deg_s": best,
                     "speed_mm_s": summary["speed_mm_s"],
                     "cost_of_transport": summary["cost_of_transport"],
                     "gait": gs.gait_to_dict(gait)}}, indent=1) + "\n")
        print(f"wrote {args.save}")


if __name__ == "__main__":
    main()
