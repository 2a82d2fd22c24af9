"""Where a Command-v0 policy stalls: spans in which it crawls far slower than commanded.

    python benchmarks/command_stalls.py [--runs DIR ...] [--episodes 200] [--seed 40000]
    python benchmarks/command_stalls.py --trace 30009     # the shipped default, one episode

A *stall* is a span of at least ``--span`` s (default 2 s) in which the window-mean forward
speed (the task's 2.4 s mean, ``mean_forward_speed``) stays under ``--below`` (default
half) of a commanded speed of at least ``--min-command`` (default 25 mm/s) that has been
held for a whole window (its window mean equals it: a robot still catching up with a
change of command is slow, not stalled), the first 3 s of an episode (the start from rest)
left out. Per policy (every shipped seed of
``earthworm_gym/pretrained/command``, or the best models of ``--runs``, and
``CommandController``) on the episodes ``seed .. seed + episodes - 1``: the number of
stalls, the episodes with one, and the share of the steps after the start spent in one.

``--trace EPISODE`` prints instead, for the first policy of ``--runs`` (else the shipped
default), that episode's command and window means every second at the nominal physics step
and at a quarter of it.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from agents.evaluate import load_learned_policy
from agents.evaluate.rollouts import observation_names, run_episodes
from agents.evaluate.runs import labelled_policy_zips
from earthworm_gym import pretrained
from earthworm_gym.params import RobotParams
from earthworm_gym.policies import CommandController

#: the start from rest left out, and Command-v0's episode length (s)
SKIP_S = 3.0
EPISODE_S = 60.0


def stalls(data: dict[str, np.ndarray], dt: float, min_command: float, below: float,
           span_s: float) -> tuple[int, int, float]:
    """``(stalls, episodes with one, share of the steps after the start spent in one)`` of a
    rollout's ``data`` (arrays ``(T, n)``, m/s: ``mean_forward_speed``, ``target_forward_speed``
    and ``command_forward_speed``); a slow span shorter than ``span_s`` is not a stall."""
    v, target = data["mean_forward_speed"], data["target_forward_speed"]
    command = data["command_forward_speed"]
    held = np.isclose(target, command, rtol=1e-9, atol=1e-12)  # the window holds one command
    skip = round(SKIP_S / dt)
    slow = (held & (command >= min_command) & (v < below * command))[skip:]
    need = round(span_s / dt)
    count, episodes, stalled = 0, 0, 0
    for column in slow.T:
        run, hit = 0, False
        for s in np.append(column, False):  # a closing False ends the last span
            if s:
                run += 1
                continue
            if run >= need:  # a span that reached the length: one stall, all its steps
                count, hit, stalled = count + 1, True, stalled + run
            run = 0
        episodes += hit
    return count, episodes, stalled / slow.size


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
    zips = labelled_policy_zips(sources)
    if not zips:
        raise SystemExit("no Command-v0 policies: pass --runs")
    if args.trace is not None:  # the first policy of --runs, or the shipped default
        name, path = (next(iter(zips.items())) if args.runs
                      else ("shipped default", pretrained.model_path("command")))
        policy, kwargs, _ = load_learned_policy("command", path)
        p, steps = kwargs["params"], round(EPISODE_S / float(kwargs.get("dt", 0.1)))
        runs = [run_episodes(policy, "command", {**kwargs, "params": p.replace(
            physics_dt=p.physics_dt / f)}, 1, args.trace, steps).data for f in (1.0, 4.0)]
        print(f"{name}, episode {args.trace}: command | window means at the nominal step | "
              "at a quarter step (mm/s, deg/s)")
        for t in range(0, steps, max(1, round(1.0 / float(kwargs.get("dt", 0.1))))):
            cells = [f"{1e3 * d['mean_forward_speed'][t, 0]:6.1f} "
                     f"{np.degrees(d['mean_yaw_rate'][t, 0]):6.2f}" for d in runs]
            print(f"{t / 10:5.1f} s | {1e3 * runs[0]['target_forward_speed'][t, 0]:6.1f} "
                  f"{np.degrees(runs[0]['target_yaw_rate'][t, 0]):6.2f} | {cells[0]} | {cells[1]}")
        return
    t0 = time.perf_counter()
    print(f"stalls of at least {args.span:g} s under {args.below:g} of a command of at least "
          f"{1e3 * args.min_command:g} mm/s, {args.episodes} episodes (seeds {args.seed}.."
          f"{args.seed + args.episodes - 1})\n")
    print("| policy | stalls | episodes with one | share of the steps after 3 s in a stall |")
    print("|---|---|---|---|")
    params = RobotParams.default()
    policies = {name: load_learned_policy("command", path)[:2] for name, path in zips.items()}
    policies[CommandController.__name__] = (
        CommandController(params, 0.1, observation_names("command", {})), {})
    for name, (policy, kwargs) in policies.items():
        dt = float(kwargs.get("dt", 0.1))
        ro = run_episodes(policy, "command", kwargs, args.episodes, args.seed,
                          round(EPISODE_S / dt))
        n, eps, share = stalls(ro.data, dt, args.min_command, args.below, args.span)
        print(f"| {name} | {n} | {eps} of {args.episodes} | {100 * share:.2f} % |", flush=True)
    print(f"\n[{time.perf_counter() - t0:.0f} s]")


if __name__ == "__main__":
    main()
