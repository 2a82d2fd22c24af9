"""Results over training seeds: ``python -m agents.evaluate --task T --runs DIR [DIR ...]``.

Every run's best model (the runs: :mod:`agents.evaluate.runs`) is evaluated on the same
episodes as the hand-designed baselines, and the per-seed results are aggregated as
Agarwal et al. 2021 recommend (:mod:`agents.evaluate.aggregate`); the report:
:func:`~agents.evaluate.reports.format_runs_markdown`.

Evaluation. As :func:`~agents.evaluate.evaluate_task` with ``--policy
RUN/best_model.zip`` (a shipped seed: ``seeds/s<k>/model.zip``): each run's policy with
its statistics and the environment arguments of its config (without the domain
randomisation), K
episodes seeded ``seed .. seed + K - 1``; the baselines once, in the first run's
environment, on the same episodes. A run's value of a metric ("per seed") is its mean
over the K episodes (episodes where it is undefined left out; undefined when no episode
defines it).

Aggregates, per model, over the N runs (their training seeds): for every metric of the
task, :func:`~agents.evaluate.aggregate.aggregate` of the per-seed values (mean, median,
IQM, min, max; the 95 % percentile interval of the IQM from a stratified bootstrap over
the seeds, one stratum: the task); seeds without a value are left out and counted.

Probability of improvement, per evaluation episode (not per seed), paired by episode
seed: ``P = (1 / (N K)) sum_{i, j} ([s(x_ij) > s(y_j)] + 1/2 [s(x_ij) = s(y_j)])`` over
runs i and episodes j, with ``x_ij`` run i's headline metric on episode j, ``y_j`` the
baseline's on the same episode, ``s(v) = v`` (higher is better) or ``-v`` (lower is
better), and an undefined value (the episode failed: no goal reached) worse than any
defined one, two undefined a tie. This is rliable's probability of improvement with the K
episodes as its tasks (Mann-Whitney U / (N * 1) per episode, averaged) and equals the
mean over the runs of each run's share of episodes it wins (the per-seed column). Its
interval: a bootstrap over the runs, whole runs resampled (their K episodes together,
since they come from one policy); the baselines are deterministic. Reported against
every baseline; "the best baseline" is the one with the most episodes defining the
headline metric (Turn, Waypoint: successes), then the best mean of it.

Learning curves: each run's training metric (``evaluations.csv``) against wall-clock
minutes, linearly interpolated on 100 points between the latest first evaluation and the
earliest last one (the span every run covers), with the IQM across the runs that have a
log (a shipped task folder keeps one seed's) and its pointwise bootstrap band (whole
curves resampled).

The physics-step check (``--check-physics-dt``): every run's best model also runs the
same episodes at physics_dt factors 1 and 4 (:func:`~agents.evaluate.quarter_step_check`):
per run and model the relative change of its mean headline metric, of every episode, the
worst episode, the episodes whose change is not below 2 % (diverging) and whether the run
keeps both rules. The baselines are not part of it (``evaluate_task`` checks them).

Outputs in ``--out``: ``runs_<task>.md``, ``runs_<task>.json``,
``learning_curves_<task>.png``, ``intervals_<task>.png``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluate.aggregate import (
    aggregate,
    iqm,
    iqm_band,
    probability_of_improvement,
    probability_of_improvement_ci,
)
from agents.evaluate.baselines import Baseline
from agents.evaluate.evaluation import (
    EvaluationSetup,
    check_arguments,
    policies_by_model,
    quarter_step_check,
    run_all,
)
from agents.evaluate.plots import plot_intervals, plot_learning_curves
from agents.evaluate.reports import (
    Log,
    finish_report,
    format_runs_markdown,
    json_result,
    report_paths,
)
from agents.evaluate.rollouts import observation_names
from agents.evaluate.runs import Run, config_differences, load_runs
from agents.run_folder import crossing_threshold, first_crossing
from agents.tasks import TaskSpec

__all__ = ["CURVE_POINTS", "evaluate_runs"]

#: Points of the common wall-clock grid of the learning curves.
CURVE_POINTS = 100


# ----------------------------------------------------------------------------- aggregates
def _ordered(values: Sequence[float | None], higher_is_better: bool) -> np.ndarray:
    """Per-episode headline values as "higher is better" scores: negated when lower is
    better, undefined (NaN, None: the episode failed) -> -inf, worse than any value."""
    v = np.array([math.nan if x is None else x for x in values], dtype=np.float64)
    s = v if higher_is_better else -v
    return np.where(np.isfinite(s), s, -np.inf)


def _best_baseline(rows: Sequence[Mapping[str, Any]], key: str, higher: bool
                   ) -> str | None:
    """The baseline with the most episodes defining ``key``, then the best mean of it
    (None when none defines it)."""
    ranked = [(r["n_valid"][key], r["mean"][key] if higher else -r["mean"][key], r["policy"])
              for r in rows if r["n_valid"][key] > 0]
    return max(ranked)[2] if ranked else None


def _model_aggregates(spec: TaskSpec, model: str, seed_rows: Sequence[Mapping[str, Any]],
                      base_rows: Sequence[Mapping[str, Any]], reps: int, confidence: float,
                      rng: np.random.Generator) -> dict[str, Any]:
    """Aggregates over the runs of one model; sets each seed row's
    ``p_beats_best_baseline``."""
    key, _, higher = spec.headline
    metrics = {k: aggregate([r["mean"][k] for r in seed_rows], reps, confidence, rng)
               for k in spec.metric_keys}
    x = np.stack([_ordered(r["per_episode"][key], higher) for r in seed_rows])  # (N, K)
    best = _best_baseline(base_rows, key, higher)
    baselines = []
    for b in base_rows:
        y = _ordered(b["per_episode"][key], higher)[None, :]  # (1, K)
        v = np.asarray(b["per_episode"][key], dtype=np.float64)
        ok = v[np.isfinite(v)]
        p = probability_of_improvement(x, y)
        ci = probability_of_improvement_ci(x, y, reps, confidence, rng, resample="runs")
        per_seed = [probability_of_improvement(x[i:i + 1], y) for i in range(len(x))]
        baselines.append({"policy": b["policy"], "label": b["label"], "mean": b["mean"][key],
                          "iqm": iqm(ok) if ok.size else math.nan,
                          "n_valid": b["n_valid"][key], "episodes": b["episodes"],
                          "p_improvement": p, "p_improvement_ci": list(ci),
                          "p_improvement_per_seed": per_seed})
        if b["policy"] == best:
            for r, ps in zip(seed_rows, per_seed, strict=True):
                r["p_beats_best_baseline"] = ps
    return {"model": model, "metrics": metrics, "best_baseline": best, "baselines": baselines}


def _curves(spec: TaskSpec, runs: Sequence[Run], reps: int, confidence: float,
            rng: np.random.Generator) -> dict[str, Any]:
    """The learning curves of the runs, with the IQM and its band on the common grid
    (``grid_min`` etc. None when the runs' spans do not overlap)."""
    metric = spec.training_metric[0]
    threshold = crossing_threshold(spec)
    per_run = []
    for r in runs:
        first = first_crossing(r.evaluations, threshold)
        per_run.append({"run": r.label, "seed": r.seed, "timesteps": r.timesteps,
                        "wall_s": r.wall_s, "values": r.values,
                        "best": float(np.max(r.values)) if r.values.size else math.nan,
                        "steps_to_threshold": None if first is None else first.timesteps,
                        "wall_s_to_threshold": None if first is None else first.wall_s})
    out: dict[str, Any] = {"metric": metric, "threshold": threshold, "runs": per_run,
                           "grid_min": None, "iqm": None, "low": None, "high": None}
    runs = [r for r in runs if r.wall_s.size]  # a shipped seed may have no log
    if not runs:
        return out
    t_lo = max(float(r.wall_s[0]) for r in runs)
    t_hi = min(float(r.wall_s[-1]) for r in runs)
    if t_hi < t_lo:
        return out
    grid = np.linspace(t_lo, t_hi, CURVE_POINTS if t_hi > t_lo else 1)
    curves = np.stack([np.interp(grid, r.wall_s, r.values) for r in runs])
    mid, lo, hi = iqm_band(curves, reps, confidence, rng)
    out.update(grid_min=grid / 60.0, iqm=mid, low=lo, high=hi)
    return out


# ----------------------------------------------------------------------------- evaluation
def evaluate_runs(task: str, run_dirs: Sequence[str | Path], episodes: int = 8,
                  model: str = "dynamic", *, seed: int = 0, out_dir: str | Path | None = None,
                  search: bool = True, physics_dt_factor: float = 1.0,
                  check_physics_dt: bool = False,
                  max_episode_steps: int | None = None, processes: int = 1,
                  refresh_search: bool = False, plots: bool = True, reps: int = 2000,
                  confidence: float = 0.95, bootstrap_seed: int = 0,
                  command: str | None = None, log: Log = print) -> dict[str, Any]:
    """Evaluate every run's best model and the baselines of ``task``; aggregate over seeds.

    Parameters
    ----------
    task : a task of :data:`agents.tasks.TASKS`.
    run_dirs : run folders and sweep folders (:func:`~agents.evaluate.runs.find_runs`).
    episodes : K >= 1 evaluation episodes, seeds ``seed .. seed + K - 1``.
    model : ``'dynamic'``, ``'kinematic'`` or ``'both'`` (aggregates per model).
    out_dir : folder of the report files and the gait-search cache (None: none written).
    search, physics_dt_factor, max_episode_steps, processes, refresh_search : as
        :func:`~agents.evaluate.evaluate_task`.
    check_physics_dt : also run every run's best model at physics_dt factors 1 and 4 on
        the same episodes (:func:`~agents.evaluate.quarter_step_check`; not the
        baselines).
    plots : write the two PNGs (with ``out_dir``).
    reps, confidence, bootstrap_seed : the bootstrap intervals (resamples, coverage, seed
        of their generator).
    command : recorded command line. log : progress messages.

    Returns
    -------
    dict
        The JSON written to ``<out>/runs_<task>.json``: ``task``, ``models``,
        ``episodes``, ``seeds`` (evaluation episodes), ``max_episode_steps``, ``dt`` (s),
        ``physics_dt`` (s), ``physics_dt_factor``, ``env_kwargs`` (the baselines'),
        ``robot_params``, ``search``, ``metrics``, ``headline``, ``bootstrap``
        (``reps``, ``confidence``, ``seed``), ``runs`` (``run``, ``path``, ``seed``,
        ``config``, ``learned``: the loading info of
        :func:`~agents.evaluate.load_learned_policy`), ``config_differences`` (config
        keys other than ``train.seed`` whose values differ between the runs), ``baselines`` (rows as
        :func:`~agents.evaluate.evaluate_task`'s), ``per_seed`` (one row per run and model:
        ``run``, ``path``, ``seed``, ``model``, ``mean``, ``std``, ``n_valid``,
        ``per_episode``, ``steps``, ``period_s``, ``p_beats_best_baseline``),
        ``aggregates`` (per model: ``metrics`` key -> :func:`aggregate`,
        ``best_baseline``, ``baselines`` with ``mean``, ``iqm`` over episodes and
        ``p_improvement`` with its interval), ``learning_curves``,
        ``physics_dt_check`` (None without ``check_physics_dt``; else one row per run and
        model of :func:`~agents.evaluate.metrics.physics_dt_check`, its ``policy`` the
        run's label, with ``run``, ``path`` and ``seed`` added), ``files``,
        ``command``, ``runtime_s``. Non-finite numbers are ``None``.
    """
    t_start = time.perf_counter()
    spec, models, episodes, seed, factor, max_episode_steps = check_arguments(
        task, model, episodes, seed, physics_dt_factor, max_episode_steps)
    out = None if out_dir is None else Path(out_dir)

    # --- every run checked before anything runs
    loaded = load_runs(spec, run_dirs, models[0], log)
    runs = [lr.run for lr in loaded]
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)

    def setup_of(env_kwargs: Mapping[str, Any]) -> EvaluationSetup:
        """The evaluation setup of a run's environment arguments."""
        return EvaluationSetup.from_env_kwargs(spec, models, episodes, seed, max_episode_steps,
                                               env_kwargs)

    # --- the baselines, once, in the first run's environment
    base = setup_of(loaded[0].env_kwargs)
    names0 = observation_names(task, base.kwargs_for(models[0], 1.0))
    policies, search_info = policies_by_model(base, None, None, names0, search, out, processes,
                                              refresh_search, log)
    log(f"evaluating {len(runs)} runs of {task} and {len(policies[models[0]])} baselines: "
        f"{episodes} episodes x {max_episode_steps} steps, models {models}")
    base_rows, _ = run_all(base, policies, factor, log)

    # --- every run's best model on the same episodes
    seed_rows: list[dict[str, Any]] = []
    check: list[dict[str, Any]] | None = [] if check_physics_dt else None
    for lr in loaded:
        r, setup = lr.run, setup_of(lr.env_kwargs)
        period = setup.env_kwargs.get("gait_clock_period")
        b = Baseline("learned", f"PPO {r.label}/{r.model.name}", lr.learned, period)
        log(f"run {r.label} (training seed {r.seed}):")
        rows, _ = run_all(setup, {m: [b] for m in models}, factor, log)
        for row in rows:
            seed_rows.append({"run": r.label, "path": str(r.path), "seed": r.seed, **row,
                              "p_beats_best_baseline": math.nan})
        if check is not None:
            for c in quarter_step_check(setup, {m: [b] for m in models}, rows, factor, log):
                check.append({**c, "policy": r.label, "run": r.label, "path": str(r.path),
                              "seed": r.seed})

    # --- aggregates
    rng = np.random.default_rng(bootstrap_seed)
    aggregates = {m: _model_aggregates(spec, m, [s for s in seed_rows if s["model"] == m],
                                       [b for b in base_rows if b["model"] == m],
                                       reps, confidence, rng) for m in models}
    curves = _curves(spec, runs, reps, confidence, rng)

    result = json_result({
        **base.episode_fields(factor),
        **base.metric_fields(search_info),
        "bootstrap": {"reps": reps, "confidence": confidence, "seed": bootstrap_seed,
                      "method": "percentile"},
        "runs": [{"run": lr.run.label, "path": str(lr.run.path), "seed": lr.run.seed,
                  "config": lr.run.config, "learned": lr.info} for lr in loaded],
        "config_differences": config_differences(runs),
        "baselines": base_rows,
        "per_seed": seed_rows,
        "aggregates": aggregates,
        "learning_curves": curves,
        "physics_dt_check": check,
    }, command)
    files = None
    if out is not None:
        files = report_paths(out, f"runs_{task}")
        if plots:
            files["learning_curves"] = out / f"learning_curves_{task}.png"
            files["intervals"] = out / f"intervals_{task}.png"
            plot_learning_curves(result, files["learning_curves"])
            plot_intervals(result, files["intervals"])
    return finish_report(result, files, format_runs_markdown, t_start, log)
