"""What gait a Command-v0 policy plays under a held command: its period and its strokes.

    python benchmarks/command_held_gait.py [--runs DIR ...] [--speed 0.14] [--yaw-rate 0] [--seed 0]

Each policy (every shipped seed of ``earthworm_gym/pretrained/command``, or the best models
of ``--runs``) runs one 60 s episode from rest with the command fixed to ``--speed`` (m/s)
and ``--yaw-rate`` (rad/s). Over the last 40 s it prints the body's mean forward speed, the
period of the actuator targets' strongest frequency (the peak of their summed power
spectrum), and how many of the 12 actuators stroke (their target ranges over more than half
of [-1, 1]); the rest are held in a posture.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from agents.evaluate import load_learned_policy
from agents.evaluate.rollouts import run_episodes
from agents.evaluate.runs import labelled_policy_zips
from earthworm_gym import pretrained

#: episode length and the final part measured (s)
HOLD_S, MEASURE_S = 60.0, 40.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", nargs="+", type=Path, help="run folders (default: the shipped seeds)")
    ap.add_argument("--speed", type=float, default=0.14, help="commanded forward speed (m/s)")
    ap.add_argument("--yaw-rate", type=float, default=0.0, help="commanded yaw rate (rad/s)")
    ap.add_argument("--seed", type=int, default=0, help="the episode's reset seed")
    args = ap.parse_args()
    sources = args.runs or [pretrained.policy_dir("command")]
    zips = labelled_policy_zips(sources)
    if not zips:
        raise SystemExit("no Command-v0 policies: pass --runs")
    print(f"command held at {1e3 * args.speed:g} mm/s and {np.degrees(args.yaw_rate):g} deg/s "
          f"from rest, episode {args.seed}; the last {MEASURE_S:g} s of {HOLD_S:g} s\n")
    print("| policy | speed (mm/s) | targets' strongest period (s) | actuators stroking |")
    print("|---|---|---|---|")
    for name, path in zips.items():
        policy, kwargs, _ = load_learned_policy("command", path)
        dt = float(kwargs.get("dt", 0.1))
        ro = run_episodes(policy, "command", kwargs, 1, args.seed, round(HOLD_S / dt),
                          options={"command": (args.speed, args.yaw_rate)})
        targets = np.clip(ro.actions[:, 0, :], -1.0, 1.0)
        speeds = ro.data["body_forward_speed"][1:, 0]
        a = np.array(targets[-round(MEASURE_S / dt):])
        power = (np.abs(np.fft.rfft(a - a.mean(axis=0), axis=0)) ** 2).sum(axis=1)
        freq = np.fft.rfftfreq(len(a), dt)
        peak = 1 + int(np.argmax(power[1:]))  # the strongest non-zero frequency
        stroking = int(((a.max(axis=0) - a.min(axis=0)) > 1.0).sum())
        print(f"| {name} | {1e3 * np.mean(speeds[-len(a):]):.1f} | {1.0 / freq[peak]:.2f} | "
              f"{stroking} of {a.shape[1]} |", flush=True)


if __name__ == "__main__":
    main()
