"""How do the Straight gaits cope with a robot that is not the one they were made for?

    python benchmarks/robustness.py [--policy PATH] [--factors 0.8 0.9 1.0 1.1 1.2]

The pretrained Straight policy was trained on the nominal robot and the hand-designed
gaits were searched on it. This script runs each of them, unchanged, on robots whose
actuator speed limit v_max, friction coefficients (xi_tp, xi_tn and xi_n together) or
plate mass (with J) are multiplied by each factor, and prints the speed (mm/s) of one
30 s Straight episode, measured as ``agents.evaluate`` measures it. Nothing in Straight's
dynamics is random (the start heading does not matter), so one episode per cell is exact.

Policies: the learned policy (its ``config.yaml`` gives the environment arguments), the
best grid-searched phase gait and discrete wave of ``agents.evaluate`` (from its search
cache, by default ``eval_out/`` in the current directory as ``agents.evaluate --out``
leaves it, or a fresh search of about a minute), and the paper's
rectilinear preset, all with the environment arguments of the learned policy's config, as
``agents.evaluate`` runs them. An open-loop gait's timing is fixed; a closed-loop policy
sees its actuators (whether it uses that is what the table shows).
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
    "plate mass": ("plate_mass",),
}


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
    args = ap.parse_args()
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
