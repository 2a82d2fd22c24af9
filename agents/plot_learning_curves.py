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
from collections.abc import Sequence
from pathlib import Path

from agents.run_folder import Evaluation, RunFolder, first_crossing
from agents.tasks import task_for_env_id
from earthworm_gym import pretrained

__all__ = ["main", "read_run"]


def read_run(run: Path) -> tuple[str, str, list[Evaluation]]:
    """(task, training metric name, evaluations of ``evaluations.csv``) of a run folder
    (:mod:`agents.run_folder`; its ``config.yaml`` names the task). ``ValueError`` naming
    the file when the log is missing or empty."""
    folder = RunFolder(Path(run))
    if not folder.evaluations.is_file():
        raise ValueError(f"{str(folder.evaluations)!r} does not exist")
    spec = task_for_env_id(folder.load_config().env.id)
    evaluations = folder.log(spec.training_metric[0]).read(strict=False)
    if not evaluations:
        raise ValueError(f"{str(folder.evaluations)!r}: no evaluations logged")
    return spec.name, spec.training_metric[0], evaluations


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
        ax.plot([e.wall_s / 60 for e in rows], [e.metric for e in rows], marker=".", lw=1)
        ax.set_xlabel("wall clock (min)")
        ax.set_ylabel(metric)
        ax.set_title(f"{task}: {rows[-1].timesteps} steps")
        ax.grid(alpha=0.3)
        if task in thresholds:
            level = thresholds[task]
            ax.axhline(level, color="k", ls="--", lw=0.8, label=f"threshold {level:g}")
            ax.legend(loc="lower right")
            hit = first_crossing(rows, level)
            if hit is None:
                print(f"{task}: threshold {level:g} not reached")
            else:
                print(f"{task}: {metric} >= {level:g} first at {hit.timesteps} steps, "
                      f"{hit.wall_s / 60:.1f} min wall clock")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"saved {args.out}")


if __name__ == "__main__":
    main()
