"""Measure the hand-designed gaits' body speed and turn rate: Command-v0's command ranges and
the library of :class:`earthworm_gym.policies.CommandController`.

    python benchmarks/command_gaits.py                 # measure, print the tables (~2 min)
    python benchmarks/command_gaits.py --write         # ... and write the controller's library
                                                       # (earthworm_gym/data/command_gaits.json)
    python benchmarks/command_gaits.py --tables --write /tmp/with_tables.json   # the tables too

Every gait of the grid search (:mod:`agents.gait_search`: the straight and the
left-turning candidates), the CMA-ES gaits (``agents/data/optimized_gaits``; with
``--tables`` also the straight and turning tables there), the paper's presets, and slowed
versions of the fastest of them (period x 2 and x 3, amplitudes x 0.25, 0.5 and 0.75, and both) runs from rest on
the dynamic model at the 0.1 s control period for whole periods spanning at least
:data:`SETTLE_S` to settle and then whole periods spanning at least :data:`MEASURE_S`.
Measured
over those periods with Command-v0's own definitions
(:func:`earthworm_gym.envs.command.body_step_velocities`): the forward speed of the body
(the centre of mass's velocity along the plates' mean heading, m/s) and its yaw rate (the
rate of the plates' mean heading, rad/s), and the friction power (W).

The library is the gaits whose period divides Command-v0's averaging window
(:data:`earthworm_gym.envs.command.WINDOW_S`, 2.4 s; so that the window spans whole
periods of every library gait), binned on a grid of :data:`BINS` x :data:`BINS` cells
(``--bins``) of (forward speed, |yaw rate|), the lowest-power gait of each cell kept, and
the fastest gait and the fastest turner; the left-turners mirrored into right-turners. The
committed library leaves the tables out (``--tables`` puts them in; docs/results.md,
"Command following", says why it stays without them). Printed: the
notable gaits, the reachable envelope (the fastest and the slowest forward speed at each
turn rate) and the library.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents import gait_search as gs
from agents import optimize_gait
from earthworm_gym.envs.command import WINDOW_S, body_step_velocities
from earthworm_gym.gaits import DiscreteGait, Gait, PhaseGait, SegmentGait, TableGait, preset
from earthworm_gym.params import RobotParams
from earthworm_gym.simulate import simulate

DT = 0.1
#: Settling time from rest, at least (s; whole periods): the CMA-ES turning gait turns
#: 13.0, 10.8 deg/s in its 2nd and 3rd periods and 9.9 from the 4th on.
SETTLE_S = 2.4
#: Measured time after settling, at least (s; whole periods).
MEASURE_S = 4.8
#: Cells per axis of the library's binning.
BINS = 12
LIBRARY_PATH = Path(__file__).resolve().parents[1] / "earthworm_gym" / "data" / "command_gaits.json"


def slowed(gait: Gait, params: RobotParams, factor: int = 1, amplitude: float = 1.0) -> Gait:
    """``gait`` with its period times ``factor`` and its amplitudes times ``amplitude``."""
    if isinstance(gait, DiscreteGait):
        if amplitude != 1.0:
            raise ValueError("a discrete gait has no amplitude")
        return dataclasses.replace(gait, state_duration=gait.duration_for(params) * factor)
    if isinstance(gait, PhaseGait):
        return dataclasses.replace(gait, period=gait.period * factor, lag=gait.lag * factor,
                                   amplitude_left=gait.amplitude_left * amplitude,
                                   amplitude_right=gait.amplitude_right * amplitude)
    if isinstance(gait, SegmentGait):
        return dataclasses.replace(gait, period=gait.period * factor,
                                   amplitude_left=gait.amplitude_left * amplitude,
                                   amplitude_right=gait.amplitude_right * amplitude)
    if isinstance(gait, TableGait):  # every contraction scaled: a shorter stroke
        return dataclasses.replace(gait, period=gait.period * factor, contraction=tuple(
            tuple(c * amplitude for c in row) for row in gait.contraction))
    raise ValueError(f"cannot slow {gait!r}")


def label(gait: Gait, params: RobotParams) -> str:
    """:func:`agents.gait_search.gait_label`, shortened for a :class:`SegmentGait`."""
    if isinstance(gait, SegmentGait):
        return (f"segment T={gait.period:.3g}s A={gait.amplitude_left:.2g}/"
                f"{gait.amplitude_right:.2g}")
    return gs.gait_label(gait, params)


def measure(params: RobotParams, gait: Gait, source: str) -> dict[str, Any]:
    """Body forward speed (m/s), yaw rate (rad/s) and friction power (W) of ``gait``."""
    period = gait.period_for(params)
    steps = round(period / DT)
    settle = max(1, math.ceil(SETTLE_S / period - 1e-9))
    periods = max(3, math.ceil(MEASURE_S / period - 1e-9))
    targets = gait.targets(params, DT, settle + periods)
    tr = simulate(params, targets, DT, record_every=params.substeps(DT))
    heading = tr.plate_heading.mean(axis=1)
    v, w = body_step_velocities(tr.com_xy, heading, DT)
    seg = slice(steps * settle, steps * (settle + periods))
    power = float((tr.dissipation[seg.stop] - tr.dissipation[seg.start]) / (periods * period))
    speed, rate = float(v[seg].mean()), float(w[seg].mean())
    weight = params.total_mass * params.gravity
    return {"source": source, "label": label(gait, params), "period": float(period),
            "forward_speed": speed, "yaw_rate": rate, "power": power,
            "cost_of_transport": power / (weight * abs(speed)) if speed != 0 else math.inf,
            "on_window": gs._on_grid(WINDOW_S, period) and gs._on_grid(period, DT),
            "gait": gait}


def optimised_source(result: dict[str, Any], name: str) -> str:
    """The source label of committed optimisation result ``name``: "cma-es NAME", or
    "table search NAME" for a table (``benchmarks/straight_ceiling.py``, ``turn_table.py``)."""
    table = result["best"]["gait"]["type"] == TableGait.__name__
    return f"{'table search' if table else 'cma-es'} {name}"


def candidates(params: RobotParams, tables: bool = False) -> list[tuple[Gait, str]]:
    """The gaits measured: the grid's straight and turning candidates, the presets, the
    CMA-ES gaits and, with ``tables``, the straight and turning tables."""
    out: list[tuple[Gait, str]] = []
    out += [(g, "grid straight") for g in gs.straight_candidates(params)]
    out += [(g, "grid turn") for g in gs.turn_candidates(params)]
    out += [(preset(name, params), "preset") for name in ("rectilinear", "circular_left")]
    names = ("straight", "turn", "straight_terrain") + (("straight_table", "turn_table")
                                                         if tables else ())
    for name in names:
        result = optimize_gait.load_result(name)
        if result is not None:
            out.append((result["best"]["gait_object"], optimised_source(result, name)))
    return out


def slowed_versions(params: RobotParams, seeds: list[tuple[Gait, str]]) -> list[tuple[Gait, str]]:
    out = []
    for gait, source in seeds:
        for factor in (1, 2, 3):
            amps = (1.0,) if isinstance(gait, DiscreteGait) else (0.25, 0.5, 0.75, 1.0)
            for amp in amps:
                if factor == 1 and amp == 1.0:
                    continue
                tag = f"{source}, slowed x{factor}" + (f" A x{amp:g}" if amp != 1 else "")
                out.append((slowed(gait, params, factor, amp), tag))
    return out


def library(results: list[dict[str, Any]], bins: int = BINS) -> list[dict[str, Any]]:
    """The lowest-power window-compatible gait in each of ``bins`` x ``bins`` (speed,
    |yaw rate|) cells, mirrored."""
    usable = [r for r in results if r["on_window"] and r["forward_speed"] > 0]
    v_max = max(r["forward_speed"] for r in usable)
    w_max = max(abs(r["yaw_rate"]) for r in usable)
    cells: dict[tuple[Any, int], dict[str, Any]] = {}
    for r in usable:
        key = (min(bins - 1, int(bins * r["forward_speed"] / v_max)),
               min(bins - 1, int(bins * abs(r["yaw_rate"]) / w_max)))
        if key not in cells or r["power"] < cells[key]["power"]:
            cells[key] = r
    # the reachable extremes stay, whatever their power: the fastest gait, the fastest turner
    for r in (max(usable, key=lambda r: r["forward_speed"]),
              max(usable, key=lambda r: abs(r["yaw_rate"]))):
        cells[("extreme", id(r))] = r
    chosen = []
    for r in sorted(cells.values(), key=lambda r: (r["forward_speed"], abs(r["yaw_rate"]))):
        left = r if r["yaw_rate"] >= 0 else {**r, "gait": r["gait"].mirror(),
                                              "yaw_rate": -r["yaw_rate"]}
        chosen.append(left)
        if left["yaw_rate"] > 1e-3:  # a turning gait: its mirror turns right
            chosen.append({**left, "gait": left["gait"].mirror(), "yaw_rate": -left["yaw_rate"],
                           "label": left["label"] + " (mirrored)"})
    return chosen


def row(r: dict[str, Any]) -> str:
    return (f"| {r['source']} | {r['label']} | {r['period']:g} | {1e3 * r['forward_speed']:.1f} "
            f"| {math.degrees(r['yaw_rate']):.2f} | {1e3 * r['power']:.1f} "
            f"| {r['cost_of_transport']:.2f} |")


HEAD = ("| source | gait | period (s) | forward speed (mm/s) | yaw rate (deg/s) "
        "| friction power (mW) | CoT |\n|---|---|---|---|---|---|---|")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", nargs="?", const=str(LIBRARY_PATH), default=None,
                    help=f"write the library JSON (default path {LIBRARY_PATH})")
    ap.add_argument("--tables", action="store_true",
                    help="also the straight and turning tables (benchmarks/straight_ceiling.py, "
                         "turn_table.py) and their slowed versions; the committed library "
                         "leaves them out (docs/results.md, command following)")
    ap.add_argument("--bins", type=int, default=BINS,
                    help=f"cells per axis of the library's binning (default {BINS})")
    args = ap.parse_args(argv)
    if args.bins < 1:
        raise SystemExit(f"--bins: {args.bins!r} must be >= 1")
    params = RobotParams.default()
    t0 = time.perf_counter()
    base = candidates(params, args.tables)
    results = [measure(params, g, s) for g, s in base]
    # slowed versions of the notable gaits: the fastest straight gait of each family, the
    # optimised gaits (CMA-ES, tables), the fastest turning gaits
    straight = [r for r in results if r["source"] == "grid straight"]
    turning = [r for r in results if r["source"] == "grid turn"]
    seeds = [max((r for r in straight if r["gait"].__class__ is cls and abs(r["yaw_rate"]) < 1e-3),
                 key=lambda r: r["forward_speed"]) for cls in (DiscreteGait, PhaseGait)]
    seeds += [r for r in results if r["source"].startswith(("cma-es", "table search"))]
    seeds += sorted(turning, key=lambda r: -abs(r["yaw_rate"]))[:3]
    results += [measure(params, g, s) for g, s in
                slowed_versions(params, [(r["gait"], r["source"]) for r in seeds])]
    elapsed = time.perf_counter() - t0
    print(f"{len(results)} gaits measured in {elapsed:.0f} s\n")

    print("## Notable gaits\n")
    print(HEAD)
    notable = {id(r): r for r in seeds}
    notable.update({id(r): r for r in results if r["source"] == "preset"})
    fwd = [r for r in results if r["forward_speed"] > 0]
    for best in (max(fwd, key=lambda r: r["forward_speed"]),
                 max(results, key=lambda r: abs(r["yaw_rate"]))):
        notable[id(best)] = best
    turners = [r for r in fwd if abs(r["yaw_rate"]) > math.radians(2.0)]
    tight = min(turners, key=lambda r: r["forward_speed"] / abs(r["yaw_rate"]))
    notable[id(tight)] = tight
    for r in notable.values():
        print(row(r))
    print(f"\ntightest turn (smallest forward speed per yaw rate among gaits turning over 2 "
          f"deg/s): radius v / w = {tight['forward_speed'] / abs(tight['yaw_rate']):.3f} m")
    back = [r for r in results if r["forward_speed"] < 0]
    print(f"gaits going backward: {len(back)}; fastest backward "
          + (f"{1e3 * min(r['forward_speed'] for r in back):.1f} mm/s" if back else "-"))

    print("\n## Envelope: forward speed at each yaw rate (all gaits, |yaw rate| binned)\n")
    print("| yaw rate (deg/s) | gaits | slowest forward (mm/s) | fastest forward (mm/s) "
          "| smallest radius (m) |\n|---|---|---|---|---|")
    w_top = max(abs(r["yaw_rate"]) for r in results)
    edges = np.linspace(0.0, w_top, 11)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        cell = [r for r in results if lo <= abs(r["yaw_rate"]) <= hi]
        if not cell:
            continue
        speeds = [r["forward_speed"] for r in cell]
        radii = [r["forward_speed"] / abs(r["yaw_rate"]) for r in cell
                 if r["yaw_rate"] != 0 and r["forward_speed"] > 0]
        print(f"| {math.degrees(lo):.1f} - {math.degrees(hi):.1f} | {len(cell)} "
              f"| {1e3 * min(speeds):.1f} | {1e3 * max(speeds):.1f} "
              f"| {min(radii) if radii else math.inf:.3f} |")

    lib = library(results, args.bins)
    print(f"\n## Library ({len(lib)} gaits: periods dividing {WINDOW_S:g} s, the lowest-power "
          f"gait of each of {args.bins} x {args.bins} cells and the extremes, mirrored)\n")
    print(HEAD)
    for r in lib:
        print(row(r))
    if args.write:
        payload = {
            "description": "CommandController's gait library, written by "
                           "benchmarks/command_gaits.py --write: measured on the dynamic model "
                           "at dt = 0.1 s with the default robot (forward speed of the body, "
                           "m/s; yaw rate of the body, rad/s; friction power, W)",
            "dt": DT, "model": "dynamic", "params": params.to_dict(), "window_s": WINDOW_S,
            "gaits": [{"source": r["source"], "label": r["label"],
                       "forward_speed": r["forward_speed"], "yaw_rate": r["yaw_rate"],
                       "power": r["power"], "gait": gs.gait_to_dict(r["gait"])} for r in lib],
        }
        Path(args.write).write_text(json.dumps(payload, indent=1) + "\n")
        print(f"\nwrote {args.write}")


if __name__ == "__main__":
    main()
