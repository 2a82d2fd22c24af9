"""Where a held gait's energy goes: friction work per metre, by the way the plates slide.

    python benchmarks/command_slip.py [--runs DIR ...] [--speeds 45 90 120] [--seed 0]

Coulomb friction in each plate's own frame (docs/model.md, "Friction") makes a sliding
plate dissipate ``m g (xi_tp f + xi_tn b + xi_n s)`` over a step in which it slides ``f``
forward, ``b`` backward and ``s`` sideways (m; a sticking plate dissipates nothing), so the
friction energy splits exactly by direction. ``xi_tp`` (0.15) is also the floor of any
gait's cost of transport (docs/results.md, "The energy frontier"): a gait that slides its
plates only forward, and each plate only as far as the body goes, sits on it; the energy of
backward (``xi_tn`` = 0.6) and sideways (``xi_n``) sliding, and of forward sliding beyond
the body's own travel, is what lifts it above.

For each commanded speed (``--speeds``, mm/s; yaw rate zero) every policy (the shipped
Command-v0 seeds, or the best models of ``--runs``, and the ``CommandController``) runs
60 s of Command-v0 from rest, closed loop; its actuator targets are then replayed open loop
through :func:`earthworm_gym.simulate.simulate`, which records every physics step (the
replay's friction energy is printed beside the environment's: they agree). The frontier
gait of the speed's band (``agents/data/energy_frontier.json``) runs open loop, measured
over whole periods (at least 40 s after at least 20 s). Over the last 40 s (the gait: its
whole periods), per metre the centre of mass travels: the plates' slide forward, backward and
sideways (summed over the plates, m/m; the robot's weight is spread over them alike), and
the cost of transport with the part each direction contributes
(``xi W_plate slide / (M g distance)``). A plate's frame is its heading at the start of the
step (``Trajectory.plate_slides``): the three parts sum to the recorded energy within the
"split gap" printed (the frame turns a little during a step).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from agents.evaluate import load_learned_policy
from agents.evaluate.frontier import frontier_bands, hand_frontier
from agents.evaluate.rollouts import observation_names, run_episodes
from agents.evaluate.runs import labelled_policy_zips
from earthworm_gym import pretrained
from earthworm_gym.gaits import gait_from_dict
from earthworm_gym.params import RobotParams
from earthworm_gym.physics.actuator import command_targets
from earthworm_gym.policies import CommandController
from earthworm_gym.simulate import Trajectory, simulate

#: episode length and the final part measured (s), as agents.evaluate's frontier
HOLD_S, MEASURE_S = 60.0, 40.0
DT = 0.1


def closed_loop_targets(policy, env_kwargs: dict, speed: float, seed: int,
                        params: RobotParams) -> tuple[np.ndarray, float]:
    """Actuator targets (T, n, 2) m a policy sets over one held episode
    (:func:`agents.evaluate.rollouts.run_episodes`, as the frontier evaluation holds a
    command; its actions mapped to targets by the environment's own
    :func:`~earthworm_gym.physics.actuator.command_targets`), and the environment's friction
    energy over its last :data:`MEASURE_S` s (J)."""
    steps = round(HOLD_S / DT)
    ro = run_episodes(policy, "command", env_kwargs, 1, seed, steps,
                      options={"command": (speed, 0.0)})
    actions = np.ascontiguousarray(ro.actions[:, 0, :], dtype=np.float64)  # (T, 2n)
    targets, clipped = np.empty_like(actions), np.empty_like(actions)
    if not command_targets(actions, np.ones_like(actions), clipped, targets,
                           np.empty(len(actions)), params.length_contracted,
                           params.length_relaxed):
        raise ValueError("the policy's actions are not finite")
    energy = ro.data["dissipation"][1:, 0]
    return targets.reshape(steps, -1, 2), float(np.sum(energy[-round(MEASURE_S / DT):]))


def slide_split(tr: Trajectory, params: RobotParams, measure_s: float = MEASURE_S
                ) -> dict[str, float]:
    """Over the trajectory's last ``measure_s`` s: speed (m/s), cost of transport, the
    slides per metre travelled (m/m) and each direction's part of the cost of transport."""
    k0 = int(np.searchsorted(tr.time, tr.time[-1] - measure_s - 1e-9))
    along, across = (x[k0:] for x in tr.plate_slides())  # (K-1-k0, N) m, + forward
    fwd = float(np.clip(along, 0.0, None).sum())
    back = float(np.clip(-along, 0.0, None).sum())
    side = float(np.abs(across).sum())
    com = tr.com_xy[k0:]
    th0 = tr.plate_heading[k0].mean()
    heading = np.array([np.cos(th0), np.sin(th0)])
    dist = float((com[-1] - com[0]) @ heading)           # along the start heading, m
    energy = float(tr.dissipation[-1] - tr.dissipation[k0])
    weight = params.total_mass * params.gravity
    plate_w = params.plate_mass * params.gravity
    parts = {"forward": params.xi_tp * fwd, "backward": params.xi_tn * back,
             "sideways": params.xi_n * side}
    per_m = 1.0 / dist if dist > 0 else math.nan  # a robot that did not go forward: NaN
    return {"speed": dist / measure_s, "cot": energy / weight * per_m,
            "slide_forward": fwd * per_m, "slide_backward": back * per_m,
            "slide_sideways": side * per_m,
            **{f"cot_{k}": plate_w * v / weight * per_m for k, v in parts.items()},
            "split_gap": plate_w * sum(parts.values()) / energy - 1.0 if energy > 0 else 0.0,
            "energy": energy}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", nargs="+", type=Path, help="run folders (default: the shipped seeds)")
    ap.add_argument("--speeds", nargs="+", type=float, default=[45.0, 90.0, 120.0],
                    help="commanded forward speeds (mm/s); each uses the frontier band nearest it")
    ap.add_argument("--seed", type=int, default=0, help="the episodes' reset seed")
    args = ap.parse_args()
    params = RobotParams.default()
    zips = labelled_policy_zips(args.runs or [pretrained.policy_dir("command")])
    policies = {}
    for name, path in zips.items():
        policy, kwargs, _ = load_learned_policy("command", path, log=lambda *a: None)
        extra = [k for k in ("terrain", "actuator_faults") if kwargs.get(k) is not None]
        if float(kwargs.get("dt", DT)) != DT or kwargs.get("params", params) != params or extra:
            raise SystemExit(f"{path}: trained with dt {kwargs.get('dt')}, another robot or "
                             f"{extra}; this replay is for the default robot at dt = {DT} s")
        policies[f"learned {name}"] = (policy, kwargs)
    policies["CommandController"] = (
        CommandController(params, DT, observation_names("command", {})), {})
    bands = frontier_bands(hand_frontier())
    print(f"held from rest for {HOLD_S:g} s, the last {MEASURE_S:g} s measured; slides per "
          f"metre travelled (summed over the {params.n_segments + 1} plates); cost of transport "
          f"and its parts (xi_tp {params.xi_tp:g}, xi_tn {params.xi_tn:g}, xi_n {params.xi_n:g})\n")
    print("| command (mm/s) | gait | speed (mm/s) | cost of transport | forward slide | backward "
          "slide | sideways slide | forward part | backward part | sideways part | split gap | "
          "replay energy / env's |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for v_mm in args.speeds:
        band = min(bands, key=lambda b: abs(1e3 * b["target_speed"] - v_mm))
        gait = gait_from_dict(band["gait"]["definition"])
        period = gait.period_for(params)
        settle = int(np.ceil((HOLD_S - MEASURE_S) / period - 1e-9))
        measured = int(np.ceil(MEASURE_S / period - 1e-9))
        rows = [(f"frontier: {band['gait']['label']}",
                 simulate(params, gait.targets(params, DT, settle + measured), DT), None,
                 measured * period)]
        for label, (policy, kwargs) in policies.items():
            targets, env_energy = closed_loop_targets(policy, kwargs, 1e-3 * v_mm, args.seed,
                                                      params)
            rows.append((label, simulate(params, targets, DT), env_energy, MEASURE_S))
        for label, tr, env_energy, measure_s in rows:
            m = slide_split(tr, params, measure_s)
            agree = "-" if not env_energy else f"{m['energy'] / env_energy:.6f}"
            print(f"| {v_mm:g} | {label} | {1e3 * m['speed']:.1f} | {m['cot']:.3f} | "
                  f"{m['slide_forward']:.2f} | {m['slide_backward']:.3f} | {m['slide_sideways']:.3f} | "
                  f"{m['cot_forward']:.3f} | {m['cot_backward']:.3f} | {m['cot_sideways']:.3f} | "
                  f"{100 * m['split_gap']:+.2f} % | {agree} |", flush=True)


if __name__ == "__main__":
    main()
