"""Learning curves of training runs from their ``evaluations.csv``.

    python -m agents.plot_learning_curves [RUN_DIR ...] [--out learning_curves.png]
                                          [--threshold TASK=VALUE ...]

Default runs: the shipped pretrained policies (``earthworm_gym.pretrained``, one folder per
task). Each panel shows the task's training metric (:attr:`agents.tasks.TaskSpec.training_metric`)
of the periodic deterministic evaluation against wall-clock minutes; ``--threshold
straight=138.3`` marks a level and prints the first evaluation that reached it (time to
threshold). Default ``--out``: ``learning_curves.png`` in the current directory.
"""

from __future__ import annotations

import argparse
import csv
from collections.abc import Sequence
from pathlib import Path

import yaml

from agents.tasks import task_for_env_id
from earthworm_gym import pretrained

__all__ = ["main", "read_run"]


def read_run(run: Path) -> tuple[str, str, list[dict[str, str]]]:
    """(task, metric name, rows of ``evaluations.csv``) of a run folder (with its
    ``config.yaml``)."""
    csv_path = run / "evaluations.csv"
    if not csv_path.is_file():
        raise ValueError(f"{str(csv_path)!r} does not exist")
    with csv_path.open() as fh:
        rows = list(csv.DictReader(fh))
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    spec = task_for_env_id(cfg["env"]["id"])
    return spec.name, spec.training_metric[0], rows


def main(argv: Sequence[str] | None = None) -> None:
    """Command line entry point (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="*", type=Path)
    ap.add_argument("--out", type=Path, default=Path("learning_curves.png"))
    ap.add_argument("--threshold", action="append", default=[], help="TASK=VALUE")
    args = ap.parse_args(argv)
    runs = args.runs or [pretrained.policy_dir(task) for task in pretrained.TASKS]
    thresholds = {}
    for t in args.threshold:
        task, _, value = t.partition("=")
        thresholds[task] = float(value)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(runs), figsize=(4.6 * len(runs), 3.6), squeeze=False)
    for ax, run in zip(axes[0], runs, strict=True):
        task, metric, rows = read_run(run)
        wall = [float(r["wall_s"]) / 60 for r in rows]
        val = [float(r[metric]) for r in rows]
        ax.plot(wall, val, marker=".", lw=1)
        ax.set_xlabel("wall clock (min)")
        ax.set_ylabel(metric)
        ax.set_title(f"{task}: {rows[-1]['timesteps']} steps")
        ax.grid(alpha=0.3)
        if task in thresholds:
            level = thresholds[task]
            ax.axhline(level, color="k", ls="--", lw=0.8, label=f"threshold {level:g}")
            ax.legend(loc="lower right")
            hit = next((r for r in rows if float(r[metric]) >= level), None)
            if hit is None:
                print(f"{task}: threshold {level:g} not reached")
            else:
                print(f"{task}: {metric} >= {level:g} first at {hit['timesteps']} steps, "
                      f"{float(hit['wall_s']) / 60:.1f} min wall clock")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"saved {args.out}")


if __name__ == "__main__":
    main()
