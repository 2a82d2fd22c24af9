"""How do the Straight gaits cope with a robot that is not the one they were made for?

    python benchmarks/robustness.py [--policy PATH] [--factors 0.8 0.9 1.0 1.1 1.2]
    python benchmarks/robustness.py --terrain [--episodes 8] [--plot docs/robustness_terrain.png]

The pretrained Straight policy was trained on the nominal robot and the hand-designed
gaits were searched on it. This script runs each of them, unchanged, on robots whose
actuator speed limit v_max, friction coefficients (xi_tp, xi_tn and xi_n together), backward
friction alone (the bristles' anisotropy xi_tn / xi_tp) or plate mass (with J) are
multiplied by each factor, and prints the speed (mm/s) of one
30 s Straight episode, measured as ``agents.evaluate`` measures it. Nothing in Straight's
dynamics is random (the start heading does not matter), so one episode per cell is exact.

Policies: the learned policy (its ``config.yaml`` gives the environment arguments), the
best grid-searched phase gait and discrete wave of ``agents.evaluate`` (from its search
cache, by default ``eval_out/`` in the current directory as ``agents.evaluate --out``
leaves it, or a fresh search of about a minute), and the paper's
rectilinear preset, all with the environment arguments of the learned policy's config, as
``agents.evaluate`` runs them. An open-loop gait's timing is fixed; a closed-loop policy
sees its actuators (whether it uses that is what the table shows).

``--terrain``: the same policies, plus the CMA-ES gait of ``agents.optimize_gait``, on the
terrain generators of :mod:`earthworm_gym.terrain` at rising severity (:data:`TERRAINS`),
each cell the mean speed over ``--episodes`` episodes (seeds 0, 1, ...: every robot draws
its own field, the same for every policy), with the spread over episodes; the flat
floor is severity 0. ``--plot`` draws the curves of speed against severity.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from agents import evaluate as ev
from earthworm_gym import RobotParams

EPISODE_S = 30.0  # s, the registered Straight-v0 episode
#: parameter name -> RobotParams fields scaled together
SCALED = {
    "actuator speed": ("actuator_speed",),
    "friction": ("xi_tp", "xi_tn", "xi_n"),
    "friction ratio (backward / forward)": ("xi_tn",),
    "plate mass": ("plate_mass",),
}


#: terrain study: name -> (severities, severity -> the env's terrain spec; None: flat)
TERRAINS = {
    "patches": ((0.0, 0.3, 0.6, 0.9), lambda s: None if s == 0 else {
        "kind": "patches", "density": 1.0, "factor": (1.0 - s, 1.0 + s)}),
    "stripes across": ((0.0, 0.3, 0.6, 0.9), lambda s: None if s == 0 else {
        "kind": "stripes", "width": 0.3, "factors": (1.0 - s, 1.0 + s), "orientation": "across"}),
    "gap (width, m)": ((0.0, 0.1, 0.2, 0.3), lambda w: None if w == 0 else {
        "kind": "gap", "width": (w, w), "distance": (0.3, 0.6), "orientation": "across"}),
}


def terrain_study(rows: list[tuple[str, Any]], env_kwargs: dict[str, Any], params: RobotParams,
                  episodes: int, plot: Path | None) -> None:
    """Print mean speed (mm/s) +- std over episodes per policy, terrain and severity."""
    dt = float(env_kwargs.get("dt", 0.1))
    steps = int(round(EPISODE_S / dt))
    curves: dict[str, dict[str, list[float]]] = {}
    for name, (severities, spec) in TERRAINS.items():
        print(f"**{name}** (severity: {'band width, m' if 'gap' in name else 'factors 1 -+ s'})\n")
        print("| policy | " + " | ".join(f"{s:g}" for s in severities) + " |")
        print("|---|" + "---|" * len(severities))
        for label, policy in rows:
            cells, means = [], []
            for sev in severities:
                kw = {**env_kwargs, "params": params, "terrain": spec(sev)}
                ro = ev.run_episodes(policy, "straight", kw, episodes, 0, steps)
                v = ev.episode_metrics("straight", ro, params)["speed_mm_s"]
                means.append(float(v.mean()))
                cells.append(f"{v.mean():.1f} ± {v.std():.1f}")
            curves.setdefault(name, {})[label] = means
            print(f"| {label} | " + " | ".join(cells) + " |", flush=True)
        print()
    if plot is not None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, len(TERRAINS), figsize=(4.2 * len(TERRAINS), 3.6),
                                 sharey=True)
        for ax, (name, (severities, _)) in zip(axes, TERRAINS.items(), strict=True):
            for label, means in curves[name].items():
                ax.plot(severities, means, marker="o", label=label.split(":")[0][:40])
            ax.set_title(name)
            ax.set_xlabel("band width (m)" if "gap" in name else "severity s (factors 1 -+ s)")
            ax.grid(alpha=0.3)
        axes[0].set_ylabel(f"speed over {EPISODE_S:g} s (mm/s)")
        axes[0].legend(fontsize=7)
        fig.tight_layout()
        plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(plot, dpi=120)
        print(f"curves -> {plot}")


def scaled(params: RobotParams, fields: tuple[str, ...], factor: float) -> RobotParams:
    """``params`` with ``fields`` multiplied by ``factor`` (the plate inertia follows the
    mass when it is derived from it, ``plate_inertia: null``)."""
    return params.replace(**{f: getattr(params, f) * factor for f in fields})


def speed_mm_s(policy: ev.Policy, env_kwargs: dict[str, Any], params: RobotParams) -> float:
    """Speed (mm/s) of one ``EPISODE_S`` Straight episode (seed 0) of ``policy`` on ``params``."""
    dt = float(env_kwargs.get("dt", 0.1))
    steps = int(round(EPISODE_S / dt))
    ro = ev.run_episodes(policy, "straight", {**env_kwargs, "params": params}, 1, 0, steps)
    return float(ev.episode_metrics("straight", ro, params)["speed_mm_s"][0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", type=Path, default=ev.default_policy_path("straight"))
    ap.add_argument("--factors", type=float, nargs="+", default=[0.8, 0.9, 1.0, 1.1, 1.2])
    ap.add_argument("--cache", type=Path, default=Path("eval_out"),
                    help="folder of agents.evaluate's gait-search cache (default eval_out)")
    ap.add_argument("--terrain", action="store_true",
                    help="the terrain study instead of the robot-parameter tables")
    ap.add_argument("--episodes", type=int, default=8, help="episodes per terrain cell")
    ap.add_argument("--plot", type=Path, default=None, help="terrain curves PNG")
    args = ap.parse_args()
    if args.episodes < 1:
        raise SystemExit(f"--episodes: {args.episodes!r} must be >= 1")
    for f in args.factors:
        if not f > 0:
            raise SystemExit(f"--factors: {f!r} must be > 0")
    t0 = time.perf_counter()
    learned, env_kwargs, _ = ev.load_learned_policy("straight", args.policy, log=lambda *a: None)
    nominal = env_kwargs.pop("params")
    dt = float(env_kwargs.get("dt", 0.1))
    searched = ev.searched_gaits("straight", "dynamic", nominal, dt, args.cache,
                                 log=lambda m: print(m, file=sys.stderr))
    names = ev.observation_names("straight", {**env_kwargs, "params": nominal})
    rows = [("learned (PPO)", learned)]
    rows += [(b.label, b.policy) for b in ev.baseline_policies("straight", nominal, dt, names, searched)
             if b.name != "sidewinding"]
    if args.terrain:
        print(f"dynamic model; speed (mm/s) over {EPISODE_S:g} s Straight episodes, mean ± std "
              f"over {args.episodes} episodes (seeds 0-{args.episodes - 1}); policy "
              f"{args.policy}\n")
        terrain_study(rows, env_kwargs, nominal, args.episodes, args.plot)
        print(f"({time.perf_counter() - t0:.0f} s)")
        return

    print(f"dynamic model; speed (mm/s) over one {EPISODE_S:g} s Straight episode; policy "
          f"{args.policy}; gaits searched on the nominal robot\n")
    for what, fields in SCALED.items():
        print(f"**{what}** x factor ({', '.join(fields)})\n")
        print("| policy | " + " | ".join(f"x {f:g}" for f in args.factors) + " |")
        print("|---|" + "---|" * len(args.factors))
        for label, policy in rows:
            cells = [f"{speed_mm_s(policy, env_kwargs, scaled(nominal, fields, f)):.2f}"
                     for f in args.factors]
            print(f"| {label} | " + " | ".join(cells) + " |", flush=True)
        print()
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
