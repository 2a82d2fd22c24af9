"""Is an episode's change at a quarter of the physics step integration error, or chaos?

    python benchmarks/episode_sensitivity.py --task waypoint [--runs DIR ...] [--episodes 20] [--seed 20000]

``agents.evaluate --check-physics-dt`` compares each episode's headline metric at the
nominal physics step and at a quarter of it, and calls an episode *diverging* when it
changes by 2 % or more. That test means "the policy lives on the integration error" only
if an episode's metric is a smooth function of the physics: if a change far below any
modelling error moves episodes as much, the per-episode change measures the sensitivity of
the closed loop (how fast nearby trajectories separate), not the step.

This script runs every policy on the same episodes (reset seeds ``seed .. seed + K - 1``)
under four versions of the same robot and prints, per policy, each version's change
against the nominal one (diverging episodes of K, median and largest change):

* ``quarter step``: ``physics_dt / 4`` (the check's);
* ``step x 40/41``: 41 physics steps per control period instead of 40 (a step 2.4 %
  shorter);
* ``friction x (1 + 1e-9)``: the three friction coefficients one part in a billion larger,
  the step unchanged (a change below any measurement of a friction coefficient);
* ``nominal again``: the nominal robot run a second time (must change nothing: the
  simulation is deterministic).

A second table gives each version's change of the mean over the episodes with its paired
bootstrap interval: where the friction nudge moves the mean as much as the quarter step,
the mean's change at a quarter step is not evidence of integration error either.

Policies: each shipped seed of ``--task`` (``earthworm_gym/pretrained/<task>/seeds``), or
the best models of ``--runs`` (run folders, sweep folders, shipped task folders), and the
task's hand-designed baselines of ``agents.evaluate --no-search`` (the CMA-ES gaits under
their controller), all as ``agents.evaluate`` runs them (dynamic model, the policy's
config, the nominal robot).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from agents.evaluate.evaluation import evaluate_task
from agents.evaluate.metrics import PHYSICS_DT_TOLERANCE, physics_dt_check
from agents.evaluate.runs import labelled_policy_zips
from agents.tasks import task_spec
from earthworm_gym import pretrained
from earthworm_gym.params import RobotParams

#: friction coefficients perturbed, and by how much (relative)
FRICTION = ("xi_tp", "xi_tn", "xi_n")
EPS = 1e-9


def versions(params) -> dict[str, tuple[float, object]]:
    """Name -> (physics_dt factor for evaluate_task, the robot)."""
    nudged = params.replace(**{k: getattr(params, k) * (1.0 + EPS) for k in FRICTION})
    return {
        "nominal again": (1.0, params),
        "quarter step": (4.0, params),
        "step x 40/41": (41.0 / 40.0, params),
        f"friction x (1 + {EPS:g})": (1.0, nudged),
    }


def headline(result: dict, key: str) -> dict[str, np.ndarray]:
    """Policy name -> its headline metric per episode (NaN where undefined)."""
    return {r["policy"]: np.array([math.nan if x is None else x for x in r["per_episode"][key]])
            for r in result["rows"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", required=True)
    ap.add_argument("--runs", nargs="+", type=Path, help="run folders (default: the shipped seeds)")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=20000)
    args = ap.parse_args()
    spec = task_spec(args.task)
    key, label, _ = spec.headline
    sources = args.runs or [pretrained.policy_dir(spec.name)]  # default: the shipped seeds
    zips = labelled_policy_zips(sources)
    if not zips:
        raise SystemExit(f"no policies for {args.task!r}: pass --runs")
    quiet = lambda *a, **k: None  # noqa: E731
    seeds = [args.seed + i for i in range(args.episodes)]
    t0 = time.perf_counter()

    def run(path: Path, factor: float, params: RobotParams | None, baselines: bool
            ) -> tuple[dict, dict[str, np.ndarray]]:
        """evaluate_task's result and its headline per policy (``params`` None: the
        policy's config's robot)."""
        result = evaluate_task(spec.name, path, args.episodes, "dynamic", seed=args.seed,
                               search=False, physics_dt_factor=factor,
                               env_overrides=None if params is None else {"params": params},
                               plots=False, baselines=baselines, log=quiet)
        return result, headline(result, key)

    # per policy row and version: agents.evaluate's per-episode check against the nominal run
    checks: dict[str, dict[str, dict]] = {}
    for i, (name, path) in enumerate(zips.items()):
        result, nominal = run(path, 1.0, None, i == 0)  # the policy's own robot
        robot = RobotParams.from_dict(result["robot_params"])
        runs = {v: run(path, factor, params, i == 0)[1]
                for v, (factor, params) in versions(robot).items()}
        for policy, values in nominal.items():
            row = name if policy == "learned" else policy
            checks[row] = {v: physics_dt_check({(policy, "dynamic"): values},
                                               {(policy, "dynamic"): runs[v][policy]}, seeds)[0]
                           for v in runs}
    names = list(next(iter(checks.values())))
    print(f"{spec.name}: {label}, {args.episodes} episodes (seeds {args.seed}.."
          f"{args.seed + args.episodes - 1}), change of each episode against the nominal "
          f"robot; cells: diverging episodes (>= {PHYSICS_DT_TOLERANCE:.0%}) / median / "
          f"largest change (%)  [{time.perf_counter() - t0:.0f} s]\n")
    table(checks, names, episode_cell)
    print("\nThe mean's signed change against the nominal robot (%) [95 % paired-bootstrap "
          "interval over the episodes] and the check's verdict on it (within / beyond / "
          f"undecided at {PHYSICS_DT_TOLERANCE:.0%}):\n")
    table(checks, names, mean_cell)


def episode_cell(c: dict) -> str:
    """``diverging / median / largest change (%)`` of a check row's episodes."""
    change = np.array([e["relative_change"] for e in c["episodes"]])
    finite = change[np.isfinite(change)]
    med = f"{100 * np.median(finite):.2f}" if finite.size else "-"
    worst = c["worst_relative_change"]  # NaN: no episode defines it
    top = "-" if math.isnan(worst) else "inf" if math.isinf(worst) else f"{100 * worst:.2f}"
    return f"{c['diverging_episodes']} / {med} / {top}"


def mean_cell(c: dict) -> str:
    """``signed change [interval] verdict`` (%) of a check row's mean."""
    lo, hi = c["signed_change_ci"]
    if not all(math.isfinite(x) for x in (c["signed_change"], lo, hi)):
        return f"- {c['mean_verdict']}"
    return (f"{100 * c['signed_change']:+.2f} [{100 * lo:+.2f}, {100 * hi:+.2f}] "
            f"{c['mean_verdict']}")


def table(checks: dict, names: list[str], cell) -> None:
    """Print one markdown row per policy, one ``cell(check)`` per version."""
    print("| policy | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for row, by_version in checks.items():
        print(f"| {row} | " + " | ".join(cell(by_version[v]) for v in names) + " |")


if __name__ == "__main__":
    main()
