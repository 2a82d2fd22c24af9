"""Where a Command-v0 policy stalls: spans in which it crawls far slower than commanded.

    python benchmarks/command_stalls.py [--runs DIR ...] [--episodes 200] [--seed 40000]
    python benchmarks/command_stalls.py --trace 30009 --runs runs/command_mirror_sharp2/s2

A *stall* is a span of at least ``--span`` s (default 2 s) in which the window-mean forward
speed (the task's 2.4 s mean, ``mean_forward_speed``) stays under ``--below`` (default
half) of a commanded window mean of at least ``--min-command`` (default 25 mm/s), the
first 3 s of an episode (the start from rest) left out. Per policy (every shipped seed of
``earthworm_gym/pretrained/command``, or the best models of ``--runs``, and
``CommandController``) on the episodes ``seed .. seed + episodes - 1``: the number of
stalls, the episodes with one, and the share of the episodes' steps spent stalled.

``--trace EPISODE`` prints instead, for the first policy of ``--runs``, that episode's
command and window means every second at the nominal physics step and at a quarter of it.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from agents.evaluate import load_learned_policy
from agents.evaluate.rollouts import observation_names, run_episodes
from agents.evaluate.runs import policy_zips
from earthworm_gym import pretrained
from earthworm_gym.params import RobotParams
from earthworm_gym.policies import CommandController

#: the start from rest left out (s)
SKIP_S = 3.0


def stalls(data: dict[str, np.ndarray], dt: float, min_command: float, below: float,
           span_s: float) -> tuple[int, int, float]:
    """``(stalls, episodes with one, share of steps stalled)`` of a rollout's ``data``
    (arrays ``(T, n)``: ``mean_forward_speed``, ``target_forward_speed``, m/s)."""
    v, target = data["mean_forward_speed"], data["target_forward_speed"]
    slow = (target >= min_command) & (v < below * target)
    slow[: round(SKIP_S / dt)] = False
    need = round(span_s / dt)
    count, episodes = 0, 0
    for column in slow.T:
        run, hit = 0, False
        for s in column:
            run = run + 1 if s else 0
            if run == need:  # one stall per span, counted when it reaches the length
                count, hit = count + 1, True
        episodes += hit
    return count, episodes, float(slow.mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", nargs="+", type=Path, help="run folders (default: the shipped seeds)")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=40000)
    ap.add_argument("--min-command", type=float, default=0.025, help="m/s")
    ap.add_argument("--below", type=float, default=0.5, help="share of the command")
    ap.add_argument("--span", type=float, default=2.0, help="s")
    ap.add_argument("--trace", type=int, default=None, help="an episode's reset seed")
    args = ap.parse_args()
    sources = args.runs or [pretrained.policy_dir("command")]
    zips = {name: path for d in sources for name, path in policy_zips(d).items()}
    if not zips:
        raise SystemExit("no Command-v0 policies: pass --runs")
    steps = 600  # Command-v0's 60 s episodes
    if args.trace is not None:
        name, path = next(iter(zips.items()))
        policy, kwargs, _ = load_learned_policy("command", path)
        p = kwargs["params"]
        runs = [run_episodes(policy, "command", {**kwargs, "params": p.replace(
            physics_dt=p.physics_dt / f)}, 1, args.trace, steps).data for f in (1.0, 4.0)]
        print(f"{name}, episode {args.trace}: command | window means at the nominal step | "
              "at a quarter step (mm/s, deg/s)")
        for t in range(0, steps, 10):
            cells = [f"{1e3 * d['mean_forward_speed'][t, 0]:6.1f} "
                     f"{np.degrees(d['mean_yaw_rate'][t, 0]):6.2f}" for d in runs]
            print(f"{t / 10:5.1f} s | {1e3 * runs[0]['target_forward_speed'][t, 0]:6.1f} "
                  f"{np.degrees(runs[0]['target_yaw_rate'][t, 0]):6.2f} | {cells[0]} | {cells[1]}")
        return
    t0 = time.perf_counter()
    print(f"stalls of at least {args.span:g} s under {args.below:g} of a command of at least "
          f"{1e3 * args.min_command:g} mm/s, {args.episodes} episodes (seeds {args.seed}.."
          f"{args.seed + args.episodes - 1})\n")
    print("| policy | stalls | episodes with one | share of steps stalled |")
    print("|---|---|---|---|")
    params = RobotParams.default()
    policies = {name: load_learned_policy("command", path)[:2] for name, path in zips.items()}
    policies[CommandController.__name__] = (
        CommandController(params, 0.1, observation_names("command", {})), {})
    for name, (policy, kwargs) in policies.items():
        ro = run_episodes(policy, "command", kwargs, args.episodes, args.seed, steps)
        n, eps, share = stalls(ro.data, float(kwargs.get("dt", 0.1)), args.min_command,
                               args.below, args.span)
        print(f"| {name} | {n} | {eps} of {args.episodes} | {100 * share:.2f} % |", flush=True)
    print(f"\n[{time.perf_counter() - t0:.0f} s]")


if __name__ == "__main__":
    main()
