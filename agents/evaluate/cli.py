"""The command line: ``python -m agents.evaluate`` and the ``earthworm-evaluate`` script."""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from agents.evaluate.evaluation import MODELS, evaluate_task
from agents.evaluate.frontier import frontier_report
from agents.evaluate.metrics import PHYSICS_DT_CHECK_FACTOR, PHYSICS_DT_TOLERANCE
from agents.evaluate.runs import labelled_policy_zips
from agents.evaluate.seeds import evaluate_runs
from agents.tasks import TASKS

__all__ = ["build_parser", "main", "run"]


def _int_at_least(low: int) -> Callable[[str], int]:
    """argparse type: an integer >= ``low``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"{text!r}: must be >= {low}")
        return v
    return parse


_positive_int = _int_at_least(1)
_nonneg_int = _int_at_least(0)


def _positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (options: the package docstring of :mod:`agents.evaluate`)."""
    ap = argparse.ArgumentParser(
        prog="python -m agents.evaluate",
        description="Evaluate a learned policy against the hand-designed gaits.")
    ap.add_argument("--task", required=True, choices=tuple(TASKS))
    ap.add_argument("--policy", type=Path, default=None,
                    help="SB3 PPO zip (default: the shipped pretrained policy of the task, "
                         "earthworm_gym/pretrained/<task>/model.zip)")
    ap.add_argument("--episodes", type=_positive_int, default=8,
                    help="episodes (parallel robots), seeds seed..seed+K-1 (default 8)")
    ap.add_argument("--model", choices=(*MODELS, "both"), default="dynamic")
    ap.add_argument("--out", type=Path, default=Path("eval_out"),
                    help="output folder, also holding the gait-search cache "
                         "(default eval_out in the current directory)")
    ap.add_argument("--video", action="store_true", help="render one episode to MP4/GIF")
    ap.add_argument("--seed", type=_nonneg_int, default=0)
    ap.add_argument("--physics-dt-factor", type=_positive_float, default=1.0,
                    help="evaluate with physics_dt / F")
    ap.add_argument("--check-physics-dt", action="store_true",
                    help="also run the same episodes at physics_dt factors 1 and "
                         f"{PHYSICS_DT_CHECK_FACTOR:g} and "
                         "compare the headline metric, its mean and every episode (< "
                         f"{100 * PHYSICS_DT_TOLERANCE:g} %%); with --runs: every run's "
                         "best model")
    ap.add_argument("--no-search", action="store_true", help="preset baselines only")
    ap.add_argument("--max-episode-steps", type=_positive_int, default=None,
                    help="episode length (default: the registered limit of the task)")
    ap.add_argument("--processes", type=_positive_int, default=min(2, os.cpu_count() or 1),
                    help="worker processes of the gait search")
    ap.add_argument("--refresh-search", action="store_true",
                    help="re-run the gait search even if cached")
    ap.add_argument("--runs", type=Path, nargs="+", default=None, metavar="DIR",
                    help="evaluate every run's best_model.zip (run folders of agents.train; "
                         "sweep folders of agents.sweep and shipped task folders such as "
                         "earthworm_gym/pretrained/turn: their runs) and aggregate over "
                         "the seeds: runs_<task>.md/.json, learning_curves_<task>.png, "
                         "intervals_<task>.png (not with --policy, --video)")
    ap.add_argument("--no-frontier", action="store_true",
                    help="command following: skip the energy frontier (frontier_<task>.md/"
                         ".json/.png: every policy held at each speed of the hand-designed "
                         "frontier)")
    ap.add_argument("--bootstrap-reps", type=_positive_int, default=2000,
                    help="with --runs: bootstrap resamples of the intervals (default 2000)")
    return ap


def run(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Parse ``argv`` (default ``sys.argv[1:]``) and run :func:`evaluate_task` (with
    ``--runs``: :func:`~agents.evaluate.seeds.evaluate_runs`); returns its result. Bad
    arguments print ``error: ...`` and raise ``SystemExit(2)``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    argv_list = sys.argv[1:] if argv is None else list(argv)
    command = " ".join(shlex.quote(a) for a in ["python", "-m", "agents.evaluate", *argv_list])
    if args.runs is not None:
        clash = [o for o, on in (("--policy", args.policy is not None), ("--video", args.video))
                 if on]
        if clash:
            parser.error(f"--runs evaluates each run's best_model.zip: not with {', '.join(clash)}")
        try:
            result = evaluate_runs(
                args.task, args.runs, args.episodes, args.model, seed=args.seed,
                out_dir=args.out, search=not args.no_search,
                physics_dt_factor=args.physics_dt_factor, check_physics_dt=args.check_physics_dt,
                max_episode_steps=args.max_episode_steps, processes=args.processes,
                refresh_search=args.refresh_search, reps=args.bootstrap_reps, command=command)
            zips = labelled_policy_zips(args.runs)
            _frontier(args, zips, result, command)
            return result
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            raise SystemExit(2) from None
    try:
        result = evaluate_task(
            args.task, args.policy, args.episodes, args.model, seed=args.seed,
            out_dir=args.out, search=not args.no_search,
            physics_dt_factor=args.physics_dt_factor, check_physics_dt=args.check_physics_dt,
            video=args.video, max_episode_steps=args.max_episode_steps,
            processes=args.processes, refresh_search=args.refresh_search, command=command)
        learned = result.get("learned")
        _frontier(args, {} if not learned else {Path(learned["path"]).stem: Path(learned["path"])},
                  result, command)
        return result
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def _frontier(args: argparse.Namespace, zips: dict[str, Path], result: dict[str, Any],
              command: str) -> None:
    """A task whose goal is a command (Command-v0) also gets its energy frontier
    (:func:`agents.evaluate.frontier.frontier_report`) in ``result["frontier"]``, unless
    ``--no-frontier``."""
    if TASKS[args.task].goal != "command" or args.no_frontier:
        return
    result["frontier"] = frontier_report(args.task, zips, args.out, seed=args.seed,
                                         command=command)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point: :func:`run`, then exit status 0 (the report is in the
    ``--out`` folder and on stdout)."""
    run(argv)
    return 0
