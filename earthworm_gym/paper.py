"""Reproduce the paper's comparison of the dynamic and the kinematic model.

The paper: *Dynamic models for Planar Peristaltic Locomotion of a Metameric Earthworm-like
Robot* (Zhou, Fang, Bi, Xu).

    python -m earthworm_gym.paper [--periods 10] [--out paper_figures]

runs the rectilinear, sidewinding and circular presets on both models, prints the
quantities of the paper's Figs. 2b, 3b and 4b side by side (average velocity; the
slope of the sidewinding path; the radius of the circular path) and saves a PNG of
the head trajectories of both models like Figs. 2c, 3c and 4c.
``--search-sidewinding`` lists the n2 = n3 = 1 state strings by how straight they go.
"""

from __future__ import annotations

import argparse
import itertools
import math
from pathlib import Path

from . import gaits, metrics
from .params import RobotParams
from .simulate import Trajectory, simulate

FAMILIES = (("rectilinear", "rectilinear"), ("sidewinding", "sidewinding"),
            ("circular", "circular_left"))


def run_comparison(params: RobotParams, periods: int = 10, dt_control: float = 0.1
                   ) -> tuple[list[dict], dict[tuple[str, str], Trajectory]]:
    """Run each family's preset on both models; returns table rows and trajectories."""
    rows = []
    trajs = {}
    for family, name in FAMILIES:
        gait = gaits.preset(name, params)
        targets = gait.targets(params, dt_control, periods)
        for model in ("dynamic", "kinematic"):
            tr = simulate(params, targets, dt_control, model=model,
                          record_every=params.substeps(dt_control))
            trajs[(family, model)] = tr
            pp = metrics.per_period(tr, gait.period)
            row = {
                "family": family, "gait": gait.states, "model": model,
                "velocity_mm_s": 1e3 * metrics.average_velocity(tr, gait.period),
                "displacement_per_period_mm": 1e3 * pp["mean_displacement"],
                "heading_change_per_period_deg": math.degrees(pp["mean_heading_change"]),
                "slope_deg": math.nan, "radius_m": math.nan,
                "cost_of_transport": metrics.cost_of_transport(tr, period=gait.period),
            }
            if family == "sidewinding":
                row["slope_deg"] = math.degrees(metrics.sidewinding_slope(tr, gait.period))
            if family == "circular":
                row["radius_m"] = metrics.circle_radius(tr, gait.period)
            rows.append(row)
    return rows, trajs


def format_table(rows: list[dict]) -> str:
    """Markdown table of :func:`run_comparison` rows."""
    head = ("| family | gait | model | velocity (mm/s) | per period (mm) | heading/period (deg) "
            "| slope (deg) | radius (m) | cost of transport |")
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        def f(x, fmt):
            return "-" if (isinstance(x, float) and math.isnan(x)) else format(x, fmt)
        lines.append(
            f"| {r['family']} | {r['gait']} | {r['model']} | {r['velocity_mm_s']:.2f} | "
            f"{r['displacement_per_period_mm']:.2f} | {r['heading_change_per_period_deg']:.2f} | "
            f"{f(r['slope_deg'], '.1f')} | {f(r['radius_m'], '.3f')} | "
            f"{r['cost_of_transport']:.2f} |"
        )
    return "\n".join(lines)


def plot_trajectories(trajs: dict, path: Path) -> Path:
    """PNG of head trajectories, one panel per family, both models overlaid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.4))
    for ax, (family, _name) in zip(axes, FAMILIES, strict=True):
        for model, style in (("dynamic", "-"), ("kinematic", "--")):
            tr = trajs[(family, model)]
            ax.plot(1e3 * tr.head_xy[:, 0], 1e3 * tr.head_xy[:, 1], style, label=model)
        ax.set_title(f"{family} ({trajs[(family, 'dynamic')].params.n_segments} segments)")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle("Head trajectories: dynamic vs kinematic model (cf. paper Figs. 2c-4c)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def search_sidewinding(params: RobotParams, periods: int = 6) -> list[tuple]:
    """(|heading change per period| rad, states, slope deg dynamic, slope deg kinematic) of
    every distinct n2 = n3 = 1 state string, straightest first."""
    n = params.n_segments
    seen = set()
    out = []
    for n1 in range(0, n - 1):
        base = "23" + "1" * n1 + "0" * (n - 2 - n1)
        for perm in set(itertools.permutations(base)):
            s = "".join(perm)
            canon = min(s[i:] + s[:i] for i in range(n))  # rotations are the same gait
            if canon in seen:
                continue
            seen.add(canon)
            g = gaits.DiscreteGait(s, 1, params.gait_state_duration)
            slopes = []
            turn = 0.0
            for model in ("dynamic", "kinematic"):
                tr = simulate(params, g.targets(params, 0.1, periods), 0.1, model=model,
                              record_every=params.substeps(0.1))
                if model == "dynamic":
                    turn = abs(metrics.heading_change_per_period(tr, g.period))
                slopes.append(math.degrees(metrics.sidewinding_slope(tr, g.period)))
            out.append((turn, s, slopes[0], slopes[1]))
    out.sort()
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--periods", type=int, default=10, help="gait periods per run (>= 3)")
    ap.add_argument("--out", type=Path, default=Path("paper_figures"), help="output folder")
    ap.add_argument("--robot", type=Path, default=None,
                    help="robot YAML (default: the package's, earthworm_gym/data/robot.yaml)")
    ap.add_argument("--search-sidewinding", action="store_true")
    args = ap.parse_args(argv)
    if args.periods < 3:
        ap.error(f"--periods = {args.periods}: must be >= 3 (one settling period and two to measure)")
    params = RobotParams.default() if args.robot is None else RobotParams.from_yaml(args.robot)
    if args.search_sidewinding:
        print("| |heading change| per period (rad) | states | slope dynamic (deg) | slope kinematic (deg) |")
        print("|---|---|---|---|")
        for turn, s, sd, sk in search_sidewinding(params)[:15]:
            print(f"| {turn:.2e} | {s} | {sd:.1f} | {sk:.1f} |")
        return
    rows, trajs = run_comparison(params, args.periods)
    print(format_table(rows))
    png = plot_trajectories(trajs, args.out / "paper_trajectories.png")
    print(f"\nsaved {png}")


if __name__ == "__main__":
    main()
