"""Choose a run's model among its checkpoints, on validation episodes.

    python -m agents.select_model RUN [--episodes N] [--physics-dt-check]
                                      [--physics-dt-rule {episodes,mean}]
                                      [--by-errors KEY [KEY ...]] [--out DIR]

``best_model.zip`` is the best of the training evaluations, a handful of episodes each
(``train.eval_episodes``): the winner of many noisy draws. This re-evaluates every checkpoint
of a run (``checkpoints/ppo_<N>_steps.zip`` with its statistics) and its ``best_model.zip``
on the run's validation episodes: reset seeds ``train.seed + EVAL_SEED_OFFSET ..`` (those of
the training evaluations, never the evaluation seeds of ``agents.evaluate``), ``--episodes``
of them (default ``train.eval_episodes``), ``env.max_episode_steps`` long, and keeps the best
candidate:

* by default, by success rate first (where the task has one), then the task's headline;
* with ``--by-errors K1 K2 ..``, the smallest sum of those metrics (errors: lower is
  better), each divided by the strongest hand-designed baseline's on the same episodes, so
  that errors of different units weigh alike (Command-v0: the speed and the yaw-rate
  tracking errors, in units of the ``CommandController``'s);
* with ``--physics-dt-check``, only among the candidates that keep their headline at a
  quarter of the physics step (the check of ``agents.evaluate --check-physics-dt``,
  :func:`agents.evaluate.metrics.physics_dt_check`: the mean and every episode within
  :data:`~agents.evaluate.metrics.PHYSICS_DT_TOLERANCE`, 2 %): a model that does not live
  on integration error. ``--physics-dt-rule mean`` asks it of the mean only, for tasks whose
  closed loop separates nearly equal trajectories whatever the change (docs/results.md, "A
  diverging episode is the closed loop's sensitivity": on Command-v0 no policy, learned or
  hand-designed, keeps every episode).

Writes, in the run folder (or ``--out``):

* ``selection.csv``: one row per candidate (steps, success rate, headline, the
  ``--by-errors`` metrics and their score, and with the check the headline at factor 4, the
  mean's change, the worst episode's change, the diverging episodes, the rule and whether
  the candidate passes it);
* ``selected_model.zip`` and ``selected_vecnormalize.pkl``: the chosen candidate, which
  ``agents.evaluate --policy RUN/selected_model.zip`` evaluates with the run's config.

No candidate passing the check raises ``ValueError`` (after writing the table).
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
from agents.tasks import task_for_env_id, task_spec
from earthworm_gym import checks

__all__ = ["PHYSICS_DT_RULES", "SELECTED_MODEL", "SELECTED_VECNORMALIZE", "SELECTION_CSV", "main", "select_model"]

SELECTED_MODEL = "selected_model.zip"
SELECTED_VECNORMALIZE = "selected_vecnormalize.pkl"
SELECTION_CSV = "selection.csv"
CHECK_COLUMNS = ["headline_factor_4", "mean_change", "worst_episode_change",
                 "diverging_episodes", "rule", "ok"]
#: What ``--physics-dt-check`` asks to stay within 2 % at a quarter step: the mean and every
#: episode, or the mean only.
PHYSICS_DT_RULES = ("episodes", "mean")


def _candidates(run: RunFolder) -> list[tuple[str, int | None, Path, Path]]:
    """(name, steps, model, statistics) of every checkpoint and the best model."""
    out = [(c.model.name, c.steps, c.model, c.vecnormalize) for c in run.checkpoints()
           if c.vecnormalize.is_file()]
    if run.best_model.is_file() and run.best_vecnormalize.is_file():
        out.append((run.best_model.name, model_steps(run.best_model), run.best_model,
                    run.best_vecnormalize))
    return out


def _num(x: Any) -> float:
    """A reported number, NaN for an undefined one (None: no episode defines it)."""
    return math.nan if x is None else float(x)


def _evaluate(task: str, model: Path, episodes: int, seed: int, max_episode_steps: int | None,
              check_physics_dt: bool, baselines: bool) -> dict[str, Any]:
    """``agents.evaluate`` of one candidate on the validation episodes (its rows, the check)."""
    from agents.evaluate import evaluate_task

    return evaluate_task(task, model, episodes=episodes, seed=seed, search=False,
                         check_physics_dt=check_physics_dt, plots=False,
                         max_episode_steps=max_episode_steps, baselines=baselines,
                         log=lambda *a: None)


def _check(task: str, model: Path, episodes: int, seed: int, max_episode_steps: int | None,
           check_physics_dt: bool, errors: Sequence[str], rule: str = "episodes"
           ) -> dict[str, Any]:
    """One candidate's row of the table: success rate, headline, the ``errors`` metrics and,
    with ``check_physics_dt``, the quarter-step check (``ok`` by ``rule``,
    :data:`PHYSICS_DT_RULES`)."""
    res = _evaluate(task, model, episodes, seed, max_episode_steps, check_physics_dt, False)
    key = res["headline"]["key"]
    mean = next(r for r in res["rows"]
                if r["policy"] == "learned" and r["model"] == "dynamic")["mean"]
    row = {"success_rate": _num(mean.get("success_rate")), "headline": _num(mean[key]),
           **{k: _num(mean[k]) for k in errors}}
    if check_physics_dt:
        chk = next(c for c in res["physics_dt_check"] if c["policy"] == "learned")
        row.update(headline_factor_4=_num(chk["factor_4"]),
                   mean_change=_num(chk["relative_change"]),
                   worst_episode_change=_num(chk["worst_relative_change"]),
                   diverging_episodes=chk["diverging_episodes"], rule=rule,
                   ok=bool(chk["ok"] if rule == "episodes" else chk["ok_mean"]))
    else:
        row["ok"] = True
    return row


def _baseline_errors(task: str, model: Path, episodes: int, seed: int,
                     max_episode_steps: int | None, errors: Sequence[str]) -> dict[str, float]:
    """The strongest hand-designed baseline's mean of each ``errors`` metric on the
    validation episodes (the baseline ``agents.evaluate`` compares with: the best mean
    headline among those defining it)."""
    res = _evaluate(task, model, episodes, seed, max_episode_steps, False, True)
    key, higher = res["headline"]["key"], res["headline"]["higher_is_better"]
    rows = [r for r in res["rows"] if r["policy"] != "learned" and r["model"] == "dynamic"
            and r["n_valid"][key] > 0]
    if not rows:
        raise ValueError(f"task {task!r}: no hand-designed baseline defines {key!r} on the "
                         f"validation episodes; --by-errors needs one")
    best = max(rows, key=lambda r: r["mean"][key] if higher else -r["mean"][key])
    out = {k: _num(best["mean"][k]) for k in errors}
    bad = [k for k, v in out.items() if not (math.isfinite(v) and v > 0)]
    if bad:
        raise ValueError(f"--by-errors {bad}: the baseline {best['policy']!r} has no positive "
                         f"finite value of them to divide by ({out})")
    return out


def select_model(run_dir: str | Path, out_dir: str | Path | None = None,
                 episodes: int | None = None, physics_dt_check: bool = False,
                 by_errors: Sequence[str] = (), physics_dt_rule: str = "episodes",
                 log: Callable[[str], Any] = print) -> dict[str, Any]:
    """Evaluate every candidate of the run in ``run_dir`` on its validation episodes and
    keep the best (module docstring).

    Parameters
    ----------
    run_dir : a run folder of ``agents.train`` (``config.yaml``, checkpoints, best model).
    out_dir : where the table and the chosen model go (default: the run folder).
    episodes : validation episodes K >= 1 (default: the config's ``train.eval_episodes``).
    physics_dt_check : choose only among candidates passing the quarter-step check.
    physics_dt_rule : what the check asks of a candidate (:data:`PHYSICS_DT_RULES`):
        ``"episodes"``, the mean and every episode within 2 %; ``"mean"``, the mean only.
    by_errors : metric keys of the task (errors, lower is better) whose sum, each divided by
        the strongest baseline's, is minimised; empty: success rate, then the headline.

    Returns ``{"rows": [...], "chosen": row, "baseline_errors": {...} or None}``; raises
    ``ValueError`` for a folder without a config or candidates, an unknown metric, a bad
    ``episodes`` or ``physics_dt_rule``, or, with the check, when none passes.
    """
    checks.one_of("physics_dt_rule", physics_dt_rule, PHYSICS_DT_RULES)
    run = RunFolder(Path(run_dir))
    if not run.config.is_file():
        raise ValueError(f"run_dir {str(run_dir)!r}: no config.yaml (not a run folder)")
    cfg = train.load_config(run.config)
    task = task_for_env_id(cfg.env.id).name
    spec = task_spec(task)
    unknown = [k for k in by_errors if k not in spec.metric_keys]
    if unknown:
        raise ValueError(f"by_errors {unknown}: not metrics of task {task!r}; its metrics: "
                         f"{list(spec.metric_keys)}")
    episodes = checks.integer("episodes", cfg.train.eval_episodes if episodes is None
                              else episodes, low=1)
    seed = train.evaluation_seed(cfg)
    candidates = _candidates(run)
    if not candidates:
        raise ValueError(f"run_dir {str(run_dir)!r}: no checkpoints or best model to choose from")
    base = (_baseline_errors(task, candidates[0][2], episodes, seed, cfg.env.max_episode_steps,
                             by_errors) if by_errors else None)
    rows = []
    for name, steps, model, _ in candidates:
        row = {"candidate": name, "steps": steps,
               **_check(task, model, episodes, seed, cfg.env.max_episode_steps,
                        physics_dt_check, by_errors, physics_dt_rule)}
        if base is not None:
            row["score"] = sum(row[k] / base[k] for k in by_errors)
        rows.append(row)
        log(f"{name}: success {row['success_rate']:.2f}, headline {row['headline']:.4g}"
            + (f", score {row['score']:.4f}" if base is not None else "")
            + (f", {100 * row['mean_change']:+.2f} % at a quarter step, worst episode "
               f"{100 * row['worst_episode_change']:.2f} %, diverging "
               f"{row['diverging_episodes']}{' ok' if row['ok'] else ''}"
               if physics_dt_check else ""))
    columns = (["candidate", "steps", "success_rate", "headline", *by_errors]
               + (["score"] if base is not None else [])
               + (CHECK_COLUMNS if physics_dt_check else []))
    out = Path(out_dir) if out_dir is not None else run.path
    out.mkdir(parents=True, exist_ok=True)
    with (out / SELECTION_CSV).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([r[c] if not isinstance(r[c], float) else f"{r[c]:.6g}" for c in columns])
    passing = [r for r in rows if r["ok"]]
    if not passing:
        where = ("on every validation episode" if physics_dt_rule == "episodes"
                 else "in its mean over the validation episodes")
        raise ValueError(f"run {str(run_dir)!r}: no candidate keeps its headline within "
                         f"{100 * PHYSICS_DT_TOLERANCE:g} % at a quarter of the physics step "
                         f"{where} (table: {out / SELECTION_CSV})")
    sign = 1.0 if spec.headline[2] else -1.0

    def score(r: dict[str, Any]) -> tuple[float, ...]:
        if base is not None:
            return (-r["score"] if math.isfinite(r["score"]) else -math.inf,)
        s, h = r["success_rate"], r["headline"]
        return (0.0 if math.isnan(s) else s, -math.inf if math.isnan(h) else sign * h)

    chosen = max(passing, key=score)
    _, _, model, stats = next(c for c in candidates if c[0] == chosen["candidate"])
    shutil.copyfile(model, out / SELECTED_MODEL)
    shutil.copyfile(stats, out / SELECTED_VECNORMALIZE)
    log(f"chosen: {chosen['candidate']} -> {out / SELECTED_MODEL}")
    return {"rows": rows, "chosen": chosen, "baseline_errors": base}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a run folder of agents.train")
    ap.add_argument("--episodes", type=int, default=None,
                    help="validation episodes (default: the config's train.eval_episodes)")
    ap.add_argument("--physics-dt-check", action="store_true",
                    help="choose only among candidates that keep their headline within 2 %% "
                         "at a quarter of the physics step (--physics-dt-rule)")
    ap.add_argument("--physics-dt-rule", choices=PHYSICS_DT_RULES, default=None,
                    help="what --physics-dt-check asks: the mean and every episode within "
                         "2 %% (episodes, the default) or the mean only (mean)")
    ap.add_argument("--by-errors", nargs="+", default=[], metavar="KEY",
                    help="minimise the sum of these error metrics, each divided by the "
                         "strongest baseline's (default: success rate, then the headline)")
    ap.add_argument("--out", type=Path, help="where the table and the model go (default: the run)")
    args = ap.parse_args(argv)
    if args.physics_dt_rule is not None and not args.physics_dt_check:
        ap.error("--physics-dt-rule: only with --physics-dt-check")
    try:
        select_model(args.run, args.out, episodes=args.episodes,
                     physics_dt_check=args.physics_dt_check, by_errors=args.by_errors,
                     physics_dt_rule=args.physics_dt_rule or "episodes")
    except ValueError as exc:
        ap.error(str(exc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
