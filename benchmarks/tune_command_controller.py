"""Does the command controller's feedback have better settings? A grid over its gains,
settling delay and correction limit on Command-v0 episodes that no table reports.

    python benchmarks/tune_command_controller.py [--episodes 40] [--seed 1000] [--library PATH]   # 2-3 min

Every setting of :class:`earthworm_gym.policies.CommandController`'s ``speed_gain``,
``yaw_rate_gain`` (1/s), ``settle_s`` (s) and ``max_correction`` in the grid below runs the
same ``--episodes`` random 60 s episodes (seeds ``--seed`` on; the evaluations use 20000
on); printed: each setting's mean speed and yaw-rate RMS errors (mm/s, deg/s, the
evaluation's definitions) and the best settings by the sum of the two errors over the
defaults' (lower is better). The defaults are the baseline's settings when no setting
beats them. ``--library`` runs the controller on another gait library (a JSON of
``benchmarks/command_gaits.py --write PATH``), its scores printed also over the committed
library's defaults.
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluate.metrics import episode_metrics
from agents.evaluate.rollouts import observation_names, run_episodes
from earthworm_gym.params import RobotParams
from earthworm_gym.policies import CommandController, command_library

GAINS = (0.0, 0.3, 1.0, 3.0)
SETTLE_S = (0.0, 1.2, 2.4, 4.8)
MAX_CORRECTION = (0.25, 0.5)


def errors(params: RobotParams, names: tuple[str, ...], episodes: int, seed: int,
           **kwargs: Any) -> tuple[float, float]:
    """Mean speed (mm/s) and yaw-rate (deg/s) RMS errors of the controller with ``kwargs``."""
    ro = run_episodes(CommandController(params, 0.1, names, **kwargs), "command", {},
                      episodes, seed, 600)
    m = episode_metrics("command", ro, params)
    return float(np.mean(m["speed_rms_error_mm_s"])), float(np.mean(m["yaw_rate_rms_error_deg_s"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--library", type=Path, default=None,
                    help="a gait library JSON (default: the package's)")
    args = ap.parse_args()
    if args.library is not None and not args.library.is_file():
        raise SystemExit(f"--library: {str(args.library)!r} is not a file")
    params = RobotParams.default()
    names = observation_names("command", {})
    v0, w0 = errors(params, names, args.episodes, args.seed)
    print(f"defaults, the package's library: speed {v0:.2f} mm/s, yaw rate {w0:.3f} deg/s")
    library = {} if args.library is None else {"library": command_library(args.library)}
    if library:
        v, w = errors(params, names, args.episodes, args.seed, **library)
        print(f"defaults, {args.library} ({len(library['library'])} gaits): speed {v:.2f} "
              f"mm/s, yaw rate {w:.3f} deg/s; {v / v0 + w / w0:.3f}")
    rows = []
    for kv, kw, settle, clip in itertools.product(GAINS, GAINS, SETTLE_S, MAX_CORRECTION):
        v, w = errors(params, names, args.episodes, args.seed, speed_gain=kv,
                      yaw_rate_gain=kw, settle_s=settle, max_correction=clip, **library)
        rows.append((v / v0 + w / w0, v, w, kv, kw, settle, clip))
        print(f"speed_gain {kv:.1f} yaw_rate_gain {kw:.1f} settle_s {settle:.1f} "
              f"max_correction {clip:.2f}: {v:.2f} mm/s {w:.3f} deg/s", flush=True)
    rows.sort()
    print("\nbest (sum of the errors over the package library's defaults'; 2.0 = the "
          "defaults):")
    for score, v, w, kv, kw, settle, clip in rows[:5]:
        print(f"  {score:.3f}: speed_gain {kv}, yaw_rate_gain {kw}, settle_s {settle}, "
              f"max_correction {clip}: {v:.2f} mm/s, {w:.3f} deg/s")


if __name__ == "__main__":
    main()
