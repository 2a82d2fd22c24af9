"""Choose a run's model among its checkpoints that do not live on integration error.

    python -m agents.robust_selection RUN [--out DIR]

A policy can score well at the physics step it was trained with and differently at a finer
one (docs/results.md, "Sensitivity to the physics step"): the best model by the training
evaluations may be one whose episodes hinge on the integration error. This re-evaluates
every checkpoint of a run (``checkpoints/ppo_<N>_steps.zip`` with its statistics) and its
``best_model.zip`` on the run's own training-evaluation episodes (reset seeds
``train.seed + EVAL_SEED_OFFSET ..``, ``train.eval_episodes`` of them, ``env.max_episode_steps``
long: never the evaluation seeds of ``agents.evaluate``) at the physics step and at a quarter of it (the check of
``agents.evaluate --check-physics-dt``, :func:`agents.evaluate.metrics.physics_dt_check`),
and keeps, among the candidates that pass it (the mean and every episode change by less
than :data:`~agents.evaluate.metrics.PHYSICS_DT_TOLERANCE`, 2 %), the best by the task's
headline (success rate first where the task has one). Writes, in the run folder (or ``--out``):

* ``robust_selection.csv``: one row per candidate (steps, success rate, headline at factors
  1 and 4, the mean's change, the worst episode's change, diverging episodes, ok);
* ``robust_model.zip`` and ``robust_vecnormalize.pkl``: the chosen candidate, which
  ``agents.evaluate --policy RUN/robust_model.zip`` evaluates with the run's config.

No candidate passing raises ``ValueError`` (after writing the table): the run has no model
that keeps its score at a quarter of the physics step on those episodes.
"""

from __future__ import annotations

import argparse
import csv
import math
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from agents import train
from agents.evaluate.metrics import PHYSICS_DT_TOLERANCE
from agents.run_folder import RunFolder, model_steps
from agents.tasks import task_for_env_id

__all__ = ["ROBUST_MODEL", "ROBUST_VECNORMALIZE", "SELECTION_CSV", "main", "select_robust"]

ROBUST_MODEL = "robust_model.zip"
ROBUST_VECNORMALIZE = "robust_vecnormalize.pkl"
SELECTION_CSV = "robust_selection.csv"
COLUMNS = ["candidate", "steps", "success_rate", "headline_factor_1", "headline_factor_4",
           "mean_change", "worst_episode_change", "diverging_episodes", "ok"]


def _candidates(run: RunFolder) -> list[tuple[str, int | None, Path, Path]]:
    """(name, steps, model, statistics) of every checkpoint and the best model."""
    out = [(c.model.name, c.steps, c.model, c.vecnormalize) for c in run.checkpoints()
           if c.vecnormalize.is_file()]
    if run.best_model.is_file() and run.best_vecnormalize.is_file():
        out.append((run.best_model.name, model_steps(run.best_model), run.best_model,
                    run.best_vecnormalize))
    return out


def _check(task: str, model: Path, episodes: int, seed: int,
           max_episode_steps: int | None) -> dict[str, Any]:
    """One candidate on the episodes at factors 1 and 4: its row of the table."""
    from agents.evaluate import evaluate_task

    res = evaluate_task(task, model, episodes=episodes, seed=seed, search=False,
                        check_physics_dt=True, plots=False, max_episode_steps=max_episode_steps,
                        baselines=False, log=lambda *a: None)
    key = res["headline"]["key"]
    row = next(r for r in res["rows"] if r["policy"] == "learned" and r["model"] == "dynamic")
    chk = next(c for c in res["physics_dt_check"] if c["policy"] == "learned")
    def num(x: Any) -> float:  # None: undefined (no episode reached the goal)
        return math.nan if x is None else float(x)

    return {"success_rate": num(row["mean"].get("success_rate")),
            "headline_factor_1": num(chk["factor_1"]), "headline_factor_4": num(chk["factor_4"]),
            "mean_change": num(chk["relative_change"]),
            "worst_episode_change": num(chk["worst_relative_change"]),
            "diverging_episodes": chk["diverging_episodes"], "ok": bool(chk["ok"]),
            "headline_key": key,
            "higher_is_better": res["headline"]["higher_is_better"]}


def select_robust(run_dir: str | Path, out_dir: str | Path | None = None,
                  log: Callable[[str], Any] = print) -> dict[str, Any]:
    """Evaluate every candidate of the run in ``run_dir`` and keep the best that passes.

    Returns ``{"rows": [...], "chosen": row}``; raises ``ValueError`` for a folder without
    a config or candidates, or when none passes."""
    run = RunFolder(Path(run_dir))
    if not run.config.is_file():
        raise ValueError(f"run_dir {str(run_dir)!r}: no config.yaml (not a run folder)")
    cfg = train.load_config(run.config)
    task = task_for_env_id(cfg.env.id).name
    seed, episodes = train.evaluation_seed(cfg), cfg.train.eval_episodes
    candidates = _candidates(run)
    if not candidates:
        raise ValueError(f"run_dir {str(run_dir)!r}: no checkpoints or best model to choose from")
    rows = []
    for name, steps, model, _ in candidates:
        row = {"candidate": name, "steps": steps,
               **_check(task, model, episodes, seed, cfg.env.max_episode_steps)}
        rows.append(row)
        log(f"{name}: success {row['success_rate']:.2f}, {row['headline_factor_1']:.4g} -> "
            f"{row['headline_factor_4']:.4g} ({100 * row['mean_change']:+.2f} %), worst episode "
            f"{100 * row['worst_episode_change']:.2f} %, diverging {row['diverging_episodes']}"
            f"{' ok' if row['ok'] else ''}")
    out = Path(out_dir) if out_dir is not None else run.path
    out.mkdir(parents=True, exist_ok=True)
    with (out / SELECTION_CSV).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([r[c] if not isinstance(r[c], float) else f"{r[c]:.6g}" for c in COLUMNS])
    passing = [r for r in rows if r["ok"]]
    if not passing:
        raise ValueError(f"run {str(run_dir)!r}: no candidate keeps its headline within "
                         f"{100 * PHYSICS_DT_TOLERANCE:g} % at a quarter of the physics step "
                         f"on every training-evaluation episode (table: {out / SELECTION_CSV})")
    sign = 1.0 if rows[0]["higher_is_better"] else -1.0

    def score(r: dict[str, Any]) -> tuple[float, float]:
        s, h = r["success_rate"], r["headline_factor_1"]
        return (0.0 if math.isnan(s) else s, -math.inf if math.isnan(h) else sign * h)

    chosen = max(passing, key=score)
    _, _, model, stats = next(c for c in candidates if c[0] == chosen["candidate"])
    shutil.copyfile(model, out / ROBUST_MODEL)
    shutil.copyfile(stats, out / ROBUST_VECNORMALIZE)
    log(f"chosen: {chosen['candidate']} -> {out / ROBUST_MODEL}")
    return {"rows": rows, "chosen": chosen}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a run folder of agents.train")
    ap.add_argument("--out", type=Path, help="where the table and the model go (default: the run)")
    args = ap.parse_args(argv)
    select_robust(args.run, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
