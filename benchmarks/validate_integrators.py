"""Accuracy of the default integrator: step convergence and the RK4 cross-check.

    python benchmarks/validate_integrators.py [--periods 5] [--physics-dt H] [--skip-explicit]

For every preset: the head displacement after ``--periods`` periods at the default
physics step h, at h/2 and h/4 (relative change), and the same for the explicit RK4
validation integrator with tanh(u / eps) friction at eps = 1e-4 and 5e-5 m/s. Also the
share of steps whose friction solve fell back to the smoothed solution. ``--physics-dt H``
starts from H s instead of the default robot's step (``--physics-dt 0.01``: 10, 5 and
2.5 ms).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from earthworm_gym import RobotParams, gaits, metrics, simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--periods", type=int, default=5)
    ap.add_argument("--skip-explicit", action="store_true")
    ap.add_argument("--physics-dt", type=float, default=None, metavar="H",
                    help="largest physics step, s (default: the default robot's)")
    args = ap.parse_args()
    p = RobotParams.default()
    if args.physics_dt is not None:
        p = p.replace(physics_dt=args.physics_dt)  # validated: in (0, 0.1]
    print(f"physics_dt = {p.physics_dt * 1e3:g} ms, {args.periods} periods\n")
    print("| preset | h (ms) | head displacement (mm) | vs h/2: change | per-period change "
          "| heading (deg) | smoothed steps |")
    print("|---|---|---|---|---|---|---|")
    for name in ("rectilinear", "circular_left", "circular_right", "sidewinding"):
        g = gaits.preset(name, p)
        res = []
        for f in (1, 2, 4):
            pp = p.replace(physics_dt=p.physics_dt / f)
            tr = simulate(pp, g.targets(pp, 0.5, args.periods), 0.5)
            res.append((pp.physics_dt, tr.head_xy[-1] - tr.head_xy[0], tr.head_heading[-1],
                        metrics.per_period(tr, g.period)["mean_displacement"], tr.smoothed_steps,
                        len(tr.time) - 1))
        for i, (h, d, th, ppd, bad, steps) in enumerate(res):
            if i + 1 < len(res):
                ch = np.linalg.norm(d - res[i + 1][1]) / np.linalg.norm(res[i + 1][1])
                chp = abs(ppd - res[i + 1][3]) / res[i + 1][3]
                chs, chps = f"{100 * ch:.3f} %", f"{100 * chp:.3f} %"
            else:
                chs = chps = "-"
            print(f"| {name} | {h * 1e3:g} | ({1e3 * d[0]:.2f}, {1e3 * d[1]:.2f}) | {chs} | "
                  f"{chps} | {np.degrees(th):.2f} | {bad}/{steps} |")
    if args.skip_explicit:
        return
    print("\n| preset | integrator | head displacement (mm) | differs from default by | wall s |")
    print("|---|---|---|---|---|")
    for name in ("rectilinear", "circular_left"):
        g = gaits.preset(name, p)
        tg = g.targets(p, 0.5, args.periods)
        t0 = time.perf_counter()
        d = simulate(p, tg, 0.5)
        td = time.perf_counter() - t0
        dd = d.head_xy[-1] - d.head_xy[0]
        print(f"| {name} | default (h = {p.physics_dt * 1e3:g} ms) | ({1e3 * dd[0]:.2f}, "
              f"{1e3 * dd[1]:.2f}) | - | {td:.2f} |")
        for eps in (1e-4, 5e-5):
            t0 = time.perf_counter()
            e = simulate(p, tg, 0.5, model="explicit", validation_eps=eps)
            te = time.perf_counter() - t0
            de = e.head_xy[-1] - e.head_xy[0]
            rel = np.linalg.norm(dd - de) / np.linalg.norm(de)
            print(f"| {name} | RK4, eps = {eps:g} m/s, h = {e.physics_dt * 1e6:.2f} us | "
                  f"({1e3 * de[0]:.2f}, {1e3 * de[1]:.2f}) | {100 * rel:.2f} % | {te:.1f} |")


if __name__ == "__main__":
    main()
