"""The energy frontier of the hand-designed straight gaits: the lowest cost of transport at
each forward speed.

    python benchmarks/energy_frontier.py [--bands 10] [--width 0.05] [--cmaes 600] [--out docs/energy_frontier.png]

Every straight candidate of the grid search (:func:`agents.gait_search.straight_candidates`:
discrete waves and phase gaits), the CMA-ES straight gaits and the straight table
(``agents/data/optimized_gaits``) and the rectilinear preset, each also slowed (period x 2
and x 3; a phase, segment or table gait also at amplitudes x 0.25, 0.5 and 0.75, with and
without the longer period), runs from rest
on the dynamic model (``benchmarks/command_gaits.measure``: whole periods settled, then whole
periods measured): its forward speed of the body v (m/s), its yaw rate and its friction power
P (W, the friction dissipation per second: the actuation's energy ends there). Its cost of
transport is ``P / (m g v)`` (m the robot's mass). A gait counts as straight when its yaw rate
is under :data:`MAX_YAW_RATE`.

For speeds from 10 % to 100 % of the fastest straight gait's (``--bands`` of them), the
frontier is the lowest cost of transport among the straight gaits whose speed lies within
``--width`` (a fraction) of that speed: the hand-designed comparator a learned policy that
holds that speed must beat on energy (issue 24, item 4). ``--cmaes N`` adds, per target
speed, a CMA-ES search over segment gaits (:func:`cmaes_band`) of the lowest cost of
transport within the band, from the band's best gait where it is a phase or segment gait
(else from the optimiser's straight start); the frontier is then the lower of the two.
Beside it, the cost of transport of the cheapest alternation of two of those gaits (rest
among them) at the target speed, :func:`agents.evaluate.frontier.time_sharing_power`: what a
controller that switches gaits could approach, transitions taken as free.
Printed: the frontier table (speed, the gait, its measured speed, cost of transport, power)
and how many gaits were measured;
``--out`` draws every gait's cost of transport against its speed with the frontier, and
writes the table as JSON to ``--table`` (default ``agents/data/energy_frontier.json``, the
hand-designed frontier ``python -m agents.evaluate --task command`` compares with), each
band's gait with its definition (``earthworm_gym.gaits.gait_to_dict``), so that it can be
replayed (``benchmarks/command_slip.py``).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from command_gaits import measure, optimised_source, slowed_versions

from agents import gait_search as gs
from agents import optimize_gait
from agents.evaluate.frontier import FRONTIER_PATH, draw_frontier, frontier_bands, time_sharing_power
from earthworm_gym.gaits import Gait, PhaseGait, SegmentGait, gait_to_dict, preset
from earthworm_gym.params import RobotParams

#: Largest |yaw rate| of a straight gait (rad/s; 0.6 deg/s).
MAX_YAW_RATE = 0.01


def straight_gaits(params: RobotParams) -> list[tuple[Gait, str]]:
    """The candidates and their slowed versions, with where each comes from."""
    base: list[tuple[Gait, str]] = [(g, "grid") for g in gs.straight_candidates(params)]
    base.append((preset("rectilinear", params), "preset"))
    for name in ("straight", "straight_terrain", "straight_table"):
        result = optimize_gait.load_result(name)
        if result is not None:
            base.append((result["best"]["gait_object"], optimised_source(result, name)))
    return base + slowed_versions(params, base)


def _feasible(r: dict[str, Any], target: float, width: float) -> bool:
    return (abs(r["forward_speed"] - target) <= width * target
            and abs(r["yaw_rate"]) < MAX_YAW_RATE)


def straight_forward(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The measurements of gaits that go forward and straight (:data:`MAX_YAW_RATE`)."""
    return [r for r in results if r["forward_speed"] > 0 and abs(r["yaw_rate"]) < MAX_YAW_RATE]


def frontier(results: list[dict[str, Any]], bands: int, width: float) -> list[dict[str, Any]]:
    """Per target speed (``bands`` from 10 % to 100 % of the fastest straight gait's), the
    straight gait of lowest cost of transport within ``width`` of it (None: none there)."""
    straight = straight_forward(results)
    v_max = max(r["forward_speed"] for r in straight)
    rows = []
    for share in np.linspace(0.1, 1.0, bands):
        target = share * v_max
        near = [r for r in straight if _feasible(r, target, width)]
        best = min(near, key=lambda r: r["cost_of_transport"]) if near else None
        rows.append({"share": float(share), "target_speed": float(target), "gait": best,
                     "candidates": len(near)})
    return rows


def cmaes_band(params: RobotParams, target: float, width: float, start: Gait | None,
               evaluations: int, seed: int) -> dict[str, Any] | None:
    """CMA-ES over :func:`agents.optimize_gait.decode`'s segment gaits minimising the cost of
    transport under the constraint that the speed lies within ``width`` of ``target`` and
    the gait goes straight (violations penalised: 10 per unit of relative speed miss beyond
    the band, 1 per :data:`MAX_YAW_RATE` of yaw rate beyond it), from ``start`` (the band's
    best grid gait where it is a phase or segment gait, else the optimiser's straight
    start). Returns the best feasible gait's measurement, or None."""
    import cma

    n = params.n_segments
    if isinstance(start, PhaseGait):
        x0 = optimize_gait.encode(optimize_gait.phase_as_segment_gait(start))
    elif isinstance(start, SegmentGait):
        x0 = optimize_gait.encode(start)
    else:
        x0 = optimize_gait.start_point("straight", n)
    lower = [0.0] + [-1.0] * n + [0.0] * (n + 2)
    upper = [1.0] + [2.0] * n + [1.0] * (n + 2)
    es = cma.CMAEvolutionStrategy(np.clip(x0, lower, upper), 0.2, {
        "seed": seed + 1, "popsize": 12, "bounds": [lower, upper], "verbose": -9,
        "maxfevals": evaluations})
    best = None
    done = 0
    while done < evaluations:
        xs = es.ask()[: evaluations - done]
        rs = [measure(params, optimize_gait.decode(x, n), "cma-es cost of transport")
              for x in xs]
        fs = []
        for r in rs:
            v, w = r["forward_speed"], r["yaw_rate"]
            miss = max(0.0, abs(v - target) / target - width)
            turn = max(0.0, abs(w) - MAX_YAW_RATE) / MAX_YAW_RATE
            cot = r["cost_of_transport"] if v > 0 else 10.0
            fs.append(min(cot, 10.0) + 10.0 * miss + turn)
            if _feasible(r, target, width) and (best is None or cot < best["cost_of_transport"]):
                best = r
        done += len(xs)
        if len(xs) == es.popsize:
            es.tell(xs, fs)
    return best


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bands", type=int, default=10, help="target speeds, >= 2")
    ap.add_argument("--width", type=float, default=0.05,
                    help="a gait counts at a target speed within this fraction of it")
    ap.add_argument("--cmaes", type=int, default=0, metavar="N",
                    help="also run CMA-ES (N evaluations) per target speed for the lowest "
                         "cost of transport there (needs the cma package)")
    ap.add_argument("--seed", type=int, default=0, help="CMA-ES seed")
    ap.add_argument("--out", type=Path, default=None, help="the plot (PNG), and the table to --table")
    ap.add_argument("--table", type=Path, default=FRONTIER_PATH,
                    help="the frontier table (JSON) written with --out (default: the one "
                         "agents.evaluate --task command reads)")
    args = ap.parse_args(argv)
    if args.cmaes < 0:
        raise SystemExit(f"--cmaes: {args.cmaes!r} must be >= 0")
    if args.bands < 2:
        raise SystemExit(f"--bands: {args.bands!r} must be >= 2")
    if not 0 < args.width < 1:
        raise SystemExit(f"--width: {args.width!r} must be in (0, 1)")
    params = RobotParams.default()
    t0 = time.perf_counter()
    results = [measure(params, g, s) for g, s in straight_gaits(params)]
    straight = straight_forward(results)
    rows = frontier(results, args.bands, args.width)
    print(f"{len(results)} gaits measured in {time.perf_counter() - t0:.0f} s, {len(straight)} "
          f"straight (|yaw rate| < {MAX_YAW_RATE} rad/s) and forward\n")
    if args.cmaes:
        t1 = time.perf_counter()
        for r in rows:
            start = r["gait"]["gait"] if r["gait"] is not None else None
            found = cmaes_band(params, r["target_speed"], args.width, start, args.cmaes,
                               args.seed)
            r["cmaes"] = found
            if found is not None and (r["gait"] is None or found["cost_of_transport"]
                                      < r["gait"]["cost_of_transport"]):
                r["gait"] = found
        print(f"CMA-ES: {args.cmaes} evaluations per target speed, "
              f"{time.perf_counter() - t1:.0f} s; the frontier is the lower of the two\n")
    # alternating gaits (rest among them): the lower convex hull of power against speed
    gaits = straight + [r["cmaes"] for r in rows if r.get("cmaes") is not None]
    shared = time_sharing_power([g["forward_speed"] for g in gaits], [g["power"] for g in gaits],
                                [r["target_speed"] for r in rows])
    weight = params.total_mass * params.gravity
    for r, power in zip(rows, shared, strict=True):
        r["time_sharing_cost_of_transport"] = float(power / (weight * r["target_speed"]))
    print(f"| target speed | share of the fastest | lowest-cost gait within {100 * args.width:g} % "
          "| its speed (mm/s) | cost of transport | power (mW) | gaits in the band | CMA-ES "
          "| two gaits alternated |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        g = r["gait"]
        c = r.get("cmaes")
        cma_cell = "-" if c is None else f"{c['cost_of_transport']:.3f}"
        shared_cell = f"{r['time_sharing_cost_of_transport']:.3f}"
        if g is None:
            print(f"| {1e3 * r['target_speed']:.1f} mm/s | {100 * r['share']:.0f} % | none | - | - "
                  f"| - | 0 | {cma_cell} | {shared_cell} |")
            continue
        print(f"| {1e3 * r['target_speed']:.1f} mm/s | {100 * r['share']:.0f} % | {g['label']} "
              f"({g['source']}) | {1e3 * g['forward_speed']:.1f} | {g['cost_of_transport']:.3f} | "
              f"{1e3 * g['power']:.1f} | {r['candidates']} | {cma_cell} | {shared_cell} |")
    if args.out is None:
        return
    from agents.evaluate.plots import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    v = np.array([1e3 * r["forward_speed"] for r in straight])
    cot = np.array([r["cost_of_transport"] for r in straight])
    ax.scatter(v, cot, s=6, color="0.6", label=f"straight gaits ({len(straight)})")
    fr = frontier_bands(rows)
    draw_frontier(ax, fr, "o-", color="C3",
                  label=f"frontier (lowest within {100 * args.width:g} % of each speed)")
    grid = np.linspace(0.05, 1.0, 96) * max(g["forward_speed"] for g in gaits)
    ax.plot(1e3 * grid, time_sharing_power([g["forward_speed"] for g in gaits],
                                           [g["power"] for g in gaits], grid) / (weight * grid),
            "--", color="C0", label="two gaits alternated (rest among them)")
    ax.set_xlabel("forward speed of the body (mm/s)")
    ax.set_ylabel("cost of transport P / (m g v)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    plt.close(fig)
    table = [{"share": r["share"], "target_speed": r["target_speed"],
              "candidates": r["candidates"],
              "cmaes_cost_of_transport": (None if r.get("cmaes") is None
                                          else r["cmaes"]["cost_of_transport"]),
              "time_sharing_cost_of_transport": r["time_sharing_cost_of_transport"],
              "gait": None if r["gait"] is None else
              {**{k: r["gait"][k] for k in ("label", "source", "period", "forward_speed",
                                            "yaw_rate", "power", "cost_of_transport")},
               "definition": gait_to_dict(r["gait"]["gait"])}}
             for r in rows]
    args.table.write_text(json.dumps(table, indent=1, default=float))
    print(f"\nplot -> {args.out}; table -> {args.table}")
    if any(not math.isfinite(r["gait"]["cost_of_transport"]) for r in fr):
        raise SystemExit("a frontier gait has an infinite cost of transport")


if __name__ == "__main__":
    main()
